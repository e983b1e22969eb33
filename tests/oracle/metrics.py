r"""The record-based metrics: the oracle of the online metrics (quadsim.simulation.online_metrics).

The metrics of :mod:`quadsim.simulation.metrics` computed from full-rate records by a second,
independent method: numpy reductions along the time axis (pairwise sums, one weighted sum per
integral), array-wide searches for the crossings and the last exit from the settling band.
``tests/simulation/test_metrics.py`` checks both against closed forms,
``tests/simulation/test_online_equals_records.py`` the one against the other.

Every function takes signals sampled at times ``t`` of shape ``(N,)`` (strictly increasing,
normally uniform, :math:`t_k = k\,\Delta t`) with the batch on the second axis, shape
``(N, B)``, and returns one value per run, shape ``(B,)``. Nothing here simulates; these are
pure reductions along the time axis, vectorised over the batch.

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
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsim.simulation.metrics import MetricSettings, StepLike

__all__ = [
    "integrate_trapezoid",
    "input_metrics",
    "tracking_metrics",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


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


def _compact(x: FloatArray) -> FloatArray:
    """``x`` itself if its elements are contiguous in C or Fortran order, else a C-ordered copy.

    A signal of the compiled backend's records, (N, B) with time contiguous, is used as it is:
    the elementwise passes follow its memory order and the reductions along axis 0 run along
    contiguous time. (A C-ordered copy of it would be a transpose, the costliest copy there is.)
    """
    if x.flags.c_contiguous or x.flags.f_contiguous:
        return x
    return np.ascontiguousarray(x)


def _trapezoid_weights(t: FloatArray) -> FloatArray:
    r"""Weights :math:`w` with :math:`\sum_k w_k f_k` = the composite trapezoidal rule on ``t``.

    :math:`w_k = (t_{k+1} - t_{k-1}) / 2` inside, half a step at the ends. One dot product
    with these weights is one pass over the signal, where :func:`scipy.integrate.trapezoid`
    makes several temporaries of its size; the two differ only by the order of the sum
    (round-off).
    """
    half = 0.5 * np.diff(t)
    w = np.zeros(t.size)
    w[:-1] += half
    w[1:] += half
    return w


def _integrate(w: FloatArray, f: FloatArray) -> FloatArray:
    """Trapezoidal integral along axis 0 of ``f`` (any trailing shape) with weights ``w``."""
    return np.tensordot(w, f, axes=(0, 0))


def integrate_trapezoid(t: ArrayLike, f: ArrayLike) -> FloatArray:
    """Trapezoidal integral of ``f`` (N, ...) along its first axis on the grid ``t``."""
    t = _as_time(t)
    return _integrate(_trapezoid_weights(t), np.asarray(f, dtype=float))


def _time_slice(t: FloatArray, start: float, stop: float = np.inf) -> slice:
    """The samples with ``start <= t_k <= stop``: ``t`` is increasing, so they are one slice
    (basic indexing gives views, where a boolean mask would copy)."""
    return slice(
        int(np.searchsorted(t, start, side="left")), int(np.searchsorted(t, stop, side="right"))
    )


def _time_tolerance(t: FloatArray) -> float:
    # Segment and window edges are given as floats that should coincide with grid points;
    # k*dt rounds differently from the edge, so compare with a slack far below one step.
    return 1e-9 * float(np.min(np.diff(t)))


def _crossing_time(t: FloatArray, x: FloatArray, level: float, k: NDArray[np.intp]) -> FloatArray:
    r"""Time at which ``x`` reaches ``level`` between samples ``k - 1`` and ``k``.

    ``k`` (per run) is the first sample at or past the level; when ``k = 0`` the signal is
    already past the level at the first sample and that sample's time is returned. The
    crossing is located by linear interpolation,
    :math:`t^* = t_{k-1} + (L - x_{k-1}) (t_k - t_{k-1}) / (x_k - x_{k-1})`.
    """
    k_prev = np.maximum(k - 1, 0)
    x_prev = np.take_along_axis(x, k_prev[None, :], axis=0)[0]
    x_next = np.take_along_axis(x, k[None, :], axis=0)[0]
    dx = x_next - x_prev
    # dx is nonzero whenever k > 0 (x_prev is on one side of the level, x_next on the other);
    # the guard only keeps k = 0 from dividing by zero.
    frac = np.where(k > 0, (level - x_prev) / np.where(dx == 0.0, 1.0, dx), 0.0)
    return t[k_prev] + frac * (t[k] - t[k_prev])


def _rise_time(t_seg: FloatArray, progress: FloatArray, low: float, high: float) -> FloatArray:
    """Time from the first crossing of ``low`` to the first crossing of ``high`` (per run)."""
    times = []
    for level in (low, high):
        crossed = progress >= level
        k = np.argmax(crossed, axis=0)
        t_cross = _crossing_time(t_seg, progress, level, k)
        times.append(np.where(crossed.any(axis=0), t_cross, np.nan))
    return times[1] - times[0]


def _settling_time(
    t_seg: FloatArray, deviation: FloatArray, band: float, t_step: float, min_dwell: float
) -> FloatArray:
    """Time after ``t_step`` from which ``deviation`` stays within ``band`` (per run).

    0 if the deviation never leaves the band. NaN ("not settled") if it is still outside at the
    segment's last sample, or if it entered the band for good less than ``min_dwell`` [s]
    before that sample: a response seen inside the band only briefly at the end of the record
    cannot be judged settled.
    """
    n = t_seg.size
    outside = deviation > band
    ever_outside = outside.any(axis=0)
    last_out = n - 1 - np.argmax(outside[::-1], axis=0)
    # The band is entered for good between last_out and the next sample; reuse the first-
    # crossing interpolation on the negated deviation, which rises through -band there.
    k_in = np.minimum(last_out + 1, n - 1)
    t_in = _crossing_time(t_seg, -deviation, -band, k_in)
    # Slack far below one step, so a dwell that equals min_dwell on the grid is not lost to
    # the rounding of the interpolated entry time.
    dwell_ok = t_seg[-1] - t_in >= min_dwell - _time_tolerance(t_seg)
    settled = (last_out < n - 1) & dwell_ok
    return np.where(ever_outside, np.where(settled, t_in - t_step, np.nan), 0.0)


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
    so the sample at ``t_end`` still belongs to the response of this segment.
    """
    t = _as_time(t)
    # Compact once: y is read by about five passes below, and a column of a state record
    # (N, B, 12) is strided, so each pass would pull twelve times the data through the cache.
    y = _compact(_as_signal(output, t.size, "output"))
    r = _as_signal(reference, t.size, "reference")
    if y.ndim != 2 or r.shape != y.shape:
        raise ValueError(f"output and reference must both be (N, B), got {y.shape}, {r.shape}")
    n_runs = y.shape[1]
    tol = _time_tolerance(t)
    duration = t[-1] - t[0]
    finite = np.isfinite(y).all(axis=0) & np.isfinite(r).all(axis=0)

    nan_runs = np.full(n_runs, np.nan)
    w = _trapezoid_weights(t)
    # Diverged runs may overflow or produce inf - inf; their results are discarded below, so
    # silence the floating-point flags instead of letting them escape as warnings.
    with np.errstate(all="ignore"):
        e = r - y
        abs_e = np.abs(e)
        window = _time_slice(t, t[-1] - settings.ss_window * duration - tol)
        ss_abs = abs_e[window].mean(axis=0)
        ref_level = np.abs(r[window]).mean(axis=0)
        ss_pct = np.where(ref_level >= settings.pct_floor, 100.0 * ss_abs / ref_level, np.nan)
        np.multiply(e, e, out=e)  # e is not needed any more: reuse it for e^2
        ise = _integrate(w, e)
        metrics = {
            "ss_error_abs": ss_abs,
            "ss_error_pct": ss_pct,
            "rmse": np.sqrt(ise / duration),
            "iae": _integrate(w, abs_e),
            "ise": ise,
            # int (t - t0)|e| dt: the time factor folded into the weights (one pass, no copy)
            "itae": _integrate(w * (t - t[0]), abs_e),
        }
        del e, abs_e

        overshoots, settlings = [], []
        rise_time = None
        for segment in segments:
            step = float(segment.final) - float(segment.initial)
            rows = _time_slice(t, segment.t_start - tol, segment.t_end + tol)
            if step == 0.0 or rows.stop - rows.start < 2:
                continue
            t_seg, y_seg = t[rows], y[rows]
            direction = np.sign(step)
            excess = ((y_seg - segment.final) * direction).max(axis=0)
            overshoots.append(100.0 * np.maximum(excess, 0.0) / abs(step))
            settlings.append(
                _settling_time(
                    t_seg,
                    np.abs(y_seg - segment.final),
                    settings.settling_band * abs(step),
                    float(segment.t_start),
                    settings.required_dwell(float(segment.t_start), float(segment.t_end)),
                )
            )
            if rise_time is None:
                rise_time = _rise_time(
                    t_seg,
                    (y_seg - segment.initial) / step,
                    settings.rise_low,
                    settings.rise_high,
                )

        # np.max propagates NaN, so a segment that never settles makes the run's settling
        # time NaN rather than being ignored.
        metrics["overshoot_pct"] = np.max(overshoots, axis=0) if overshoots else nan_runs
        metrics["rise_time"] = nan_runs if rise_time is None else rise_time
        metrics["settling_time"] = np.max(settlings, axis=0) if settlings else nan_runs

    return {key: np.where(finite, value, np.nan) for key, value in metrics.items()}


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
    u = _compact(_as_signal(u, t.size, "u"))  # read twice; often a strided column
    finite = np.isfinite(u).all(axis=0)
    with np.errstate(all="ignore"):
        effort = _integrate(_trapezoid_weights(t), u * u)
        steps = np.diff(u, axis=0)
        chattering = np.abs(steps, out=steps).sum(axis=0) / (t[-1] - t[0])
    return {
        "effort": np.where(finite, effort, np.nan),
        "chattering": np.where(finite, chattering, np.nan),
    }
