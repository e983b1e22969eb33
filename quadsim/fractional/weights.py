"""Grünwald–Letnikov convolution weights.

The first-order Grünwald–Letnikov (GL) operator of order :math:`a` with step :math:`h` is

.. math::

    D^a_h x(t_n) = h^{-a} \\sum_{j=0}^{n} w_j^{(a)} x_{n-j},
    \\qquad \\sum_{j\\ge 0} w_j^{(a)} z^j = (1 - z)^a ,

so :math:`w_j^{(a)} = (-1)^j \\binom{a}{j} = \\Gamma(j - a) / (\\Gamma(-a)\\, \\Gamma(j + 1))`.
Because the weights are the Taylor coefficients of :math:`(1 - z)^a`, they compose exactly,
:math:`w^{(a)} * w^{(b)} = w^{(a + b)}`.
"""

from __future__ import annotations

import operator

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["gl_weights"]

# Lags below which the recursion factor is formed as (j - 1 - a)/j (see gl_weights).
_SMALL_LAG = 16


def gl_weights(order: ArrayLike, n: int) -> NDArray[np.float64]:
    """First ``n`` Grünwald–Letnikov weights of one or many orders.

    Parameters
    ----------
    order : float or array_like of shape S
        Fractional order(s) :math:`a` (dimensionless). Any finite real value; :math:`a > 0` is a
        derivative, :math:`a < 0` an integral.
    n : int
        Number of weights, :math:`n \\ge 0`.

    Returns
    -------
    ndarray of shape ``S + (n,)``
        :math:`w_0 = 1,\\ w_j = w_{j-1} (1 - (a + 1)/j)`.

    Notes
    -----
    The recursion is evaluated as a cumulative product, the same floating-point
    multiplications in the same order as the scalar loop, with each factor formed so that its
    rounding is unbiased and accurate also for orders near 0 and 1; measured against
    :func:`scipy.special.poch`, the relative error of :math:`w_j` stays below
    :math:`2 \\times 10^{-13}` up to :math:`j = 10^7`. Every consumer (offline, direct and
    fast online operators) uses these same coefficients. For
    :math:`j \\to \\infty`, :math:`w_j \\sim j^{-a-1} / \\Gamma(-a)`.

    Examples
    --------
    >>> gl_weights(1.0, 4)
    array([ 1., -1.,  0.,  0.])
    >>> gl_weights(-1.0, 3)  # order -1: the rectangle rule, h * cumsum
    array([1., 1., 1.])
    """
    n = operator.index(n)
    if n < 0:
        raise ValueError(f"number of weights must be non-negative, got {n}")
    order = np.asarray(order, dtype=np.float64)
    if not np.all(np.isfinite(order)):
        raise ValueError("fractional order must be finite")
    weights = np.empty(order.shape + (n,), dtype=np.float64)
    if n == 0:
        return weights
    weights[..., 0] = 1.0
    j = np.arange(1, n, dtype=np.float64)
    a = order[..., np.newaxis]
    # The factor 1 - (a + 1)/j in two algebraically equal forms. For small j, (j - 1 - a)/j:
    # the textbook form loses the digits of a small order (a + 1 rounds to 1 for |a| < eps/2)
    # or of 1 - a for a near 1. For large j, 1 - (a + 1)/j: the rounding of (j - 1) - a is the
    # same for every j in a binade, and that bias would accumulate to j eps in the product
    # (3e-10 at j = 1e7), whereas the textbook rounding errors behave like a random walk.
    np.copyto(
        weights[..., 1:],
        np.where(j < _SMALL_LAG, ((j - 1.0) - a) / j, 1.0 - (a + 1.0) / j),
    )
    np.cumprod(weights, axis=-1, out=weights)
    return weights
