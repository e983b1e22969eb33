"""What the loop keeps of each lane's samples: its chunk buffer and the optional series.

The compiled loop writes one lane's samples of a chunk into a small sample-major buffer (the
columns below), which the online metrics (:mod:`quadsim.simulation.online_metrics`) read
and which is then copied into the lane's *series*, if it has one: every ``every``-th sample of
each recorded signal, and with ``extremes`` the smallest and largest input over the samples
each kept one stands for. A series is allocated only for the lanes that need one (a time series
to write, or the full-rate records of :meth:`~quadsim.simulation.batch.BatchSimulation.run`),
so without one a lane's memory does not grow with the number of steps.

Series are flat, component-major arrays (component, kept sample of every lane in turn): lane l
holds the columns ``offset[l] : offset[l] + kept(l)``. With every lane kept at every sample the
arrays are (component, lane, sample) in C order, the layout of the full-rate records.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ..foundation.allocator import POOL

__all__ = [
    "COS_TILT",
    "DIAG",
    "GUARD",
    "INPUT",
    "PHI_D",
    "REF_POS",
    "REF_YAW",
    "STATE",
    "THETA_D",
    "RunOutput",
    "Series",
    "allocate_series",
    "arrays",
    "chunk_width",
    "kept_samples",
    "lane_columns",
    "mask_after_divergence",
    "series_doubles",
]

# -- columns of the chunk buffer (one row per sample of one lane) ------------------------------
#: The 12 states, then the 4 inputs the plant receives.
STATE, INPUT = 0, 12
#: Desired roll and pitch (the command filter's output), the singularity guard (0/1) and
#: cos(phi) cos(theta) of the true attitude.
PHI_D, THETA_D, GUARD, COS_TILT = 16, 17, 18, 19
#: The position (3) and yaw references of the sample.
REF_POS, REF_YAW = 20, 23
#: The law's diagnostics start here; after them come the 4 rotor speeds, the rotor-saturated
#: flag and the 12 measured states.
DIAG = 24


def chunk_width(n_diag: int) -> int:
    """Columns of the chunk buffer of a law with ``n_diag`` diagnostics."""
    return DIAG + n_diag + 4 + 1 + 12


class Series(NamedTuple):
    """The kept samples of every lane with a series (see the module notes).

    Attributes
    ----------
    states, inputs : ndarray, (12, M) and (4, M)
    diag : ndarray, (D, M)
        Every diagnostic of the batch (NaN where a lane's law has not that diagnostic).
    rotor_speed, rotor_saturated : ndarray, (4, M) and (1, M)
        NaN on lanes without rotors; (4, 1) and (1, 1) placeholders when no lane has them.
    measured : ndarray, (12, M)
        What the controllers saw; NaN on lanes without sensors, a (12, 1) placeholder when no
        lane has them.
    low, high : ndarray, (4, M)
        Smallest and largest input over the samples [k, k + every) of each kept sample k;
        (4, 1) placeholders without ``extremes``.
    offset : ndarray of int64, (L,)
        First column of each lane, -1 for a lane without a series.
    every : ndarray of int64, (L,)
        Each lane's decimation (1 for a lane without a series).
    extremes : bool
    """

    states: np.ndarray
    inputs: np.ndarray
    diag: np.ndarray
    rotor_speed: np.ndarray
    rotor_saturated: np.ndarray
    measured: np.ndarray
    low: np.ndarray
    high: np.ndarray
    offset: np.ndarray
    every: np.ndarray
    extremes: bool


def kept_samples(n_samples: int, every: int) -> int:
    """Samples k = 0, every, 2 every, ... below ``n_samples``."""
    return (n_samples - 1) // every + 1


def series_doubles(n_diagnostics: int, rotors: bool, sensors: bool, extremes: bool) -> int:
    """Doubles a series holds per kept sample of one lane."""
    return (
        12
        + 4
        + n_diagnostics
        + (5 if rotors else 0)
        + (12 if sensors else 0)
        + (8 if extremes else 0)
    )


def _placeholder(rows: int) -> np.ndarray:
    return np.zeros((rows, 1))


def allocate_series(
    every: np.ndarray,
    n_samples: int,
    n_diagnostics: int,
    rotors: bool,
    sensors: bool,
    extremes: bool,
) -> Series:
    """Buffers for the lanes with ``every[l] > 0`` (0: no series for lane l).

    The large arrays come from :data:`~quadsim.foundation.allocator.POOL`; the rotor and
    measured-state components are NaN-filled (lanes without the block keep NaN there), the
    others are written for every kept sample.
    """
    every = np.asarray(every, dtype=np.int64)
    kept = np.where(every > 0, (n_samples - 1) // np.maximum(every, 1) + 1, 0)
    offset = np.where(every > 0, np.cumsum(kept) - kept, -1).astype(np.int64)
    total = int(kept.sum())

    def take(rows: int, fill: float | None = None, wanted: bool = True) -> np.ndarray:
        if not wanted or total == 0:
            return _placeholder(rows)
        return POOL.empty((rows, total)) if fill is None else POOL.full((rows, total), fill)

    return Series(
        states=take(12),
        inputs=take(4),
        diag=take(max(n_diagnostics, 1)),
        rotor_speed=take(4, np.nan, rotors),
        rotor_saturated=take(1, np.nan, rotors),
        measured=take(12, np.nan, sensors),
        low=take(4, None, extremes),
        high=take(4, None, extremes),
        offset=offset,
        every=np.where(every > 0, every, 1).astype(np.int64),
        extremes=bool(extremes),
    )


def lane_columns(series: Series, lane: int | np.integer, n_samples: int) -> slice:
    """The columns of ``lane`` in the series arrays."""
    start = int(series.offset[lane])
    return slice(start, start + kept_samples(n_samples, int(series.every[lane])))


def mask_after_divergence(series: Series, diverged_at: np.ndarray, n_samples: int) -> None:
    """NaN in every kept sample from a lane's divergence on (and in the input extremes of the
    windows that reach it), as in the full-rate records."""
    for lane in np.flatnonzero((diverged_at >= 0) & (series.offset >= 0)):
        columns = lane_columns(series, lane, n_samples)
        every = int(series.every[lane])
        first = columns.start + (int(diverged_at[lane]) + every - 1) // every
        window = columns.start + int(diverged_at[lane]) // every
        for values in series[:6]:
            if values.shape[1] == series.states.shape[1]:  # not a placeholder
                values[:, first : columns.stop] = np.nan
        if series.extremes:
            series.low[:, window : columns.stop] = np.nan
            series.high[:, window : columns.stop] = np.nan


def arrays(series: Series) -> list[np.ndarray]:
    """The series' arrays (to give back to the pool once their views are dropped)."""
    return list(series[:8])


@dataclass
class RunOutput:
    """What one run of the loop leaves: the online metrics and, for the lanes with one, the
    series.

    Attributes
    ----------
    plan : MetricPlan
        The metrics' plan (:mod:`quadsim.simulation.online_metrics`).
    acc, seg : ndarray
        The accumulators, (L, N_ACC) and (L, S, N_SEG).
    diverged_at : ndarray of int64, (L,)
        Each lane's first sample outside the envelope, -1 if none.
    series : Series or None
        The kept samples (None: no lane kept any).
    """

    plan: Any
    acc: np.ndarray
    seg: np.ndarray
    diverged_at: np.ndarray
    series: Series | None
