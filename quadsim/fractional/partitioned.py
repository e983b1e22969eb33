"""Exact online Grünwald–Letnikov operator by non-uniformly partitioned FFT convolution."""

from __future__ import annotations

import collections
import operator
import weakref
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsim.foundation.allocator import POOL
from quadsim.fractional.compiled import (
    LOOP_SEGMENT,
    PARTITIONED,
    Bank,
    empty_bank_fields,
    far_fft_blocks,
)
from quadsim.fractional.online import OnlineFractionalOperator
from quadsim.fractional.weights import gl_weights

__all__ = ["PartitionedOperator"]


class PartitionedOperator(OnlineFractionalOperator):
    """Exact online GL operator at near-linear total cost (partitioned FFT convolution).

    The lags of the GL sum are split into a near field :math:`0 \\le j < b` and far-field
    segments :math:`[s_k, 2 s_k)`, :math:`s_k = 2^k b`:

    .. math::

        \\sum_{j=0}^{n} w_j x_{n-j} = \\underbrace{\\sum_{j<b} w_j x_{n-j}}_{\\text{direct}}
        + \\sum_k \\sum_{m} \\big(w_{[s_k, 2s_k)} * x_{[m s_k, (m+1) s_k)}\\big)(n).

    The near field is summed directly at every step. For segment :math:`k`, each input block
    :math:`[m s_k, (m+1) s_k)` is convolved with the weight segment by one zero-padded real FFT
    of length :math:`2 s_k` as soon as the block is complete; because the segment starts at lag
    :math:`s_k`, the :math:`2 s_k - 1` outputs it feeds, :math:`n \\ge (m+1) s_k`, all lie in the
    future and are added to an accumulator. This is the non-uniformly partitioned convolution of
    zero-latency audio convolution (Gardner 1995) and of Hairer, Lubich & Schlichte (1985), with
    the segment spectra precomputed because the weights and `n_steps` are known.

    Accuracy: the same sum as :class:`~quadsim.fractional.DirectOperator`, reordered; the
    difference is round-off, :math:`O(\\varepsilon \\log N) \\sum_j |w_j| \\max|x|` (measured below
    1e-14 relative to that scale, see ``docs/benchmarks.md``).

    Cost and memory
    ---------------
    Step cost is :math:`O(b L)` plus, amortised, :math:`O(L \\log s_k)` per segment, i.e.
    :math:`O(L (b + \\log^2 N))` per step and :math:`O(N L (b + \\log^2 N))` per run (the FFT
    work arrives in bursts: the step that completes a block of :math:`s_k` samples does
    :math:`O(s_k L \\log s_k)`). Memory: history and far-field accumulator, ``2 N L`` doubles;
    near-field weights, ``b L`` doubles (``b`` if all lanes share one order); segment spectra,
    about ``2 N`` complex numbers per distinct order.

    Parameters
    ----------
    order, dt, shape, n_steps
        See :class:`~quadsim.fractional.OnlineFractionalOperator`.
    near_field : int, optional
        Number of lags :math:`b` summed directly (default 64); a power of two keeps every FFT a
        power of two. Small values shift work from the direct sum to small FFTs.
    """

    method = "partitioned"

    def __init__(
        self,
        order: ArrayLike,
        dt: float,
        shape: tuple[int, ...],
        n_steps: int,
        *,
        near_field: int = 64,
        **options: Any,
    ) -> None:
        super().__init__(order, dt, shape, n_steps, **options)
        near_field = operator.index(near_field)
        if near_field < 1:
            raise ValueError(f"near_field must be at least 1, got {near_field}")
        self.near_field = near_field
        n_steps, n_lanes = self.n_steps, self._n_lanes

        # Segment [s, 2s) is needed only if some output n < N can reach lag s.
        sizes = []
        size = near_field
        while size < n_steps:
            sizes.append(size)
            size *= 2
        self._segment_sizes = tuple(sizes)
        # The compiled loop sums the short segments itself (LOOP_SEGMENT), the rest by FFT.
        self._loop_sizes = tuple(s for s in sizes if s <= LOOP_SEGMENT)
        tables = _weight_tables(self._group_orders, self._segment_sizes, self._loop_sizes,
                                near_field)  # fmt: skip
        self._tables = tables  # holds the shared tables as long as this operator lives
        self._loop_weights, self._loop_levels = tables.loop_weights, tables.loop_levels
        self._near_by_group = tables.near_by_group
        if self.n_groups == 1:
            self._near_weights = tables.near_by_group[0]
        else:
            self._near_weights = np.ascontiguousarray(tables.near_by_group[self._lane_group])
        self._sizes, self._spectrum_offsets = tables.sizes, tables.offsets
        self._spectra = tables.spectra
        self._row_group = self._lane_group.astype(np.int64)
        # Lane-major (time along the last, contiguous axis): the block FFTs run along
        # contiguous rows, 2-2.5x faster than along the strided time axis of (N, L).
        # Every history column is written before it is read (near field: lags <= n; far
        # field: completed blocks), so a reused buffer need not be cleared; the far-field
        # accumulator must start at zero.
        self._history = POOL.empty((n_lanes, n_steps))
        self._far_field = POOL.zeros((n_lanes, n_steps))

    @property
    def chunk_length(self) -> int | None:  # type: ignore[override]
        # The compiled loop sums the segments up to LOOP_SEGMENT as their blocks complete; the
        # far field of sample n from a longer segment s is complete once the block holding
        # n - s is, so a chunk may be as long as the shortest FFT segment (None: no FFT).
        fft_sizes = self._segment_sizes[len(self._loop_sizes) :]
        return fft_sizes[0] if fft_sizes else None

    def _compiled_bank(self) -> Bank:
        fields = empty_bank_fields()
        fields.update(
            history=self._history,
            far=self._far_field,
            weights=self._near_by_group,
            far_weights=self._loop_weights,
            levels=self._loop_levels,
            wrow=self._row_group,
            scale=np.ascontiguousarray(self._lane_scale),
        )
        return Bank(PARTITIONED, **fields)

    def after_chunk(self, samples_done: int, rows: tuple[int, int] | None = None) -> None:
        # After the compiled loop: the FFT segments (those the loop does not sum) whose block
        # ends at samples_done (the chunk length divides every such block boundary).
        self._far_field_of_blocks(len(self._loop_sizes), samples_done, rows)

    def _far_field_of_blocks(
        self, first: int, block_end: int, rows: tuple[int, int] | None = None
    ) -> None:
        """Add the far field of the input blocks that end at ``block_end``, segments
        ``first`` on, to the outputs ``block_end, block_end + 1, ...``
        (:func:`~quadsim.fractional.compiled.far_fft_blocks`).

        Parameters
        ----------
        first : int
            The first segment (0: all; the compiled loop sums the shorter ones itself).
        block_end : int
            One past the last sample pushed.
        rows : (int, int), optional
            Only the flat lanes ``start <= row < stop`` (default: all). Lanes are independent,
            so disjoint row ranges may be updated concurrently (``quadsim.simulation.driver`` does).
        """
        start, stop = (0, self._n_lanes) if rows is None else rows
        far_fft_blocks(self._history, self._far_field, self._spectra, self._spectrum_offsets,
                       self._sizes, first, start, stop, block_end, self._row_group)  # fmt: skip

    def _step_impl(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        n, near_field = self.n, self.near_field
        self._history[:, n] = x
        first = max(0, n - near_field + 1)
        recent = self._history[:, first : n + 1]
        if self.n_groups == 1:
            value = recent @ self._near_weights[near_field - (n + 1 - first) :]
        else:
            value = np.einsum(
                "lj,lj->l", self._near_weights[:, near_field - (n + 1 - first) :], recent
            )
        value += self._far_field[:, n]

        # The sample just stored completes a block of every segment size dividing n + 1.
        if (n + 1) % near_field == 0:
            self._far_field_of_blocks(0, n + 1)
        return value

    def _reset_impl(self) -> None:
        self._history.fill(0.0)
        self._far_field.fill(0.0)

    def _large_buffers(self) -> list[str]:
        return ["_history", "_far_field"]


class _WeightTables:
    """The GL weights of a set of distinct orders over one run, in the forms the steps read.

    Operators of a batch with the same orders and run length (FOSMC, robust and adaptive FOSMC
    of one beta: seven operators, two distinct sets, on the paper square) share one: the
    weights and their spectra are computed once and held once. Nothing writes them.
    """

    __slots__ = ("__weakref__", "loop_levels", "loop_weights", "near_by_group", "offsets",
                 "sizes", "spectra")  # fmt: skip

    def __init__(self, orders: NDArray[np.float64], sizes: tuple[int, ...],
                 loop_sizes: tuple[int, ...], near_field: int) -> None:  # fmt: skip
        weights = gl_weights(orders, 2 * sizes[-1] if sizes else near_field)
        # Per loop segment [s, 2s): w_{2s-1} .. w_s, reversed (compiled._far_blocks4).
        blocks, levels, offset = [], [], 0
        for s in loop_sizes:
            blocks.append(weights[:, s : 2 * s][:, ::-1])
            levels.append((s, offset))
            offset += s
        self.loop_weights = np.ascontiguousarray(
            np.concatenate(blocks, axis=1) if blocks else np.zeros((1, 1))
        )
        self.loop_levels = np.array(levels, dtype=np.int64).reshape(-1, 2)
        # Near-field weights time-reversed: column i multiplies x_{n - (b-1) + i}, one row per
        # distinct order (the compiled loop picks rows by the lanes' groups).
        self.near_by_group = np.ascontiguousarray(weights[:, :near_field][:, ::-1])
        # Spectra of the weight segments, (G, s + 1) each, side by side in one array for
        # compiled.far_fft_blocks.
        self.sizes = np.array(sizes, dtype=np.int64)
        self.offsets = np.cumsum([0, *(s + 1 for s in sizes)])[:-1].astype(np.int64)
        self.spectra = np.ascontiguousarray(
            np.concatenate(
                [np.fft.rfft(weights[:, s : 2 * s], n=2 * s, axis=-1) for s in sizes]
                or [np.zeros((orders.shape[0], 1), dtype=complex)],
                axis=1,
            )
        )


#: The tables alive, by (orders, segment lengths, loop lengths, near field): weakly held, so an
#: entry lasts as long as some operator uses it and a sweep's many orders do not accumulate.
_TABLES: weakref.WeakValueDictionary[tuple, _WeightTables] = weakref.WeakValueDictionary()


#: The last few small tables made, held strongly: a series of short runs of the same orders
#: (one vehicle simulated again and again, a tuning loop) computes them once, not once per run.
_RECENT: collections.deque[_WeightTables] = collections.deque(maxlen=8)
#: Largest table kept in :data:`_RECENT` [bytes] (a 60 s run at 1 ms: about 2 MB per order).
RECENT_MAX_BYTES = 4 * 2**20


def _weight_tables(orders: NDArray[np.float64], sizes: tuple[int, ...],
                   loop_sizes: tuple[int, ...], near_field: int) -> _WeightTables:  # fmt: skip
    key = (orders.tobytes(), sizes, loop_sizes, near_field)
    tables = _TABLES.get(key)
    if tables is None:
        tables = _WeightTables(orders, sizes, loop_sizes, near_field)
        _TABLES[key] = tables
        size = tables.spectra.nbytes + tables.loop_weights.nbytes + tables.near_by_group.nbytes
        if size <= RECENT_MAX_BYTES:
            _RECENT.append(tables)
    return tables
