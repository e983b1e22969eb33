"""What the summary metrics are: their names, their settings and the step segments they use.

Kept apart from :mod:`quadsim.simulation.metrics` (which documents the definitions and
computes them from recorded signals) so that the online accumulators
(:mod:`quadsim.simulation.online_metrics`) and the record-based functions import the same
settings without importing each other.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

__all__ = ["INPUT_METRICS", "TRACKING_METRICS", "MetricSettings", "StepLike"]

#: The metrics of each tracked signal, in the summary's column order.
TRACKING_METRICS = (
    "ss_error_abs",
    "ss_error_pct",
    "rmse",
    "iae",
    "ise",
    "itae",
    "overshoot_pct",
    "rise_time",
    "settling_time",
)
#: The metrics of each input, in the summary's column order.
INPUT_METRICS = ("effort", "chattering")


@dataclass(frozen=True)
class MetricSettings:
    """Parameters of the tracking metrics.

    Attributes
    ----------
    ss_window : float
        Fraction of the run, at its end, over which the steady-state error is averaged;
        in (0, 1]. The window always holds at least the final sample.
    settling_band : float
        Half-width of the settling band as a fraction of the step size :math:`|\\Delta|`
        (0.02 is the usual 2 % criterion); > 0.
    rise_low, rise_high : float
        Fractions of the step between which the rise time is measured, 0 < low < high < 1.
    pct_floor : float
        Units of the signal (m or rad). When the mean :math:`|r|` over the steady-state window
        is below this, ``ss_error_pct`` is NaN: a percentage of (nearly) zero means nothing.
    settling_dwell : float
        Fraction of a step segment's length for which the output must be seen inside the
        settling band, from its last entry to the segment's end, to count as settled; in
        [0, 1). The default 0.1 is the share of the run that ``ss_window`` already takes as
        "the end": a response that has only just entered the band may still leave it, and a
        finite record cannot tell, so it is reported as not settled (NaN).
    settling_min_dwell : float
        Floor of that dwell [s], >= 0, for short segments. The default 0.5 s is five time
        constants of the shipped FBL design's 10 rad/s channels: within it their slowest
        designed mode decays by e^-5, so a response still inside the band after it is not just
        passing through.
    """

    ss_window: float = 0.1
    settling_band: float = 0.02
    rise_low: float = 0.1
    rise_high: float = 0.9
    pct_floor: float = 1e-6
    settling_dwell: float = 0.1
    settling_min_dwell: float = 0.5

    def __post_init__(self) -> None:
        if not 0.0 < self.ss_window <= 1.0:
            raise ValueError(f"ss_window must lie in (0, 1], got {self.ss_window}")
        if not self.settling_band > 0.0:
            raise ValueError(f"settling_band must be positive, got {self.settling_band}")
        if not 0.0 < self.rise_low < self.rise_high < 1.0:
            raise ValueError(
                f"need 0 < rise_low < rise_high < 1, got {self.rise_low}, {self.rise_high}"
            )
        if not self.pct_floor >= 0.0:
            raise ValueError(f"pct_floor must be non-negative, got {self.pct_floor}")
        if not 0.0 <= self.settling_dwell < 1.0:
            raise ValueError(f"settling_dwell must lie in [0, 1), got {self.settling_dwell}")
        if not self.settling_min_dwell >= 0.0:
            raise ValueError(
                f"settling_min_dwell must be non-negative, got {self.settling_min_dwell}"
            )

    def required_dwell(self, t_start: float, t_end: float) -> float:
        """Time [s] the output must stay in the band before ``t_end`` to count as settled."""
        return max(self.settling_min_dwell, self.settling_dwell * (t_end - t_start))


class StepLike(Protocol):
    """What the metrics need of a step segment (``quadsim.plant.trajectories.StepSegment``).

    The reference holds ``final`` on ``[t_start, t_end]`` after stepping there from
    ``initial`` at ``t_start``.
    """

    @property
    def t_start(self) -> float: ...
    @property
    def t_end(self) -> float: ...
    @property
    def initial(self) -> float: ...
    @property
    def final(self) -> float: ...
