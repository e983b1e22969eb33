r"""Every summary metric computed online: accumulators the compiled loop updates chunk by chunk.

The metrics are those of :mod:`quadsim.simulation.metrics` (definitions, units and conventions
there); this module computes them from one sample at a time, so a run needs no record of its
signals. Per lane it keeps a fixed number of floats (:data:`N_ACC`, plus :data:`N_SEG` per step
segment of the lane's reference), whatever the number of steps.

What is kept, for the samples :math:`t_k = k\,\Delta t` of a run of :math:`N + 1` samples
    * running sums: :math:`\sum_k w_k e_k^2`, :math:`\sum_k w_k |e_k|`,
      :math:`\sum_k w_k (t_k - t_0) |e_k|` for each tracked signal (the trapezoidal weights
      :math:`w_k` of the record-based metrics, precomputed once per batch, so the integrals are
      the same sums in another order), :math:`\sum_k w_k u_k^2` and the total variation
      :math:`\sum_k |u_k - u_{k-1}|` of each input;
    * the last-window sums :math:`\sum_{k \ge k_W} |e_k|` and :math:`\sum_{k \ge k_W} |r_k|`
      (:math:`k_W` the first sample of the steady-state window);
    * extremes and counts: the smallest :math:`\cos\phi\cos\theta` (largest tilt), the smallest
      altitude, the samples with the singularity guard on, with negative thrust, with a rotor
      saturated, and the time at or below the ground plane;
    * per step segment a small state machine: the largest excess past the final value
      (overshoot), the last sample outside the settling band with its deviation and the
      deviation of the sample after it (settling time, by the same interpolation as the
      record-based metric), and the first crossings of the two rise levels.
    * a *poison* sum per signal, :math:`\sum_k (x_k - x_k)`: 0 while every sample is finite and
      NaN from the first non-finite one, so a run whose signal is not finite gets NaN metrics
      as the record-based metrics give it.

Sums are two-level: a chunk of samples (512 by default) is summed into a partial sum, which is
added to the lane's total, so the round-off of a sum of :math:`n` positive terms is bounded by
about :math:`(c + n / c)\,\epsilon` relative (:math:`c` the chunk length) rather than
:math:`n\epsilon`: :math:`7 \cdot 10^{-14}` at 60 000 samples. The record-based metrics sum in
numpy's pairwise order, so the two agree to round-off, not bitwise
(``tests/simulation/test_online_equals_records.py``: 1e-12 relative on every metric).

A diverged lane's metrics are NaN (its records after divergence are NaN), whatever its
accumulators hold; the loop stops updating them once the lane has diverged.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple, Protocol, cast

import numpy as np

from ..foundation.jit import jit
from .metric_settings import INPUT_METRICS, TRACKING_METRICS, MetricSettings, StepLike
from .records import COS_TILT, DIAG, GUARD, INPUT, PHI_D, REF_POS, REF_YAW, STATE, THETA_D

__all__ = [
    "N_ACC",
    "N_SEG",
    "TRACKED",
    "MetricPlan",
    "accumulate",
    "finalize",
    "metric_plan",
    "new_accumulators",
    "replay_records",
]

#: The signals whose tracking metrics the summary holds, in its column order.
TRACKED = ("x", "y", "z", "phi", "theta", "psi")
#: State component of each tracked signal (x, y, z, phi, theta, psi).
_OUTPUT_STATE = (0, 1, 2, 6, 7, 8)
#: Column of each tracked signal's reference in the chunk buffer.
_REFERENCE_COL = (REF_POS, REF_POS + 1, REF_POS + 2, PHI_D, THETA_D, REF_YAW)
#: Axis of the step segments of each tracked signal (-1: none).
_SEGMENT_AXIS = (0, 1, 2, -1, -1, -1)

# -- accumulator layout: one row of N_ACC floats per lane ------------------------------------
#: Per tracked signal, 6 floats from TRACK + 6 s.
T_POISON, T_ISE, T_IAE, T_ITAE, T_SS, T_SS_REF = range(6)
TRACK = 0
#: Per input, 4 floats from INPUTS + 4 c: poison, effort sum, total variation, last value.
I_POISON, I_EFFORT, I_VARIATION, I_LAST = range(4)
INPUTS = TRACK + 6 * len(TRACKED)
#: Lane-wide values.
COS_MIN = INPUTS + 16  # smallest cos(phi) cos(theta)
COS_POISON = COS_MIN + 1
GUARD_COUNT = COS_MIN + 2  # samples with the singularity guard on
NEGATIVE_COUNT = COS_MIN + 3  # samples with u1 < 0
SATURATED_COUNT = COS_MIN + 4  # samples with a rotor clipped
SATURATED_POISON = COS_MIN + 5
Z_MIN = COS_MIN + 6  # lowest altitude [m]
CONTACT = COS_MIN + 7  # trapezoidal integral of [z <= ground height] [s]
N_ACC = COS_MIN + 8

# -- per step segment, N_SEG floats ----------------------------------------------------------
S_EXCESS = 0  # largest (y - final) sgn(step) so far
S_OUTSIDE = 1  # 1 once a sample was outside the settling band
S_LAST_OUT = 2  # the last such sample (index)
S_DEV_OUT = 3  # its deviation |y - final|
S_DEV_IN = 4  # the deviation of the sample after it
S_PENDING = 5  # 1 while the sample after the last outside one is still to come
S_PROGRESS = 6  # (y - initial) / step of the previous sample (rise time)
S_T_LOW = 7  # first crossing of the lower rise level [s], NaN until found
S_T_HIGH = 8  # first crossing of the upper rise level [s], NaN until found
N_SEG = 9


class MetricPlan(NamedTuple):
    """What the accumulators need besides the samples: the time grid and its weights, each
    lane's settings, and the step segments of each reference (only those the metrics use).

    Attributes
    ----------
    t : ndarray, shape (N+1,)
        Sample times [s].
    w, wt : ndarray, shape (N+1,)
        Trapezoidal weights :math:`w_k` [s] and :math:`w_k (t_k - t_0)` [s^2].
    ss_start : ndarray of int64, shape (L,)
        First sample of each lane's steady-state window.
    band : ndarray, shape (L,)
        Each lane's settling band as a fraction of the step size [-].
    ground : ndarray, shape (L,)
        Height of each lane's ground plane [m] (0 without a ground block).
    seg_count : ndarray of int64, shape (U,)
        Step segments of each reference trajectory.
    seg_axis, seg_k0, seg_k1 : ndarray of int64, shape (U, S)
        Axis (0, 1, 2) and first and last sample of each segment.
    seg_t_start, seg_t_end : ndarray, shape (U, S)
        When the step begins and the segment ends [s].
    seg_initial, seg_final : ndarray, shape (U, S)
        Reference before and after the step [m].
    seg_first : ndarray of bool, shape (U, S)
        Whether the segment is its axis's first (the rise time's).
    rise_low, rise_high : float
        Rise-time levels [-].
    tol : float
        Slack for segment and window edges [s] (:func:`time_tolerance`).
    """

    t: np.ndarray
    w: np.ndarray
    wt: np.ndarray
    ss_start: np.ndarray
    band: np.ndarray
    ground: np.ndarray
    seg_count: np.ndarray
    seg_axis: np.ndarray
    seg_k0: np.ndarray
    seg_k1: np.ndarray
    seg_t_start: np.ndarray
    seg_t_end: np.ndarray
    seg_initial: np.ndarray
    seg_final: np.ndarray
    seg_first: np.ndarray
    rise_low: float
    rise_high: float
    tol: float


def trapezoid_weights(t: np.ndarray) -> np.ndarray:
    r"""Weights :math:`w` with :math:`\sum_k w_k f_k` = the composite trapezoidal rule on ``t``:
    :math:`w_k = (t_{k+1} - t_{k-1}) / 2` inside, half a step at the ends."""
    half = 0.5 * np.diff(t)
    w = np.zeros(t.size)
    w[:-1] += half
    w[1:] += half
    return w


def time_tolerance(t: np.ndarray) -> float:
    """Slack for segment and window edges given as floats that should be grid points [s]."""
    return 1e-9 * float(np.min(np.diff(t)))


def segment_rows(
    t: np.ndarray, start: float, stop: float, tol: float | None = None
) -> tuple[int, int]:
    """First and last sample with ``start - tol <= t_k <= stop + tol`` (``t`` increasing;
    ``tol`` by default :func:`time_tolerance`)."""
    tol = time_tolerance(t) if tol is None else tol
    first = int(np.searchsorted(t, start - tol, side="left"))
    return first, int(np.searchsorted(t, stop + tol, side="right")) - 1


def window_start(
    t: np.ndarray, fraction: np.ndarray | float, tol: float | None = None
) -> np.ndarray:
    """First sample of the steady-state window, the last ``fraction`` of the run (per lane)."""
    duration = t[-1] - t[0]
    tol = time_tolerance(t) if tol is None else tol
    level = t[-1] - np.asarray(fraction, dtype=float) * duration - tol
    return np.searchsorted(t, level, side="left").astype(np.int64)


class _AxisStep(StepLike, Protocol):
    """A step segment that names its axis (0, 1, 2: x, y, z), as ``StepSegment`` does."""

    @property
    def axis(self) -> int: ...


def used_segments(
    t: np.ndarray, segments: Sequence[StepLike], axis: int | None, tol: float | None = None
) -> list[tuple]:
    """The segments of ``axis`` (None: all of them) that the step metrics use, as
    (first sample, last sample, t_start, t_end, initial, final, rise): those with a nonzero
    step and at least two samples; ``rise`` marks the first of them (the rise time's).
    Given an ``axis``, the segments name theirs (:func:`metric_plan` with ``by_axis``)."""
    tol = time_tolerance(t) if tol is None else tol
    out: list[tuple] = []
    for segment in segments:
        if axis is not None and cast(_AxisStep, segment).axis != axis:
            continue
        step = float(segment.final) - float(segment.initial)
        t_start, t_end = float(segment.t_start), float(segment.t_end)
        k0, k1 = segment_rows(t, t_start, t_end, tol)
        if step == 0.0 or k1 - k0 + 1 < 2:
            continue
        out.append((k0, k1, t_start, t_end, float(segment.initial), float(segment.final), not out))
    return out


def metric_plan(
    t: np.ndarray,
    segments_of: Sequence[Sequence[StepLike]],
    ss_window: np.ndarray,
    settling_band: np.ndarray,
    ground: np.ndarray,
    settings: MetricSettings = MetricSettings(),  # noqa: B008 (frozen, hence safe to share)
    by_axis: bool = True,
) -> MetricPlan:
    """The plan of a batch.

    Parameters
    ----------
    t : ndarray, shape (N+1,)
        Sample times [s], strictly increasing.
    segments_of : sequence of sequences of StepSegment
        The step segments of each reference trajectory u.
    ss_window, settling_band : ndarray, shape (L,)
        Each lane's steady-state window and settling band (``metrics`` of its scenario).
    ground : ndarray, shape (L,)
        Each lane's ground height [m].
    settings : MetricSettings
        The rise levels (the other fields of the lanes' settings are their own).
    by_axis : bool
        Segments carry their ``axis`` (0, 1, 2: x, y, z); False: all of them belong to the one
        signal measured (axis 0).
    """
    tol = time_tolerance(t)
    tables = []
    for segments in segments_of:
        axes = (0, 1, 2) if by_axis else (None,)
        tables.append([(axis or 0, *row) for axis in axes
                       for row in used_segments(t, segments, axis, tol)])  # fmt: skip
    shape = (len(tables), max([1] + [len(table) for table in tables]))
    axis, k0, k1 = (np.zeros(shape, dtype=np.int64) for _ in range(3))
    t_start, t_end, initial, final = (np.zeros(shape) for _ in range(4))
    first = np.zeros(shape, dtype=np.bool_)
    for u, table in enumerate(tables):
        for q, row in enumerate(table):
            axis[u, q], k0[u, q], k1[u, q], t_start[u, q], t_end[u, q] = row[:5]
            initial[u, q], final[u, q], first[u, q] = row[5:]
    w = trapezoid_weights(t)
    return MetricPlan(
        t=np.ascontiguousarray(t, dtype=float),
        w=w,
        wt=w * (t - t[0]),
        ss_start=window_start(t, ss_window, tol),
        band=np.ascontiguousarray(settling_band, dtype=float),
        ground=np.ascontiguousarray(ground, dtype=float),
        seg_count=np.array([len(table) for table in tables], dtype=np.int64),
        seg_axis=axis,
        seg_k0=k0,
        seg_k1=k1,
        seg_t_start=t_start,
        seg_t_end=t_end,
        seg_initial=initial,
        seg_final=final,
        seg_first=first,
        rise_low=float(settings.rise_low),
        rise_high=float(settings.rise_high),
        tol=tol,
    )


def new_accumulators(n_lanes: int, plan: MetricPlan) -> tuple[np.ndarray, np.ndarray]:
    """Fresh accumulators: (L, N_ACC) and (L, S, N_SEG), before any sample."""
    acc = np.zeros((n_lanes, N_ACC))
    acc[:, COS_MIN] = np.inf
    acc[:, Z_MIN] = np.inf
    seg = np.zeros((n_lanes, plan.seg_axis.shape[1], N_SEG))
    seg[:, :, S_EXCESS] = -np.inf
    seg[:, :, S_T_LOW] = np.nan
    seg[:, :, S_T_HIGH] = np.nan
    return acc, seg


# -- the compiled updates --------------------------------------------------------------------


@jit(inline="always")
def _crossing(t, k, k_first, level, before, now):
    """Time the progress reaches ``level`` between samples k-1 and k (linear interpolation;
    the segment's first sample if it is past the level there already)."""
    if k == k_first:
        return t[k]
    return t[k - 1] + ((level - before) / (now - before)) * (t[k] - t[k - 1])


@jit(inline="always")
def segment_update(t, k, k_first, y, initial, final, band, rise, low, high, sq):
    """One sample ``y`` (at sample k) of a step segment; ``sq`` its N_SEG floats."""
    step = final - initial
    direction = 1.0 if step > 0.0 else -1.0
    excess = (y - final) * direction
    if excess > sq[S_EXCESS]:
        sq[S_EXCESS] = excess
    deviation = abs(y - final)
    if deviation > band:
        sq[S_OUTSIDE] = 1.0
        sq[S_LAST_OUT] = k
        sq[S_DEV_OUT] = deviation
        sq[S_PENDING] = 1.0
    elif sq[S_PENDING] != 0.0:
        sq[S_DEV_IN] = deviation
        sq[S_PENDING] = 0.0
    if rise:
        progress = (y - initial) / step
        before = sq[S_PROGRESS]
        if sq[S_T_LOW] != sq[S_T_LOW] and progress >= low:
            sq[S_T_LOW] = _crossing(t, k, k_first, low, before, progress)
        if sq[S_T_HIGH] != sq[S_T_HIGH] and progress >= high:
            sq[S_T_HIGH] = _crossing(t, k, k_first, high, before, progress)
        sq[S_PROGRESS] = progress


@jit(inline="always")
def _track(rows, n, k0, y_col, r_col, w, wt, ss_start, a, b):
    """One tracked signal over a chunk (output and reference columns of ``rows``) into the
    lane's sums ``a[b : b + 6]``: before the steady-state window, then in it."""
    poison, ise, iae, itae, ss, ss_ref = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    split = min(max(ss_start - k0, 0), n)
    for kk in range(split):
        k = k0 + kk
        y, r = rows[kk, y_col], rows[kk, r_col]
        e = r - y
        ae = abs(e)
        poison += (y - y) + (r - r)
        ise += w[k] * (e * e)
        iae += w[k] * ae
        itae += wt[k] * ae
    for kk in range(split, n):
        k = k0 + kk
        y, r = rows[kk, y_col], rows[kk, r_col]
        e = r - y
        ae = abs(e)
        poison += (y - y) + (r - r)
        ise += w[k] * (e * e)
        iae += w[k] * ae
        itae += wt[k] * ae
        ss += ae
        ss_ref += abs(r)
    a[b + T_POISON] += poison
    a[b + T_ISE] += ise
    a[b + T_IAE] += iae
    a[b + T_ITAE] += itae
    a[b + T_SS] += ss
    a[b + T_SS_REF] += ss_ref


@jit(inline="always")
def _input(rows, n, k0, col, w, a, b):
    """One input over a chunk into the lane's sums ``a[b : b + 4]`` (its effort, its total
    variation from the last sample of the previous chunk on)."""
    poison, effort, variation = 0.0, 0.0, 0.0
    last = a[b + I_LAST]
    for kk in range(n):
        u = rows[kk, col]
        poison += u - u
        effort += w[k0 + kk] * (u * u)
        if kk > 0 or k0 > 0:
            variation += abs(u - last)
        last = u
    a[b + I_POISON] += poison
    a[b + I_EFFORT] += effort
    a[b + I_VARIATION] += variation
    a[b + I_LAST] = last


@jit(inline="always")
def accumulate(rows, n, k0, lane, tr, plan, acc, seg, saturated_col):
    """Add samples k0 <= k < k0 + n of one lane to its accumulators.

    Parameters
    ----------
    rows : ndarray, shape (>= n, >= DIAG)
        The lane's samples, sample-major, in the columns of :mod:`quadsim.simulation.records`
        (state, inputs, references, guard, cos tilt).
    lane, tr : int
        The lane (row of ``acc`` and ``seg``) and its reference trajectory.
    plan : MetricPlan
    acc, seg : ndarray
        Accumulators of every lane.
    saturated_col : int
        Column of the rotor-saturated flag, -1 for a lane without rotors.

    Every sum is that of this chunk's samples in order, added to the lane's total.
    """
    w, wt = plan.w, plan.wt
    ss_start = plan.ss_start[lane]
    a = acc[lane]
    for s in range(6):
        _track(rows, n, k0, STATE + _OUTPUT_STATE[s], _REFERENCE_COL[s], w, wt, ss_start, a,
               TRACK + 6 * s)  # fmt: skip
    for c in range(4):
        _input(rows, n, k0, INPUT + c, w, a, INPUTS + 4 * c)
    ground = plan.ground[lane]
    cos_min, z_min = a[COS_MIN], a[Z_MIN]
    cos_poison, guard, negative, contact = 0.0, 0.0, 0.0, 0.0
    for kk in range(n):
        if rows[kk, INPUT] < 0.0:
            negative += 1.0
        tilt = rows[kk, COS_TILT]
        cos_poison += tilt - tilt
        if tilt < cos_min:
            cos_min = tilt
        guard += rows[kk, GUARD]
        z = rows[kk, STATE + 2]
        if z < z_min:
            z_min = z
        if z <= ground:
            contact += w[k0 + kk]
    a[COS_MIN] = cos_min
    a[COS_POISON] += cos_poison
    a[GUARD_COUNT] += guard
    a[NEGATIVE_COUNT] += negative
    a[Z_MIN] = z_min
    a[CONTACT] += contact
    if saturated_col >= 0:
        sat, sat_poison = 0.0, 0.0
        for kk in range(n):
            flag = rows[kk, saturated_col]
            sat_poison += flag - flag
            sat += flag
        a[SATURATED_COUNT] += sat
        a[SATURATED_POISON] += sat_poison
    _segments(rows, n, k0, lane, tr, plan, seg)


@jit(inline="always")
def _segments(rows, n, k0, lane, tr, plan, seg):
    """The samples of a chunk inside each step segment of trajectory ``tr`` (output of axis
    a in column ``STATE + a`` of ``rows``), into the lane's segment state machines."""
    t = plan.t
    k_end = k0 + n - 1
    low, high = plan.rise_low, plan.rise_high
    for q in range(plan.seg_count[tr]):
        first, last = plan.seg_k0[tr, q], plan.seg_k1[tr, q]
        lo, hi = max(first, k0), min(last, k_end)
        if lo > hi:
            continue
        axis = plan.seg_axis[tr, q]
        initial, final = plan.seg_initial[tr, q], plan.seg_final[tr, q]
        band = plan.band[lane] * abs(final - initial)
        rise = plan.seg_first[tr, q]
        sq = seg[lane, q]
        for k in range(lo, hi + 1):
            segment_update(t, k, first, rows[k - k0, STATE + axis], initial, final, band, rise,
                           low, high, sq)  # fmt: skip


@jit(nogil=True)
def replay_records(
    states, inputs, phi_d, theta_d, guard, saturated, has_rotor, traj_of_lane, ref_pos, ref_yaw,
    plan, acc, seg, chunk,
):  # fmt: skip
    """The accumulators of full-rate records ((N+1, L, ...) arrays, as
    :meth:`quadsim.simulation.batch.BatchSimulation.run` returns them), through the same
    :func:`accumulate` as the loop, a chunk of ``chunk`` samples at a time."""
    n_samples, n_lanes = states.shape[0], states.shape[1]
    rows = np.empty((chunk, DIAG + 1))
    for lane in range(n_lanes):
        tr = traj_of_lane[lane]
        col = DIAG if has_rotor[lane] else -1
        for k0 in range(0, n_samples, chunk):
            n = min(chunk, n_samples - k0)
            for kk in range(n):
                k = k0 + kk
                for i in range(12):
                    rows[kk, STATE + i] = states[k, lane, i]
                for c in range(4):
                    rows[kk, INPUT + c] = inputs[k, lane, c]
                rows[kk, PHI_D] = phi_d[k, lane]
                rows[kk, THETA_D] = theta_d[k, lane]
                for i in range(3):
                    rows[kk, REF_POS + i] = ref_pos[k, tr, i]
                rows[kk, REF_YAW] = ref_yaw[k, tr]
                rows[kk, GUARD] = guard[k, lane]
                rows[kk, COS_TILT] = math.cos(states[k, lane, 6]) * math.cos(states[k, lane, 7])
                if col >= 0:
                    rows[kk, col] = saturated[k, lane]
            accumulate(rows, n, k0, lane, tr, plan, acc, seg, col)


@jit(nogil=True)
def signal_metrics(output, reference, plan, acc, seg, chunk):
    """Accumulators of one tracked signal (``output``, ``reference`` (N, B)) per run b, in
    :func:`accumulate`'s slots of x (segments of axis 0), through the same passes over chunks
    of ``chunk`` samples, for :func:`quadsim.simulation.metrics.tracking_metrics`."""
    n_samples, n_runs = output.shape
    rows = np.empty((chunk, 2))  # output (the state column of x), reference
    for b in range(n_runs):
        for k0 in range(0, n_samples, chunk):
            n = min(chunk, n_samples - k0)
            for kk in range(n):
                rows[kk, STATE] = output[k0 + kk, b]
                rows[kk, STATE + 1] = reference[k0 + kk, b]
            _track(rows, n, k0, STATE, STATE + 1, plan.w, plan.wt, plan.ss_start[b], acc[b],
                   TRACK)  # fmt: skip
            _segments(rows, n, k0, b, 0, plan, seg)


@jit(nogil=True)
def input_sums(u, plan, acc, chunk):
    """Effort and total variation of inputs ``u`` (N, B), in :func:`accumulate`'s u1 slots,
    through the same passes over chunks of ``chunk`` samples."""
    n_samples, n_runs = u.shape
    rows = np.empty((chunk, 1))
    for b in range(n_runs):
        for k0 in range(0, n_samples, chunk):
            n = min(chunk, n_samples - k0)
            for kk in range(n):
                rows[kk, 0] = u[k0 + kk, b]
            _input(rows, n, k0, 0, plan.w, acc[b], INPUTS)


# -- from accumulators to metrics --------------------------------------------------------------


def _poisoned(values: np.ndarray) -> np.ndarray:
    """Where a poison sum says a sample was not finite."""
    return ~(values == 0.0)


def _tracking_arrays(
    plan: MetricPlan,
    acc: np.ndarray,
    seg: np.ndarray,
    traj_of_lane: np.ndarray,
    bad: np.ndarray,
    settings: MetricSettings,
    axes: Sequence[int],
) -> dict[str, np.ndarray]:
    """Every tracking metric of the tracked signals s < len(axes), as (signal, lane) arrays
    (rows contiguous); the step metrics of signal s from its segments of ``axes[s]`` (-1:
    none); NaN where ``bad`` or where the signal was not finite."""
    n_lanes, n_signals = acc.shape[0], len(axes)
    t = plan.t
    duration = t[-1] - t[0]
    count = t.size - plan.ss_start
    # (slot, signal, lane): each slot of every signal is one contiguous (signal, lane) block
    block = np.ascontiguousarray(
        acc[:, TRACK : TRACK + 6 * n_signals].reshape(n_lanes, n_signals, 6).transpose(2, 1, 0)
    )
    with np.errstate(all="ignore"):
        ss_abs = block[T_SS] / count
        level = block[T_SS_REF] / count
        values = {
            "ss_error_abs": ss_abs,
            "ss_error_pct": np.where(level >= settings.pct_floor, 100.0 * ss_abs / level, np.nan),
            "rmse": np.sqrt(block[T_ISE] / duration),
            "iae": block[T_IAE],
            "ise": block[T_ISE],
            "itae": block[T_ITAE],
        }
        steps = {name: np.full((n_signals, n_lanes), np.nan) for name in _STEP_METRICS}
        groups = _lanes_by_trajectory(traj_of_lane, plan.seg_count.size)
        for s, axis in enumerate(axes):
            if axis >= 0:
                for u, lanes in groups:
                    _step_values(plan, seg, u, lanes, settings, axis, steps, s)
    values.update(steps)
    poisoned = bad | _poisoned(block[T_POISON])
    return {name: np.where(poisoned, np.nan, values[name]) for name in TRACKING_METRICS}


_STEP_METRICS = ("overshoot_pct", "rise_time", "settling_time")


def _lanes_by_trajectory(traj_of_lane: np.ndarray, n_trajectories: int) -> list:
    """(trajectory, its lanes) pairs: a slice of all lanes when there is one trajectory."""
    if n_trajectories == 1:
        return [(0, slice(None))]
    order = np.argsort(traj_of_lane, kind="stable")
    edges = np.searchsorted(traj_of_lane[order], np.arange(n_trajectories + 1))
    return [(u, order[edges[u] : edges[u + 1]]) for u in range(n_trajectories)
            if edges[u + 1] > edges[u]]  # fmt: skip


def _step_values(
    plan: MetricPlan,
    seg: np.ndarray,
    u: int,
    lanes: slice | np.ndarray,
    settings: MetricSettings,
    axis: int,
    out: dict[str, np.ndarray],
    row: int,
) -> None:
    """Overshoot, rise and settling time of ``lanes`` (flying trajectory u) from their
    segments of ``axis``, into ``out[name][row, lanes]``: the largest over the segments (NaN if
    any segment has not settled), the rise time of the first; NaN without segments."""
    t = plan.t
    qs = [q for q in range(plan.seg_count[u]) if plan.seg_axis[u, q] == axis]
    if not qs:
        return
    overshoots, settlings = [], []
    for q in qs:
        s = seg[lanes, q]
        initial, final = plan.seg_initial[u, q], plan.seg_final[u, q]
        last = int(plan.seg_k1[u, q])
        t_start, t_end = float(plan.seg_t_start[u, q]), float(plan.seg_t_end[u, q])
        step = final - initial
        overshoots.append(100.0 * np.maximum(s[:, S_EXCESS], 0.0) / abs(step))
        # Entry into the band for good: between the last sample outside and the next, by
        # linear interpolation of the deviation through the band's edge.
        band = plan.band[lanes] * abs(step)
        last_out = s[:, S_LAST_OUT].astype(np.int64)
        after = np.minimum(last_out + 1, t.size - 1)
        dev_out, dev_in = s[:, S_DEV_OUT], s[:, S_DEV_IN]
        step_dev = np.where(dev_out == dev_in, 1.0, dev_out - dev_in)
        t_in = t[last_out] + (dev_out - band) / step_dev * (t[after] - t[last_out])
        dwell = settings.required_dwell(t_start, t_end)
        settled = (last_out < last) & (t[last] - t_in >= dwell - plan.tol)
        outside = s[:, S_OUTSIDE] != 0.0
        settlings.append(np.where(outside, np.where(settled, t_in - t_start, np.nan), 0.0))
        if plan.seg_first[u, q]:
            out["rise_time"][row, lanes] = s[:, S_T_HIGH] - s[:, S_T_LOW]
    # np.max propagates NaN: a segment that never settles makes the settling time NaN.
    out["overshoot_pct"][row, lanes] = np.max(overshoots, axis=0)
    out["settling_time"][row, lanes] = np.max(settlings, axis=0)


def tracking_values(
    plan: MetricPlan,
    acc: np.ndarray,
    seg: np.ndarray,
    traj_of_lane: np.ndarray,
    bad: np.ndarray,
    settings: MetricSettings,
) -> dict[str, np.ndarray]:
    """The tracking metrics (:data:`~quadsim.simulation.metrics.TRACKING_METRICS`) of the
    first tracked signal (its segments those of axis 0) for every lane."""
    values = _tracking_arrays(plan, acc, seg, traj_of_lane, bad, settings, (0,))
    return {name: v[0] for name, v in values.items()}


def _input_arrays(plan: MetricPlan, acc: np.ndarray, bad: np.ndarray, n_inputs: int) -> dict:
    """Effort and chattering (:data:`~quadsim.simulation.metrics.INPUT_METRICS`) of the inputs
    c < n_inputs as (input, lane) arrays; NaN where ``bad`` or where the input was not finite."""
    n_lanes = acc.shape[0]
    block = np.ascontiguousarray(
        acc[:, INPUTS : INPUTS + 4 * n_inputs].reshape(n_lanes, n_inputs, 4).transpose(2, 1, 0)
    )
    duration = plan.t[-1] - plan.t[0]
    with np.errstate(all="ignore"):
        values = {"effort": block[I_EFFORT], "chattering": block[I_VARIATION] / duration}
    poisoned = bad | _poisoned(block[I_POISON])
    return {name: np.where(poisoned, np.nan, values[name]) for name in INPUT_METRICS}


def input_values(plan: MetricPlan, acc: np.ndarray, bad: np.ndarray) -> dict:
    """Effort and chattering of the first input for every lane."""
    return {name: v[0] for name, v in _input_arrays(plan, acc, bad, 1).items()}


def finalize(
    plan: MetricPlan,
    acc: np.ndarray,
    seg: np.ndarray,
    traj_of_lane: np.ndarray,
    settings: MetricSettings,
    diverged_at: np.ndarray,
    dt: float,
    rotor_on: np.ndarray | None,
    input_names: Sequence[str],
) -> dict[str, np.ndarray]:
    """Every metric column of the summary, in its order, from the accumulators.

    Parameters
    ----------
    settings : MetricSettings
        The percentage floor and the settling dwell (the lanes' windows and bands are in
        ``plan``).
    diverged_at : ndarray of int64, shape (L,)
        First sample outside the envelope, -1 if none: such a lane's metrics are NaN.
    rotor_on : ndarray of bool or None
        Lanes with the rotor model; None when no lane of the batch has it (no
        ``rotor_saturation_fraction`` column).
    input_names : sequence of str
        Names of the four inputs (column prefixes).
    """
    diverged = diverged_at >= 0
    columns: dict[str, np.ndarray] = {}
    tracking = _tracking_arrays(plan, acc, seg, traj_of_lane, diverged, settings, _SEGMENT_AXIS)
    for s, name in enumerate(TRACKED):
        columns.update({f"{name}_{metric}": v[s] for metric, v in tracking.items()})
    inputs = _input_arrays(plan, acc, diverged, len(input_names))
    for c, name in enumerate(input_names):
        columns.update({f"{name}_{metric}": v[c] for metric, v in inputs.items()})
    n_samples = plan.t.size
    u1_bad = diverged | _poisoned(acc[:, INPUTS + I_POISON])
    columns["thrust_negative_fraction"] = np.where(u1_bad, np.nan,
                                                   acc[:, NEGATIVE_COUNT] / n_samples)  # fmt: skip
    tilt_bad = diverged | _poisoned(acc[:, COS_POISON])
    with np.errstate(invalid="ignore"):
        tilt = np.degrees(np.arccos(np.clip(acc[:, COS_MIN], -1.0, 1.0)))
    columns["max_tilt_deg"] = np.where(tilt_bad, np.nan, tilt)
    columns["guard_fraction"] = np.where(tilt_bad, np.nan, acc[:, GUARD_COUNT] / n_samples)
    if rotor_on is not None:
        sat_bad = diverged | ~rotor_on | _poisoned(acc[:, SATURATED_POISON])
        columns["rotor_saturation_fraction"] = np.where(
            sat_bad, np.nan, acc[:, SATURATED_COUNT] / n_samples
        )
    z_bad = diverged | _poisoned(acc[:, TRACK + 6 * 2 + T_POISON])
    columns["z_min"] = np.where(z_bad, np.nan, acc[:, Z_MIN])
    columns["ground_contact_time"] = np.where(z_bad, np.nan, acc[:, CONTACT])
    columns["diverged"] = diverged
    columns["t_diverged"] = np.where(diverged, diverged_at * dt, np.nan)
    return columns
