"""Short-memory (sliding window) online Grünwald–Letnikov operator, explicitly approximate."""

from __future__ import annotations

import operator
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsim.fractional._recent import RecentWeightedSum
from quadsim.fractional.compiled import WINDOW, Bank, empty_bank_fields
from quadsim.fractional.online import OnlineFractionalOperator
from quadsim.fractional.weights import gl_weights

__all__ = ["WindowOperator"]


class WindowOperator(OnlineFractionalOperator):
    """Short-memory GL operator: only the last `length` lags, :math:`\\sum_{j<\\ell} w_j x_{n-j}`.

    **Approximate.** The dropped tail is
    :math:`e_n = \\Delta t^{-a} \\sum_{j=\\ell}^{n} w_j x_{n-j}`, bounded by
    :math:`\\Delta t^{-a} (\\sum_{j=\\ell}^{n} |w_j|) \\max |x|` and equal to it for a constant
    input, where :math:`\\sum_{j=\\ell}^{n} w_j^{(a)} = w_n^{(a-1)} - w_{\\ell-1}^{(a-1)}`.
    With the window length :math:`T = \\ell \\Delta t` and :math:`t = n \\Delta t \\gg T`:

    * derivatives, :math:`0 < a < 1`: :math:`|e_n| \\lesssim T^{-a} / \\Gamma(1-a) \\max|x|`,
      bounded but decaying only slowly with the window length;
    * integrals, :math:`a = -\\beta < 0`:
      :math:`|e_n| \\approx (t^\\beta - T^\\beta) / \\Gamma(1+\\beta) \\max|x|`, growing without
      bound (for :math:`I^{0.5}` of a constant, a 1 s window is off by 2.4 at 10 s and by 7.6
      at 60 s). Do not use it for the integrals of the controller except to study this error.

    Cost and memory
    ---------------
    :math:`O(\\ell L)` per step; memory ``2 \\ell L`` doubles of ring buffer plus the weights.

    Parameters
    ----------
    order, dt, shape, n_steps
        See :class:`~quadsim.fractional.OnlineFractionalOperator`.
    length : int
        Number of lags :math:`\\ell \\ge 1` kept (required: there is no safe default).
    """

    method = "window"

    def __init__(
        self,
        order: ArrayLike,
        dt: float,
        shape: tuple[int, ...],
        n_steps: int,
        *,
        length: int | None = None,
        **options: Any,
    ) -> None:
        super().__init__(order, dt, shape, n_steps, **options)
        if length is None:
            raise ValueError(
                "the 'window' method is approximate (its error for integrals grows without "
                "bound) and needs an explicit length= option, the number of lags kept"
            )
        length = operator.index(length)
        if length < 1:
            raise ValueError(f"length must be at least 1, got {length}")
        self.length = length
        # Lags beyond the run never occur, so a window longer than n_steps is the exact sum.
        kept = min(length, self.n_steps)
        reversed_weights = gl_weights(self._group_orders, kept)[:, ::-1]
        if self.n_groups == 1:
            self._window = RecentWeightedSum(reversed_weights[0], self._n_lanes)
        else:
            self._window = RecentWeightedSum(reversed_weights[self._lane_group].T, self._n_lanes)

    @property
    def nbytes(self) -> int:
        return super().nbytes + self._window.buffer.nbytes + self._window.reversed_weights.nbytes

    def _compiled_bank(self) -> Bank:
        kept = self._window.length
        fields = empty_bank_fields()
        fields.update(
            history=np.zeros((self._n_lanes, kept)),
            weights=gl_weights(self._group_orders, kept),
            wrow=self._lane_group.astype(np.int64),
            scale=np.ascontiguousarray(self._lane_scale),
        )
        return Bank(WINDOW, **fields)

    def _step_impl(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return self._window.push(x)

    def _reset_impl(self) -> None:
        self._window.clear()
