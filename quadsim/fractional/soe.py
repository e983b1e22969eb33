"""Sum-of-exponentials (SOE) online Grünwald–Letnikov operator: O(M) memory per lane."""

from __future__ import annotations

import math
import operator
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsim.fractional._recent import RecentWeightedSum
from quadsim.fractional.compiled import SOE, Bank, empty_bank_fields
from quadsim.fractional.online import OnlineFractionalOperator
from quadsim.fractional.weights import gl_weights

__all__ = ["SOEOperator", "soe_tail_modes"]

# Quadrature rule, tuned once against the recursion weights (orders in [-0.999, 0.999],
# 1e2 <= N <= 1e7, see tests/fractional/test_soe.py and docs/fractional.md): the relative
# kernel error stays below tol with a margin of about 3.
_PANEL_WIDTH = 2.5  # Gauss-Legendre panel width in log(s)
_LEGENDRE_NODES_PER_DIGIT = 1.25
_JACOBI_NODES_PER_DIGIT = 0.8
_JACOBI_INTERVAL = 4.0  # [0, delta] with delta = _JACOBI_INTERVAL / N


def soe_tail_modes(
    order: float, n_exact: int, n_steps: int, tol: float = 1e-10
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Exponential-sum approximation of the GL weights' tail.

    Finds rates :math:`s_i \\ge 0` and amplitudes :math:`c_i` with

    .. math::

        \\Big| \\sum_i c_i e^{-s_i j} - w_j \\Big| \\le \\mathrm{tol}\\, |w_j|,
        \\qquad n_{\\mathrm{exact}} \\le j < N,

    by quadrature of the Laplace-type representation (from the Beta integral of
    :math:`\\Gamma(j-a)/\\Gamma(j+1)`, valid for :math:`-1 < a`, :math:`j > a`)

    .. math::

        w_j = -\\frac{\\sin \\pi a}{\\pi} \\int_0^\\infty e^{-s j} (e^s - 1)^a \\, ds .

    The integrand behaves like :math:`s^a` at 0 and the values :math:`j \\le N` resolve
    :math:`s \\gtrsim 1/N`, so :math:`[0, \\delta]`, :math:`\\delta \\propto 1/N`, takes
    Gauss–Jacobi nodes with weight :math:`s^a`, and :math:`[\\delta, s_{max}]` Gauss–Legendre
    panels of equal width in :math:`\\log s` (the integrand is analytic in a strip around the
    real :math:`\\log s` axis); beyond
    :math:`s_{max} \\approx \\log(n_{exact}/\\mathrm{tol}) / (n_{exact}-1)` the factor
    :math:`e^{-s j}` is negligible for every :math:`j \\ge n_{exact}`. Each quadrature node is one
    exponential mode. The number of modes grows like
    :math:`\\log(1/\\mathrm{tol}) \\log(N / n_{exact})` (about 80 for tol = 1e-10, N = 1e6).

    Parameters
    ----------
    order : float
        :math:`a \\in [-1, 1]`.
    n_exact : int
        First lag :math:`K \\ge 2` of the tail (lags below it are kept exactly).
    n_steps : int
        :math:`N`: the approximation must hold for :math:`j < N`.
    tol : float, optional
        Target relative kernel error, in :math:`[10^{-13}, 10^{-3}]`.

    Returns
    -------
    rates : ndarray of shape (M,)
        :math:`s_i` [1/step]; the mode decays by :math:`e^{-s_i}` per step.
    amplitudes : ndarray of shape (M,)
        :math:`c_i`.

    Notes
    -----
    Orders 0 and 1 have no tail (:math:`w_j = 0`, :math:`j \\ge 2`); order -1 (the rectangle
    rule, :math:`w_j = 1`) is the single mode :math:`s = 0, c = 1`.
    """
    order = float(order)
    n_exact, n_steps = operator.index(n_exact), operator.index(n_steps)
    if not -1.0 <= order <= 1.0:
        raise ValueError(f"order must lie in [-1, 1], got {order}")
    if n_exact < 2:
        raise ValueError(f"n_exact must be at least 2, got {n_exact}")
    if not 1e-13 <= tol <= 1e-3:
        raise ValueError(f"tol must lie in [1e-13, 1e-3], got {tol}")
    if order in (0.0, 1.0) or n_steps <= n_exact:
        return np.zeros(0), np.zeros(0)
    if order == -1.0:
        return np.zeros(1), np.ones(1)

    # Here, not at import: scipy.special is 0.04 s of every command that reads a scenario.
    from scipy.special import roots_jacobi, roots_legendre

    digits = math.log10(1.0 / tol)
    n_jacobi = math.ceil(_JACOBI_NODES_PER_DIGIT * digits + 1.0)
    n_legendre = math.ceil(_LEGENDRE_NODES_PER_DIGIT * digits + 1.0)

    def smooth_factor(s: NDArray[np.float64]) -> NDArray[np.float64]:
        # (e^s - 1)^a = s^a ((e^s - 1)/s)^a; the second factor is smooth and positive.
        return (np.expm1(s) / s) ** order

    delta = _JACOBI_INTERVAL / n_steps
    x, weights = roots_jacobi(n_jacobi, 0.0, order)  # weight (1 + x)^a on [-1, 1]
    rates_near = 0.5 * delta * (1.0 + x)
    quad_near = (0.5 * delta) ** (order + 1.0) * weights * smooth_factor(rates_near)

    # Beyond s_max the integral is about exp(-s_max (K - 1)) K^a relative to w_K (a <= 1).
    s_max = (math.log(n_exact / tol) + 2.0) / (n_exact - 1)
    log_low, log_high = math.log(delta), math.log(s_max)
    if log_high > log_low:
        n_panels = math.ceil((log_high - log_low) / _PANEL_WIDTH)
        edges = np.linspace(log_low, log_high, n_panels + 1)
        half_widths = 0.5 * np.diff(edges)[:, None]
        x, weights = roots_legendre(n_legendre)
        log_rates = (0.5 * (edges[:-1, None] + edges[1:, None]) + half_widths * x).ravel()
        rates_far = np.exp(log_rates)
        # ds = s d(log s)
        quad_far = (half_widths * weights).ravel() * rates_far ** (1.0 + order)
        quad_far *= smooth_factor(rates_far)
    else:  # [0, delta] already reaches past s_max
        rates_far = quad_far = np.zeros(0)

    rates = np.concatenate((rates_near, rates_far))
    amplitudes = -math.sin(math.pi * order) / math.pi * np.concatenate((quad_near, quad_far))
    return rates, amplitudes


class SOEOperator(OnlineFractionalOperator):
    """Online GL operator with the weight tail compressed into a sum of exponentials.

    The first :math:`K` lags are summed exactly from a ring buffer; the tail
    :math:`w_j \\approx \\sum_i c_i e^{-s_i j}` (:func:`soe_tail_modes`, after Jiang, Zhang,
    Zhang & Zhang 2017) turns the rest into :math:`M` first-order recursions

    .. math::

        U_i(n) = e^{-s_i} U_i(n-1) + x_{n-K}, \\qquad
        \\sum_{j=K}^{n} w_j x_{n-j} \\approx \\sum_i c_i e^{-s_i K} U_i(n).

    The recursion is evaluated as :math:`U \\mathrel{-}= (1 - e^{-s}) U` with
    :math:`1 - e^{-s}` from ``expm1``: the slowest modes have :math:`e^{-s}` within
    :math:`10^{-7}` of 1, where storing :math:`e^{-s}` itself would put a relative error
    :math:`\\varepsilon / s` on the rate, i.e. :math:`n \\varepsilon` on the mode after
    ``n`` steps.

    Accuracy: :math:`|\\tilde y_n - y_n| \\le \\mathrm{tol}\\, \\Delta t^{-a}
    \\sum_{K \\le j \\le n} |w_j| \\max|x|` from the kernel (relative kernel error below `tol`
    on :math:`K \\le j < N`) plus the round-off of the recursions, which grows like
    :math:`\\sqrt{n}\\,\\varepsilon` (random) to :math:`n \\varepsilon` (worst case) of that scale.

    Cost and memory
    ---------------
    :math:`O((K + M) L)` per step and memory ``(2 K + 3 M) L`` doubles (``2 M`` of them shared
    when all lanes have one order), independent of the run length except through
    :math:`M \\propto \\log N`; :math:`M \\approx 80` for tol = 1e-10, N = 1e6.

    Parameters
    ----------
    order, dt, shape, n_steps
        See :class:`~quadsim.fractional.OnlineFractionalOperator`.
    tol : float, optional
        Relative kernel error of the tail (default 1e-10).
    n_exact : int, optional
        Number of leading weights :math:`K` used exactly (default 16, at least 2).
    """

    method = "soe"

    def __init__(
        self,
        order: ArrayLike,
        dt: float,
        shape: tuple[int, ...],
        n_steps: int,
        *,
        tol: float = 1e-10,
        n_exact: int = 16,
        **options: Any,
    ) -> None:
        super().__init__(order, dt, shape, n_steps, **options)
        n_exact = operator.index(n_exact)
        self.tol, self.n_exact = float(tol), n_exact
        modes = [soe_tail_modes(a, n_exact, self.n_steps, tol) for a in self._group_orders]
        self._group_modes = modes
        self.n_modes = max(len(rates) for rates, _ in modes)
        # Pad every order to the same number of modes with inert ones (c = 0, e^-s = 0).
        decrements = np.ones((self.n_modes, self.n_groups))
        amplitudes = np.zeros((self.n_modes, self.n_groups))
        for group, (rates, tail_amplitudes) in enumerate(modes):
            decrements[: len(rates), group] = -np.expm1(-rates)
            # c_i e^{-s_i K}: the recursion is fed the sample delayed by K steps.
            amplitudes[: len(rates), group] = tail_amplitudes * np.exp(-rates * n_exact)
        head_reversed = gl_weights(self._group_orders, n_exact)[:, ::-1]
        if self.n_groups == 1:
            self._decrements, self._amplitudes = decrements, amplitudes[:, 0]
            self._head = RecentWeightedSum(head_reversed[0], self._n_lanes)
        else:
            self._decrements = np.ascontiguousarray(decrements[:, self._lane_group])
            self._amplitudes = np.ascontiguousarray(amplitudes[:, self._lane_group])
            self._head = RecentWeightedSum(head_reversed[self._lane_group].T, self._n_lanes)
        self._modes = np.zeros((self.n_modes, self._n_lanes))
        self._scratch = np.zeros((self.n_modes, self._n_lanes))
        self._delayed = np.zeros(self._n_lanes)

    @property
    def nbytes(self) -> int:
        return super().nbytes + self._head.buffer.nbytes + self._head.reversed_weights.nbytes

    def _compiled_bank(self) -> Bank:
        # Per distinct order: decrements 1 - e^{-s} and amplitudes c e^{-s K}, padded with
        # inert modes as in __init__.
        decay = np.zeros((self.n_groups, 1, self.n_modes))
        gain = np.zeros((self.n_groups, self.n_modes))
        for group, (rates, amplitudes) in enumerate(self._group_modes):
            decay[group, 0, :] = 1.0
            decay[group, 0, : len(rates)] = -np.expm1(-rates)
            gain[group, : len(rates)] = amplitudes * np.exp(-rates * self.n_exact)
        fields = empty_bank_fields()
        fields.update(
            history=np.zeros((self._n_lanes, self.n_exact)),
            weights=gl_weights(self._group_orders, self.n_exact),
            wrow=self._lane_group.astype(np.int64),
            scale=np.ascontiguousarray(self._lane_scale),
            modes=np.zeros((self._n_lanes, self.n_modes)),
            decay=decay,
            gain=gain,
        )
        return Bank(SOE, **fields)

    def _step_impl(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        value = self._head.push(x, evicted=self._delayed)
        np.multiply(self._decrements, self._modes, out=self._scratch)
        self._modes -= self._scratch
        self._modes += self._delayed
        if self.n_groups == 1:
            value += self._amplitudes @ self._modes
        else:
            value += np.einsum("ml,ml->l", self._amplitudes, self._modes)
        return value

    def _reset_impl(self) -> None:
        self._head.clear()
        self._modes.fill(0.0)
