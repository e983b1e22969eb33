r"""The performance metrics of the summary: definitions, settings, names and units.

The compiled loop computes every metric online, from one sample at a time
(:mod:`quadsim.simulation.online_metrics`); :func:`tracking_metrics` and
:func:`input_metrics` apply the same computation to recorded signals sampled at times ``t`` of
shape ``(N,)`` (strictly increasing, normally uniform, :math:`t_k = k\,\Delta t`) with the
batch on the second axis, shape ``(N, B)``, and return one value per run, shape ``(B,)``.
The record-based implementation the online one is checked against is ``tests/oracle/metrics.py``.

Conventions
-----------
* Tracking error :math:`e = r - y` (reference minus output), as in the controllers.
* Integrals use the composite trapezoidal rule on the sample grid (that of
  :func:`scipy.integrate.trapezoid`, computed as one weighted sum); its error for a smooth
  integrand :math:`f` is bounded by :math:`(t_{N-1} - t_0)\,\Delta t^2 \max|f''| / 12`.
  Non-smooth signals (a switching ``sgn`` input) are integrated as the piecewise-linear
  interpolant of their samples.
* Crossing times (rise, settling) are found by linear interpolation between the two samples
  that bracket the crossing; for a smooth signal the timing error is
  :math:`O(\Delta t^2\,|\ddot y| / |\dot y|)`.
* NaN safety: a run whose signals contain a non-finite sample (a diverged simulation) gets NaN
  for every metric; the other runs of the batch are unaffected and no floating-point warning
  escapes.

Besides the tracking and input metrics, every run's summary row holds ``z_min``, the lowest
altitude of the run [m], and ``ground_contact_time``, :math:`\int [z \le z_g]\,dt` by the
trapezoidal rule [s]: the time at or below the ground plane :math:`z_g` (the scenario's
``ground.height`` with the ground on, else 0). With the ground on it is the time spent on the
ground; without it, the time spent where the ground would be.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import online_metrics as online
from .metric_settings import INPUT_METRICS, TRACKING_METRICS, MetricSettings, StepLike

FloatArray = NDArray[np.float64]
#: Samples summed into one partial sum (the loop's chunk of samples with exact GL operators).
CHUNK = 512

__all__ = [
    "INPUT_METRICS",
    "TRACKING_METRICS",
    "MetricSettings",
    "StepLike",
    "input_metrics",
    "metric_unit",
    "tracking_metrics",
]


def _as_time(t: ArrayLike) -> FloatArray:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"t must be one-dimensional with at least 2 samples, got {t.shape}")
    if not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0.0):
        raise ValueError("t must be finite and strictly increasing")
    return t


def _as_signal(x: ArrayLike, n: int, name: str) -> FloatArray:
    x = np.asarray(x, dtype=float)
    if x.ndim < 2 or x.shape[0] != n:
        raise ValueError(f"{name} must have shape (N={n}, B, ...), got {x.shape}")
    return x


def tracking_metrics(
    t: ArrayLike,
    output: ArrayLike,
    reference: ArrayLike,
    segments: Sequence[StepLike] = (),
    settings: MetricSettings = MetricSettings(),  # noqa: B008 (frozen, hence safe to share)
) -> dict[str, FloatArray]:
    r"""Tracking metrics of one output channel for a batch of runs.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s], strictly increasing.
    output : array_like, shape (N, B)
        Measured output :math:`y` [m or rad].
    reference : array_like, shape (N, B)
        Reference :math:`r`, same units.
    segments : sequence of StepSegment
        Step segments of this channel's reference, common to all runs (only ``t_start``,
        ``t_end``, ``initial`` and ``final`` are read). Segments with a zero step, or with
        fewer than two samples inside the run, are skipped by the step metrics.
    settings : MetricSettings
        Window, band and rise-time levels.

    Returns
    -------
    dict of str to ndarray, each of shape (B,)
        With :math:`e = r - y`, :math:`T = t_{N-1} - t_0`, :math:`W` the samples of the last
        ``ss_window`` fraction of the run and, per segment, :math:`\Delta = y_f - y_i`:

        ``ss_error_abs``
            :math:`\operatorname{mean}_W |e|` [m or rad] (sample mean).
        ``ss_error_pct``
            :math:`100\, \operatorname{mean}_W |e| / \operatorname{mean}_W |r|` [%]; NaN where
            :math:`\operatorname{mean}_W |r|` < ``pct_floor``.
        ``rmse``
            :math:`\sqrt{\int e^2 dt / T}`, the time-averaged RMS error [m or rad].
        ``iae``, ``ise``, ``itae``
            :math:`\int |e|\,dt`, :math:`\int e^2 dt`, :math:`\int (t - t_0) |e|\,dt`
            [m·s, m²·s, m·s²], all by the trapezoidal rule.
        ``overshoot_pct``
            Max over segments of
            :math:`100 \max(0, \max_{seg} (y - y_f) \operatorname{sgn}\Delta) / |\Delta|` [%].
        ``rise_time``
            For the first segment with :math:`\Delta \ne 0`, the time between the first
            crossings of ``rise_low`` and ``rise_high`` of :math:`(y - y_i)/\Delta` [s]; NaN if
            the upper level is never reached.
        ``settling_time``
            Max over segments of the time :math:`t_s` after ``t_start`` from which
            :math:`|y - y_f| \le` ``settling_band`` :math:`|\Delta|` holds up to ``t_end`` [s];
            0 if the output never leaves the band. NaN ("not settled") if it is outside at
            ``t_end``, or if it has been inside for less than the dwell
            :math:`\max(` ``settling_min_dwell``, ``settling_dwell``
            :math:`(t_{end} - t_{start}))` before ``t_end`` (0.5 s and 10 % by default): an
            entry into the band in the last moments of a segment does not show that the
            response stays there.

        The three step metrics are NaN when no segment applies. Every metric is NaN for a run
        whose ``output`` or ``reference`` contains a non-finite sample.

    Notes
    -----
    Segment samples are those with :math:`t_{start} \le t_k \le t_{end}` (both ends included,
    with a slack of :math:`10^{-9} \Delta t` for rounding of the grid): the output is continuous,
    so the sample at ``t_end`` still belongs to the response of this segment. The crossing
    times are found by linear interpolation between the two samples that bracket them.
    """
    t = _as_time(t)
    y = _as_signal(output, t.size, "output")
    r = _as_signal(reference, t.size, "reference")
    if y.ndim != 2 or r.shape != y.shape:
        raise ValueError(f"output and reference must both be (N, B), got {y.shape}, {r.shape}")
    n_runs = y.shape[1]
    plan = online.metric_plan(t, [segments], np.full(n_runs, settings.ss_window),
                              np.full(n_runs, settings.settling_band), np.zeros(n_runs),
                              settings, by_axis=False)  # fmt: skip
    acc, seg = online.new_accumulators(n_runs, plan)
    with np.errstate(all="ignore"):
        online.signal_metrics(y, r, plan, acc, seg, CHUNK)
    return online.tracking_values(plan, acc, seg, np.zeros(n_runs, dtype=np.int64),
                                  np.zeros(n_runs, dtype=bool), settings)  # fmt: skip


def input_metrics(t: ArrayLike, u: ArrayLike) -> dict[str, FloatArray]:
    r"""Control effort and chattering of inputs for a batch of runs.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s], strictly increasing.
    u : array_like, shape (N, B) or (N, B, M)
        Input samples [N or N·m]; trailing axes (several inputs) are reduced independently.

    Returns
    -------
    dict of str to ndarray, each of shape ``u.shape[1:]``
        ``effort``
            :math:`\int u^2\,dt` by the trapezoidal rule [N²·s or N²·m²·s].
        ``chattering``
            Total variation per unit time,
            :math:`\sum_k |u_{k+1} - u_k| / (t_{N-1} - t_0)` [N/s or N·m/s]. For a switching
            law this is (switching amplitude) × (switches per second).

        Entries whose input contains a non-finite sample are NaN.
    """
    t = _as_time(t)
    u = _as_signal(u, t.size, "u")
    shape = u.shape[1:]
    flat = np.ascontiguousarray(u.reshape(t.size, -1))
    n = flat.shape[1]
    plan = online.metric_plan(t, [()], np.full(n, 0.1), np.full(n, 0.02), np.zeros(n))
    acc, _ = online.new_accumulators(n, plan)
    with np.errstate(all="ignore"):
        online.input_sums(flat, plan, acc, CHUNK)
    values = online.input_values(plan, acc, np.zeros(n, dtype=bool))
    return {name: v.reshape(shape) for name, v in values.items()}


#: Unit of each tracked signal's error, by signal name.
_SIGNAL_UNITS = {"x": "m", "y": "m", "z": "m", "phi": "rad", "theta": "rad", "psi": "rad"}
#: Unit of each input, by input name.
_INPUT_UNITS = {"u1": "N", "u_phi": "N m", "u_theta": "N m", "u_psi": "N m"}


def metric_unit(column: str) -> str:
    """The unit of a summary column ``<signal>_<metric>``, e.g. ``"m s"`` for ``z_iae``.

    Returns ``"-"`` for dimensionless columns and ``""`` when the column is not a metric.
    """
    if column.endswith("_pct"):
        return "%"
    if column in ("max_tilt_deg",):
        return "deg"
    if column.endswith(("_fraction",)) or column == "diverged":
        return "-"
    if column.endswith(("_rise_time", "_settling_time")) or column in (
        "t_diverged",
        "ground_contact_time",
    ):
        return "s"
    if column == "z_min":
        return "m"
    for name, input_unit in _INPUT_UNITS.items():
        if column == f"{name}_effort":
            return f"{input_unit}^2 s"
        if column == f"{name}_chattering":
            return f"{input_unit}/s"
    signal, _, metric = column.partition("_")
    unit = _SIGNAL_UNITS.get(signal)
    if unit is None:
        return ""
    return {
        "ss_error_abs": unit,
        "rmse": unit,
        "iae": f"{unit} s",
        "ise": f"{unit}^2 s",
        "itae": f"{unit} s^2",
    }.get(metric, "")
