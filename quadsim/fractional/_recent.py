"""Weighted sum over the most recent samples, kept in a ring buffer (shared by the short-memory
and the sum-of-exponentials operators)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


class RecentWeightedSum:
    """:math:`\\sum_{j<K} w_j x_{n-j}` over the last ``K`` samples of ``L`` lanes.

    The ring buffer is written twice (at ``p`` and ``p + K``) so the last ``K`` samples are
    always the contiguous rows ``[p + 1, p + 1 + K)``, oldest first; slots never written hold
    zero, which are exactly the samples before :math:`t = 0`. Cost :math:`O(K L)` per push,
    memory ``2 K L`` doubles plus the weights.

    Parameters
    ----------
    reversed_weights : ndarray of shape ``(K,)`` or ``(K, L)``
        :math:`w_{K-1}, \\dots, w_0` (row ``i`` multiplies :math:`x_{n-K+1+i}`); one vector
        shared by all lanes, or one column per lane.
    n_lanes : int
        ``L``.
    """

    def __init__(self, reversed_weights: NDArray[np.float64], n_lanes: int) -> None:
        self.reversed_weights = np.ascontiguousarray(reversed_weights, dtype=np.float64)
        self.length = self.reversed_weights.shape[0]
        self.buffer = np.zeros((2 * self.length, n_lanes))
        self._position = self.length - 1  # the next push writes slot 0

    def push(
        self, x: NDArray[np.float64], evicted: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """Store :math:`x_n` and return the weighted sum (a new array of shape ``(L,)``).

        If `evicted` is given, the sample :math:`x_{n-K}` that leaves the window (zero for
        ``n < K``) is copied into it first.
        """
        length = self.length
        position = self._position = (self._position + 1) % length
        if evicted is not None:
            np.copyto(evicted, self.buffer[position])
        self.buffer[position] = x
        self.buffer[position + length] = x
        window = self.buffer[position + 1 : position + 1 + length]
        if self.reversed_weights.ndim == 1:
            return self.reversed_weights @ window
        return np.einsum("jl,jl->l", self.reversed_weights, window)

    def clear(self) -> None:
        self.buffer.fill(0.0)
        self._position = self.length - 1
