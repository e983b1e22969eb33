"""Direct (reference) online Grünwald–Letnikov operator: the full sum at every step."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsim.foundation.allocator import POOL
from quadsim.fractional.compiled import DIRECT, Bank, empty_bank_fields
from quadsim.fractional.online import OnlineFractionalOperator
from quadsim.fractional.weights import gl_weights

__all__ = ["DirectOperator"]


class DirectOperator(OnlineFractionalOperator):
    """Online GL operator evaluating the full sum :math:`\\sum_{j \\le n} w_j x_{n-j}` each step.

    This is the reference: exact up to the round-off of one dot product,
    :math:`O(n \\varepsilon) \\sum_j |w_j| \\max|x|` in the worst case (BLAS summation).

    Cost and memory
    ---------------
    Step ``n`` costs :math:`O(n L)` flops (one BLAS matrix-vector product per distinct order),
    so a run of ``N`` steps costs :math:`O(N^2 L)`. Memory: the whole history, ``N L`` doubles
    (lane-major), plus ``N`` doubles of weights per distinct order.

    Parameters
    ----------
    order, dt, shape, n_steps
        See :class:`~quadsim.fractional.OnlineFractionalOperator`. No options.
    """

    method = "direct"

    def __init__(
        self, order: ArrayLike, dt: float, shape: tuple[int, ...], n_steps: int, **options: Any
    ) -> None:
        super().__init__(order, dt, shape, n_steps, **options)
        n_lanes, n_steps = self._n_lanes, self.n_steps
        # Weights stored time-reversed so that the window for step n is the contiguous tail
        # reversed_weights[:, N-1-n:], aligned with history[:n+1].
        self._reversed_weights = np.ascontiguousarray(
            gl_weights(self._group_orders, n_steps)[:, ::-1]
        )
        # Lanes are permuted so that each distinct order owns a contiguous block of rows of the
        # lane-major history: one BLAS matrix-vector product per order, no per-lane work.
        if self.n_groups > 1:
            self._lane_permutation = np.argsort(self._lane_group, kind="stable")
            self._lane_unpermutation = np.argsort(self._lane_permutation)
            counts = np.bincount(self._lane_group, minlength=self.n_groups)
            bounds = np.concatenate(([0], np.cumsum(counts)))
            self._group_slices = [slice(int(a), int(b)) for a, b in itertools.pairwise(bounds)]
            self._sum_buffer = np.empty(n_lanes)
        # Every column is written before it is read (lags <= n): a reused buffer need not be
        # cleared.
        self._history = POOL.empty((n_lanes, n_steps))

    def _compiled_bank(self) -> Bank:
        # Rows in lane order (the numpy step's permutation is for its BLAS products only).
        fields = empty_bank_fields()
        fields.update(
            history=self._history,
            weights=self._reversed_weights,
            wrow=self._lane_group.astype(np.int64),
            scale=np.ascontiguousarray(self._lane_scale),
        )
        return Bank(DIRECT, **fields)

    def _step_impl(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        n, n_steps = self.n, self.n_steps
        past = self._history[:, : n + 1]
        if self.n_groups == 1:
            self._history[:, n] = x
            return past @ self._reversed_weights[0, n_steps - 1 - n :]
        self._history[:, n] = x[self._lane_permutation]
        for group, lanes in enumerate(self._group_slices):
            # `@` then a copy: np.dot(..., out=) bypasses BLAS for strided rows (3x slower).
            self._sum_buffer[lanes] = past[lanes] @ self._reversed_weights[group, n_steps - 1 - n :]
        return self._sum_buffer[self._lane_unpermutation]

    def _large_buffers(self) -> list[str]:
        return ["_history"]

    def _reset_impl(self) -> None:
        # Columns beyond n are never read before being written, so the history need not be
        # cleared; zeroing it keeps the state unambiguous for inspection.
        self._history.fill(0.0)
