r"""The online operators' per-sample step for the compiled loop.

Every online method (:mod:`quadsim.fractional`) can hand its buffers to the compiled time loop
as a :class:`Bank` (:meth:`OnlineFractionalOperator.compiled_bank`); the loop then advances it
one lane's four channels at a time with :func:`step4`, the same sum

.. math:: y_n = \Delta t^{-a} \sum_{j=0}^{n} w_j x_{n-j}

as the numpy ``step`` of the method (the operations of a sum may be ordered differently, a
round-off difference, see ``tests/simulation/test_compiled_equals_oracle.py``). Work that is not per
sample, the far-field FFT blocks of the partitioned method's long segments (:func:`far_fft_blocks`,
numpy's FFT compiled by rocket-fft), runs between chunks of samples
(:meth:`OnlineFractionalOperator.after_chunk`); its short segments are summed here, in the
loop (:data:`LOOP_SEGMENT`). Once a bank has been stepped by the compiled loop, the operator's
own ``step`` must not be used on it again without ``reset``.

Reproducibility: the near field (:func:`_near4`) and the loop's far-field segments
(:func:`_far_blocks4`) are compiled with ``fastmath={"reassoc"}``, which lets LLVM sum in SIMD
partial sums; how many depends on the vector width it picks for the CPU. So results are
bitwise the same from run to run, thread count to thread count and batch to batch on one
machine, and agree to round-off (about 1e-16 relative) between machines of different vector
widths. Strict left-to-right sums make the loop about 1.5x slower (FOSMC, 2048 lanes x 500
steps, CPU per vehicle-step; ``python benchmarks/bench_loop_cpu.py``).

A bank holds the rows ``r = 4 j + c`` (lane j, channel c). Fields a method does not use are
1 x 1 placeholders, so every bank has the same numba type and one compiled loop serves every
method (the method is a run-time branch).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from quadsim.foundation.jit import jit

__all__ = [
    "DIRECT",
    "LOOP_SEGMENT",
    "PARTITIONED",
    "SOE",
    "STATE_SPACE",
    "WINDOW",
    "Bank",
    "empty_bank_fields",
    "far_fft_blocks",
    "step4",
]

#: Method codes of :attr:`Bank.method`.
PARTITIONED, DIRECT, WINDOW, SOE, STATE_SPACE = 0, 1, 2, 3, 4

#: Far-field segments of the partitioned method up to this length [samples] are summed
#: directly in the compiled loop when their input block completes (:func:`_far_blocks4`);
#: longer ones by FFT between chunks, which can then be as long as the shortest FFT segment.
#: Summed directly, a segment of length s costs s multiply-adds per sample and row, about
#: 0.14 ns each vectorised; a batched scipy.fft block about 15-20 ns per sample and row at
#: any length up to 256, and more with few rows, where the per-call cost of numpy and scipy
#: dominates. Measured (FOSMC, ns CPU per vehicle-step, one thread; paper_square with all six
#: built-ins, s): 64: 627-630 at 2048 lanes x 500 steps, 2.92 s loop at 512 x 8000, 0.71-0.76;
#: 128: 625-633, 2.87 s, 0.65-0.68; 256: 614-620, 2.94 s, 0.60-0.62.
LOOP_SEGMENT = 256

#: Target size (doubles) of the zero-padded input block of one far-field FFT: a few hundred
#: rows per transform keep the block and its spectrum in cache; one transform over thousands
#: of lanes makes temporaries of tens of MB and is about 2x slower. Each row's transform is the same
#: whatever the rows around it, so the blocking changes no value.
FFT_VALUES = 2**18


class Bank(NamedTuple):
    r"""Buffers of one online operator over R rows, in the compiled loop's layout.

    Attributes
    ----------
    method : int
        :data:`PARTITIONED`, :data:`DIRECT`, :data:`WINDOW`, :data:`SOE` or :data:`STATE_SPACE`.
    history : ndarray, shape (R, H)
        Past inputs: the whole history (partitioned, direct) or a ring of the last H samples
        (window, soe), slot ``n % H`` holding :math:`x_n`.
    far : ndarray, shape (R, N)
        Far-field accumulator of the partitioned method.
    weights : ndarray, shape (G, W)
        GL weights: time-reversed near-field weights (partitioned, direct), or
        :math:`w_0 \dots w_{H-1}` (window, soe head); the state-space method keeps its output
        row ``C`` here (W = M).
    far_weights : ndarray, shape (G, F)
        Partitioned: for each far-field segment [s, 2s) the loop sums, its GL weights in
        reverse order (see :func:`_far_blocks4`), side by side.
    levels : ndarray of int64, shape (K, 2)
        Partitioned: the length s of each far-field segment [s, 2s) the loop sums, ascending,
        and the offset of its weights in ``far_weights``.
    wrow : ndarray of int64, shape (R,)
        Row of ``weights`` (and of ``decay``/``gain``) each row uses.
    scale : ndarray, shape (R,)
        :math:`\Delta t^{-a}` per row (1 for the state-space method).
    modes : ndarray, shape (R, M)
        Recursion states: sum-of-exponentials modes, or the filter state (state space).
    decay : ndarray, shape (G, 1, M)
        SOE: :math:`1 - e^{-s_i}`; state space: the diagonal of the transition matrix ``A``
        (the filters are in modal form, so a step costs O(M), not O(M^2)).
    gain : ndarray, shape (G, M)
        SOE: amplitudes :math:`c_i e^{-s_i K}`; state space: the input column ``B``.
    feedthrough : ndarray, shape (G,)
        State space: the direct term ``D``.
    """

    method: int
    history: np.ndarray
    far: np.ndarray
    weights: np.ndarray
    far_weights: np.ndarray
    levels: np.ndarray
    wrow: np.ndarray
    scale: np.ndarray
    modes: np.ndarray
    decay: np.ndarray
    gain: np.ndarray
    feedthrough: np.ndarray


def empty_bank_fields() -> dict[str, np.ndarray]:
    """Placeholders for the fields a method does not use (same dtypes and ranks)."""
    return {
        "history": np.zeros((1, 1)),
        "far": np.zeros((1, 1)),
        "weights": np.zeros((1, 1)),
        "far_weights": np.zeros((1, 1)),
        "levels": np.zeros((0, 2), dtype=np.int64),
        "wrow": np.zeros(1, dtype=np.int64),
        "scale": np.ones(1),
        "modes": np.zeros((1, 1)),
        "decay": np.zeros((1, 1, 1)),
        "gain": np.zeros((1, 1)),
        "feedthrough": np.zeros(1),
    }


@jit(fastmath={"reassoc"}, nogil=True, _nrt=False)
def _near4(history, weights, row0, g0, g1, g2, g3, w_start, x_start, length, out):
    """Reversed-weight dot products of rows row0..row0+3 (weight rows g0..g3) over ``length``
    lags: ``out[c] = sum_m weights[g_c, w_start + m] * history[row0 + c, x_start + m]``.

    Compiled on its own, not inlined into the loop, because of ``fastmath={"reassoc"}``: it
    lets LLVM reorder each channel's sum into SIMD partial sums (numba inlines at the IR
    level, where the caller's flags would apply). Four channels per pass share the loop
    overhead. Measured 2.7x faster than sixteen scalar chains (79 against 210 ns per
    vehicle-step for 2 operators x 4 channels x 64 lags). Only the order of the additions
    changes (round-off); no other fast-math flag is set, so NaN and infinity propagate as
    in the oracle. Indices are unsigned: numba then emits no negative-index wrap-around per
    access, which kept the loop from vectorizing.
    """
    a0 = a1 = a2 = a3 = 0.0
    r1, r2, r3 = row0 + 1, row0 + 2, row0 + 3
    for m in range(length):
        o = w_start + np.uint64(m)
        i = x_start + np.uint64(m)
        a0 += weights[g0, o] * history[row0, i]
        a1 += weights[g1, o] * history[r1, i]
        a2 += weights[g2, o] * history[r2, i]
        a3 += weights[g3, o] * history[r3, i]
    out[0] = a0
    out[1] = a1
    out[2] = a2
    out[3] = a3


@jit(fastmath={"reassoc"}, nogil=True, _nrt=False)
def _far_blocks4(history, far, far_weights, levels, row0, g0, g1, g2, g3, done):
    r"""Add the far-field contribution of every input block that sample ``done - 1`` completes.

    For each loop segment length s dividing ``done`` (``levels[i] = (s, offset)``), block
    :math:`[d - s, d)`, d = ``done``, reaches the outputs :math:`d + \tau`,
    :math:`0 \le \tau < 2s - 1`, through the lags :math:`[s, 2s)`:

    .. math:: far_{d+\tau} \mathrel{+}= \sum_{p} x_{d-s+p}\, w_{s+\tau-p},
              \quad \max(0, \tau - s + 1) \le p \le \min(s - 1, \tau).

    ``far_weights[g, offset + k]`` holds :math:`w_{2s-1-k}`, :math:`0 \le k < s`, so that
    each output is a dot product of two ascending ranges, four channels at a time, which
    ``reassoc`` lets LLVM vectorise as in :func:`_near4` (only the order of each sum's
    additions changes). Outputs past the run's end are skipped.
    """
    n_total = far.shape[1]
    r1, r2, r3 = row0 + 1, row0 + 2, row0 + 3
    for li in range(levels.shape[0]):
        size = levels[li, 0]
        if done % size != 0:
            break  # the lengths are b, 2b, 4b, ...: none longer divides done either
        offset = levels[li, 1]
        start = done - size
        n_out = 2 * size - 1
        if n_out > n_total - done:
            n_out = n_total - done
        for tau in range(n_out):
            p_lo = tau - size + 1
            if p_lo < 0:
                p_lo = 0
            p_hi = tau + 1
            if p_hi > size:
                p_hi = size
            # _near4's loop, written out: calling _near4 here (returning a tuple) measured
            # 5 % slower over the whole loop (643-664 against 614-623 ns per vehicle-step).
            w_start = np.uint64(offset + size - 1 - tau + p_lo)
            x_start = np.uint64(start + p_lo)
            a0 = a1 = a2 = a3 = 0.0
            for m in range(p_hi - p_lo):
                o = w_start + np.uint64(m)
                i = x_start + np.uint64(m)
                a0 += far_weights[g0, o] * history[row0, i]
                a1 += far_weights[g1, o] * history[r1, i]
                a2 += far_weights[g2, o] * history[r2, i]
                a3 += far_weights[g3, o] * history[r3, i]
            t = done + tau
            far[row0, t] += a0
            far[r1, t] += a1
            far[r2, t] += a2
            far[r3, t] += a3


@jit(inline="always")
def _ring_sum(history, weights, r, g, n):
    """sum_{i <= min(n, H-1)} w_i x_{n-i} over the ring of row r (sample n stored)."""
    size = history.shape[1]
    last = n if n < size - 1 else size - 1
    total = 0.0
    for i in range(last + 1):
        total += weights[g, i] * history[r, (n - i) % size]
    return total


@jit(inline="always")
def step4(bank, lane, n, x, out):
    """Push sample n of the four channels of ``lane`` (inputs ``x[0:4]``); ``out`` <- D^a x.

    Parameters
    ----------
    bank : Bank
        The operator (rows ``4 lane .. 4 lane + 3``).
    lane : int
        Lane index within the operator's rows.
    n : int
        Sample index, 0 at t = 0; samples must arrive in order, n = 0, 1, 2, ...
    x : ndarray, shape (4,)
        The inputs :math:`x_n` of the channels z, phi, theta, psi.
    out : ndarray, shape (4,)
        Written with :math:`D^a x(t_n)` per channel.
    """
    row0 = 4 * lane
    method = bank.method
    if method == PARTITIONED or method == DIRECT:
        for c in range(4):
            bank.history[row0 + c, n] = x[c]
        b = bank.weights.shape[1]
        first = n - b + 1
        if first < 0:
            first = 0
        length = n + 1 - first
        wrow = bank.wrow
        _near4(bank.history, bank.weights, row0, wrow[row0], wrow[row0 + 1], wrow[row0 + 2],
               wrow[row0 + 3], np.uint64(b - length), np.uint64(first), length, out)  # fmt: skip
        if method == PARTITIONED:
            for c in range(4):
                out[c] = (out[c] + bank.far[row0 + c, n]) * bank.scale[row0 + c]
            if bank.levels.shape[0] > 0 and (n + 1) % bank.levels[0, 0] == 0:
                _far_blocks4(bank.history, bank.far, bank.far_weights, bank.levels, row0,
                             wrow[row0], wrow[row0 + 1], wrow[row0 + 2], wrow[row0 + 3],
                             n + 1)  # fmt: skip
        else:
            for c in range(4):
                out[c] = out[c] * bank.scale[row0 + c]
    elif method == WINDOW:
        size = bank.history.shape[1]
        for c in range(4):
            r = row0 + c
            bank.history[r, n % size] = x[c]
            out[c] = _ring_sum(bank.history, bank.weights, r, bank.wrow[r], n) * bank.scale[r]
    elif method == SOE:
        size = bank.history.shape[1]
        n_modes = bank.modes.shape[1]
        for c in range(4):
            r = row0 + c
            g = bank.wrow[r]
            evicted = bank.history[r, n % size]  # x_{n-K}, zero before K samples
            bank.history[r, n % size] = x[c]
            value = _ring_sum(bank.history, bank.weights, r, g, n)
            tail = 0.0
            for m in range(n_modes):
                u = bank.modes[r, m]
                u = (u - bank.decay[g, 0, m] * u) + evicted
                bank.modes[r, m] = u
                tail += bank.gain[g, m] * u
            out[c] = (value + tail) * bank.scale[r]
    else:  # STATE_SPACE, diagonal: y_n = D x_n + sum_m C_m s_m, s_m <- A_m s_m + B_m x_n
        n_states = bank.modes.shape[1]
        for c in range(4):
            r = row0 + c
            g = bank.wrow[r]
            xc = x[c]
            y = bank.feedthrough[g] * xc
            for m in range(n_states):
                state = bank.modes[r, m]
                y += bank.weights[g, m] * state
                bank.modes[r, m] = bank.decay[g, 0, m] * state + bank.gain[g, m] * xc
            out[c] = y


@jit(nogil=True)
def far_fft_blocks(history, far, spectra, offsets, sizes, first, r0, r1, done, lane_group):
    r"""Add the far field of every FFT segment whose input block ends at sample ``done``.

    For segment i >= ``first`` of length s = ``sizes[i]`` dividing ``done`` (the lengths are
    b, 2b, 4b, ...: the first that does not divide ends the search), the block
    :math:`x_{[d-s, d)}` of rows ``r0 <= r < r1`` is convolved with the weights
    :math:`w_{[s, 2s)}` by one zero-padded real FFT of length 2s, and its :math:`2s - 1`
    outputs are added to ``far[r, d:]`` (those before the run's end).

    Parameters
    ----------
    history, far : ndarray, (rows, N)
        The inputs pushed so far and the far-field accumulator.
    spectra : complex ndarray, (G, sum of (s + 1))
        The weight segments' spectra, one row per distinct order, segment i at
        ``offsets[i]``.
    offsets, sizes : int64 ndarray, (segments,)
    first : int
        The first segment summed here (the loop sums the shorter ones; 0: all).
    r0, r1 : int
        The rows of this call; disjoint row ranges may run in concurrent threads.
    done : int
        Samples pushed so far.
    lane_group : int64 ndarray, (rows,)
        Each row's order (row of ``spectra``).

    Compiled without the GIL, so the threads of :mod:`quadsim.simulation.driver` run their far
    fields in parallel; through scipy.fft, two threads making small FFT calls at once hand the
    GIL to each other at every call, and the six-controller paper square spent 0.31 s there
    against 0.21 s on one thread.
    """
    n_total = far.shape[1]
    if done >= n_total:
        return
    for i in range(first, sizes.shape[0]):
        size = sizes[i]
        if done % size != 0:
            break
        n_fft = 2 * size
        stop = min(n_total, done + n_fft - 1)
        at = offsets[i]
        step = max(1, FFT_VALUES // n_fft)
        for a in range(r0, r1, step):
            b = min(r1, a + step)
            spectrum = np.fft.rfft(history[a:b, done - size : done], n_fft)
            for r in range(b - a):
                g = lane_group[a + r]
                for f in range(size + 1):
                    spectrum[r, f] *= spectra[g, at + f]
            contribution = np.fft.irfft(spectrum, n_fft)
            for r in range(b - a):
                for t in range(stop - done):
                    far[a + r, done + t] += contribution[r, t]
