r"""Oustaloup's recursive filter and Xue's refined variant as online operators, O(N) per lane.

Both replace :math:`s^a` by a rational filter that matches it inside a frequency band
:math:`[\omega_b, \omega_h]` and is an integer-order system outside it: the realisation that
the fractional-control toolboxes (FOMCON, FOTF) provide and that flies on a flight controller,
because it needs only a few states. Unlike the Grünwald–Letnikov methods of this package, the
result is **not** the GL sum: it is the band-limited filter's response (``docs/fractional.md``
compares the two on constants, ramps and sign-switching inputs).

The filter is built as zeros, poles and gain (:func:`oustaloup_zpk`,
:func:`refined_oustaloup_zpk`), written in modal (partial-fraction) form and discretised by a
zero-order hold (:func:`zoh_modal`), so every lane holds one state per pole and a step costs
one multiply-add per pole.
"""

from __future__ import annotations

import math
import operator
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsim.fractional.compiled import STATE_SPACE, Bank, empty_bank_fields
from quadsim.fractional.online import OnlineFractionalOperator

__all__ = [
    "DiscreteModal",
    "OustaloupOperator",
    "RefinedOustaloupOperator",
    "oustaloup_error_bound",
    "oustaloup_zpk",
    "refined_oustaloup_zpk",
    "zoh_modal",
]

#: Largest approximation order N accepted (the realisation is checked, see zoh_modal).
MAX_N = 64
#: Xue's recommended weights of the refined filter (Xue, Zhao & Chen 2006).
REFINED_B, REFINED_D = 10.0, 9.0
#: Worst relative error of the modal realisation's frequency response against the product
#: form of the zpk accepted at construction, within the band [w_b, w_h] (see zoh_modal).
#: The partial-fraction sum loses eps x (sum of |terms|) / |G| to cancellation; over orders in
#: (-1, 1), N <= 16 and bands of 1 to 8 decades that is at most 3e-8 (plain) and 6.5e-6
#: (refined, whose quadratic factor puts a pole near b w_h / (d (1 - a)), far above the band,
#: for orders near 1). Nearly coincident poles make it of order 1.
_REALISATION_TOL = 1e-5

Zpk = tuple[NDArray[np.float64], NDArray[np.float64], float]


def _check_band(order: float, n: int, w_b: float, w_h: float) -> None:
    if not -1.0 < order < 1.0:
        raise ValueError(f"the filter formula needs an order in (-1, 1), got {order}")
    if not (math.isfinite(w_b) and math.isfinite(w_h) and 0.0 < w_b < w_h):
        raise ValueError(f"the band must satisfy 0 < w_b < w_h, got w_b = {w_b}, w_h = {w_h}")
    if operator.index(n) < 1:
        raise ValueError(f"the approximation order N must be at least 1, got {n}")


def oustaloup_zpk(order: float, n: int, w_b: float, w_h: float) -> Zpk:
    r"""Oustaloup's recursive approximation of :math:`s^a` on :math:`[\omega_b, \omega_h]`.

    .. math::

        s^a \approx \omega_h^a \prod_{k=1}^{N} \frac{s + \omega'_k}{s + \omega_k}, \qquad
        \omega'_k = \omega_b\, \omega_u^{(2k-1-a)/N}, \quad
        \omega_k = \omega_b\, \omega_u^{(2k-1+a)/N}, \quad
        \omega_u = \sqrt{\omega_h / \omega_b},

    the 1-based form of Oustaloup et al. (IEEE TCAS-I 47(1), 2000) as in Xue, Chen & Atherton,
    *Linear Feedback Control* (SIAM 2007), sec. 8.2 (``ousta_fod``). Zeros and poles alternate
    on a geometric grid of ratio :math:`(\omega_h/\omega_b)^{1/N}`, the gain is exact at the
    band's geometric centre, and the filter for :math:`-a` is the inverse of the one for
    :math:`a` (poles and zeros swap): integrals :math:`a < 0` need no separate formula. The
    accuracy inside the band is bounded by :func:`oustaloup_error_bound`.

    Parameters
    ----------
    order : float
        :math:`a \in (-1, 1)` (dimensionless).
    n : int
        :math:`N \ge 1`, the number of zero/pole pairs.
    w_b, w_h : float
        Band :math:`0 < \omega_b < \omega_h` [rad/s].

    Returns
    -------
    zeros, poles : ndarray of shape (N,)
        Roots in the s-plane [rad/s] (negative reals). Order 0 gives empty arrays.
    gain : float
        :math:`\omega_h^a` [s^-a].
    """
    order = float(order)
    _check_band(order, n, w_b, w_h)
    if order == 0.0:
        return np.zeros(0), np.zeros(0), 1.0
    k = np.arange(1, n + 1)
    w_u = math.sqrt(w_h / w_b)
    zeros = -w_b * w_u ** ((2 * k - 1 - order) / n)
    poles = -w_b * w_u ** ((2 * k - 1 + order) / n)
    return zeros, poles, w_h**order


def _quadratic_roots(a2: float, a1: float, a0: float) -> NDArray[np.float64]:
    """Real roots of a2 s^2 + a1 s + a0 (a1 > 0), each to full relative precision."""
    disc = a1 * a1 - 4.0 * a2 * a0
    if disc < 0.0:
        raise ValueError("complex poles")  # the caller words the message
    # The textbook formula cancels in the small root (-a0/a1 for a0 a2 << a1^2).
    q = -0.5 * (a1 + math.sqrt(disc))
    roots = [a0 / q] if a2 == 0.0 else [q / a2, a0 / q]
    return np.array(roots)


def refined_oustaloup_zpk(
    order: float, n: int, w_b: float, w_h: float, b: float = REFINED_B, d: float = REFINED_D
) -> Zpk:
    r"""Xue's refined Oustaloup approximation of :math:`s^a` on :math:`[\omega_b, \omega_h]`.

    For :math:`0 < a < 1` (Xue, Zhao & Chen, *A modified approximation method of fractional
    order system*, IEEE ICMA 2006; FOTF's ``new_fod``):

    .. math::

        s^a \approx \Big(\frac{d\,\omega_h}{b}\Big)^a
        \frac{d s^2 + b \omega_h s}{d(1-a) s^2 + b \omega_h s + d a}
        \prod_{k=-N}^{N} \frac{s + \omega'_k}{s + \omega_k},
        \quad \omega'_k = \omega_b \mu^{(k+N+\frac12-\frac a2)/(2N+1)},
        \quad \omega_k = \omega_b \mu^{(k+N+\frac12+\frac a2)/(2N+1)},

    :math:`\mu = \omega_h / \omega_b`, with Xue's :math:`b = 10`, :math:`d = 9`. The second-order
    factor corrects the phase near the band edges. As published it also leaves a constant gain
    factor :math:`(d/b)^a` inside the band (the chain is normalised to :math:`(s/\omega_h)^a`,
    the prefactor to :math:`(d\omega_h/b)^a`): -0.46 dB at :math:`a = 0.5`. It is kept, so that
    results compare with the toolboxes; ``docs/fractional.md`` states it.

    The formula holds for :math:`0 < a < 1` only (for :math:`a < 0` the quadratic has a
    right-half-plane root). Integrals :math:`-1 < a < 0` are realised as
    :math:`s^{-1} \cdot s^{1+a}`, the integer part split off as the toolboxes do for orders
    outside (0, 1); the factor :math:`s` of the numerator cancels the integrator exactly, so
    the filter is stable and strictly proper with a finite DC gain.

    Parameters
    ----------
    order : float
        :math:`a \in (-1, 1)`.
    n : int
        :math:`N \ge 1`: :math:`2N+1` zero/pole pairs plus the second-order factor.
    w_b, w_h : float
        Band :math:`0 < \omega_b < \omega_h` [rad/s].
    b, d : float, optional
        The weights of the second-order factor (Xue's 10 and 9).

    Returns
    -------
    zeros, poles : ndarray
        Roots in the s-plane [rad/s]: :math:`2N+3` poles; :math:`2N+3` zeros for
        :math:`a > 0`, :math:`2N+2` for :math:`a < 0`. Order 0 gives empty arrays.
    gain : float
        Leading coefficient ratio of the filter.

    Raises
    ------
    ValueError
        If the second-order factor has complex poles, :math:`b\omega_h < 2d\sqrt{a(1-a)}`
        (:math:`\omega_h < 0.9` rad/s with Xue's weights): the modal realisation needs real
        poles.
    """
    order = float(order)
    _check_band(order, n, w_b, w_h)
    if order == 0.0:
        return np.zeros(0), np.zeros(0), 1.0
    gamma = order if order > 0 else 1.0 + order  # the order of the refined factor
    k = np.arange(-n, n + 1)
    mu = w_h / w_b
    chain_zeros = -w_b * mu ** ((k + n + 0.5 - 0.5 * gamma) / (2 * n + 1))
    chain_poles = -w_b * mu ** ((k + n + 0.5 + 0.5 * gamma) / (2 * n + 1))
    try:
        quadratic_poles = _quadratic_roots(d * (1.0 - gamma), b * w_h, d * gamma)
    except ValueError:
        raise ValueError(
            f"the refined filter of order {order} has complex poles for w_h = {w_h} rad/s "
            f"(it needs b w_h >= 2 d sqrt(g (1 - g)), g = {gamma}); raise w_h"
        ) from None
    # d s^2 + b w_h s = d s (s + b w_h / d); for a < 0 the root s = 0 cancels the integrator.
    quadratic_zeros = [-b * w_h / d] if order < 0 else [0.0, -b * w_h / d]
    gain = (d * w_h / b) ** gamma * d / (d * (1.0 - gamma))
    zeros = np.concatenate((chain_zeros, quadratic_zeros))
    poles = np.concatenate((chain_poles, quadratic_poles))
    return zeros, poles, gain


def oustaloup_error_bound(
    order: float, n: int, w_b: float, w_h: float, w: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    r"""Bounds on the phase and log-magnitude error of :func:`oustaloup_zpk` at frequencies w.

    With :math:`u = \ln\omega` the zero/pole pairs sit on a lattice of spacing
    :math:`h = \ln(\omega_h/\omega_b)/N`, each pole :math:`|a| h` from its zero. The error of
    the finite filter :math:`G_N` against :math:`(j\omega)^a` is that of the infinite lattice
    (a periodic ripple) plus the pairs missing beyond the band edges:

    * ripple: by Poisson summation of the lattice (the Fourier transforms of
      :math:`\arctan e^u` and :math:`\frac12\ln(1+e^{2u})` are known in closed form), the phase
      ripple has harmonics :math:`|\sin \pi m a|\,\mathrm{sech}(\pi^2 m/h)/m` [rad] and the
      log-magnitude ripple :math:`|\sin \pi m a| / (m \sinh(\pi^2 m/h))`, i.e. about
      :math:`2|\sin\pi a|\, e^{-\pi^2 N/\ln(\omega_h/\omega_b)}`: the accuracy is set by the
      number of pairs per decade;
    * edges: the missing pairs :math:`k > N` change the phase by at most
      :math:`\omega \sum_{k>N} |1/\omega'_k - 1/\omega_k|` and the log-magnitude by at most
      :math:`\frac{\omega^2}{2} \sum_{k>N} |\omega_k'^{-2} - \omega_k^{-2}|` (geometric series;
      :math:`\arctan` and :math:`\ln(1+x)` have slopes <= 1), and symmetrically below
      :math:`\omega_b`; they dominate within a decade or two of the edges.

    The log-magnitude is anchored at the band's geometric centre :math:`\omega_c`, where the
    filter's gain is exactly :math:`\omega_c^a` (mirror symmetry of the lattice), so its bound
    is twice the ripple amplitude plus the edge terms between :math:`\omega_c` and
    :math:`\omega`. Measured against the exact filter over orders in (-1, 1),
    N = 1...16 and bands of 0.3 to 6 decades, the bounds hold and are reached within a factor of
    1.0 (phase) and 0.3-1.0 (magnitude).

    Parameters
    ----------
    order, n, w_b, w_h
        As for :func:`oustaloup_zpk`.
    w : array_like
        Frequencies :math:`\omega > 0` [rad/s].

    Returns
    -------
    phase : ndarray
        Bound on :math:`|\arg G_N(j\omega) - a\pi/2|` [rad].
    log_magnitude : ndarray
        Bound on :math:`|\ln|G_N(j\omega)| - a \ln\omega|` [-] (natural log; x 8.686 for dB).
    """
    order = float(order)
    _check_band(order, n, w_b, w_h)
    w = np.asarray(w, dtype=np.float64)
    h = math.log(w_h / w_b) / n
    m = np.arange(1, 40)
    x = np.pi**2 * m / h
    sines = np.abs(np.sin(np.pi * m * order))
    # sech, 1/sinh without overflow: both are 2 e^-x (1 + O(e^-2x)) for large x
    small = x < 350
    phase_ripple = np.sum(sines[small] / np.cosh(x[small]) / m[small])
    magnitude_ripple = np.sum(sines[small] / np.sinh(x[small]) / m[small])

    w_u = math.sqrt(w_h / w_b)

    def zero(k: int) -> float:
        return w_b * w_u ** ((2 * k - 1 - order) / n)

    def pole(k: int) -> float:
        return w_b * w_u ** ((2 * k - 1 + order) / n)

    # Geometric sums over the missing pairs k > N (ratio e^-h) and k <= 0 (ratio e^-h).
    top_phase = abs(1 / zero(n + 1) - 1 / pole(n + 1)) / -math.expm1(-h)
    bottom_phase = abs(zero(0) - pole(0)) / -math.expm1(-h)
    top_magnitude = 0.5 * abs(zero(n + 1) ** -2 - pole(n + 1) ** -2) / -math.expm1(-2 * h)
    bottom_magnitude = 0.5 * abs(zero(0) ** 2 - pole(0) ** 2) / -math.expm1(-2 * h)
    w_c = math.sqrt(w_b * w_h)
    phase = phase_ripple + top_phase * w + bottom_phase / w
    above, below = np.maximum(w, w_c), np.minimum(w, w_c)
    log_magnitude = 2 * magnitude_ripple + top_magnitude * above**2 + bottom_magnitude / below**2
    return phase, log_magnitude


class DiscreteModal(NamedTuple):
    r"""A discrete filter in diagonal (modal) form, one state per pole.

    :math:`y_n = D x_n + \sum_m C_m s_m(n)`, :math:`s_m(n+1) = A_m s_m(n) + B_m x_n`.

    Attributes
    ----------
    a, b, c : ndarray of shape (M,)
        Diagonal transition :math:`A_m = e^{p_m \Delta t}`, input column and output row.
    d : float
        Direct term.
    """

    a: NDArray[np.float64]
    b: NDArray[np.float64]
    c: NDArray[np.float64]
    d: float


def zoh_modal(
    zeros: ArrayLike,
    poles: ArrayLike,
    gain: float,
    dt: float,
    band: tuple[float, float] | None = None,
) -> DiscreteModal:
    r"""The zero-order-hold discretisation of a proper real zpk in modal form.

    The continuous filter :math:`G(s) = k \prod (s - z_i) / \prod (s - p_m)` is written as
    :math:`D + \sum_m r_m / (s - p_m)`, i.e. :math:`\dot s_m = p_m s_m + x`,
    :math:`y = \sum_m r_m s_m + D x`, and discretised by
    :func:`scipy.signal.cont2discrete` (``zoh``): the exact response of the filter to an
    input held constant over each step, so the poles map exactly to :math:`e^{p \Delta t}`
    and stability and DC gain are those of the filter.

    The residues are formed as products of root differences,
    :math:`r_m = k \prod_i (p_m - z_i) / \prod_{l \ne m} (p_m - p_l)`, not by
    :func:`scipy.signal.residue`: that routine works on the expanded polynomials and treats
    roots closer than an absolute 1e-3 as repeated, which the poles of a low band (e.g.
    1e-4 and 3e-4 rad/s) are. The realisation is checked against the product form of the zpk
    on a frequency grid over ``band`` (default: a decade beyond the outermost poles); a
    relative error above ``_REALISATION_TOL`` (nearly coincident poles) raises. Outside the
    band the check would measure only the cancellation of a sum whose value is small there
    (a filter of positive order tends to 0 as s^a below the band, from terms of order 1), not
    an error of the realisation where it approximates s^a.

    Parameters
    ----------
    zeros, poles : array_like
        Real roots [rad/s]; at most as many zeros as poles, the poles distinct.
    gain : float
        :math:`k`.
    dt : float
        Step [s].
    band : (float, float), optional
        The frequencies [rad/s] at which the realisation is used and checked.

    Returns
    -------
    DiscreteModal
    """
    zeros = np.asarray(zeros, dtype=np.float64)
    poles = np.asarray(poles, dtype=np.float64)
    if len(zeros) > len(poles):
        raise ValueError("an improper filter (more zeros than poles) has no state-space form")
    n_poles = len(poles)
    direct = float(gain) if len(zeros) == n_poles else 0.0
    if n_poles == 0:
        return DiscreteModal(np.zeros(0), np.zeros(0), np.zeros(0), direct)
    residues = np.array(
        [gain * np.prod(p - zeros) / np.prod(p - np.delete(poles, m)) for m, p in enumerate(poles)]
    )
    if not np.all(np.isfinite(residues)):
        raise ValueError("repeated poles: the filter has no diagonal realisation")

    # The realisation must reproduce the zpk; nearly equal poles would make the residues large
    # and of alternating sign, and the sum would cancel.
    scale = np.abs(poles)
    low, high = band if band is not None else (scale.min() / 10, scale.max() * 10)
    w = np.geomspace(low, high, 200)
    s = 1j * w
    product = gain * np.prod(s[:, None] - zeros, axis=1) / np.prod(s[:, None] - poles, axis=1)
    modal = direct + np.sum(residues / (s[:, None] - poles), axis=1)
    error = np.max(np.abs(modal - product) / np.abs(product))
    if not error <= _REALISATION_TOL:
        raise ValueError(
            f"the modal realisation of this filter is inaccurate (relative error {error:.1e}): "
            "nearly coincident poles; change the band or N"
        )

    # Imported here: scipy.signal (and scipy.stats with it) takes about a second to import,
    # and every command that reads a scenario imports this module.
    import scipy.signal

    a_d, b_d, c_d, d_d, _ = scipy.signal.cont2discrete(
        (np.diag(poles), np.ones((n_poles, 1)), residues[None, :], np.array([[direct]])),
        dt,
        method="zoh",
    )
    # expm of a diagonal-plus-column matrix keeps that pattern: A_d is diagonal.
    transition = np.diag(a_d).copy()
    off_diagonal = np.abs(a_d - np.diag(transition)).max()
    if off_diagonal > 0.0:  # pragma: no cover - a scipy change would show here
        raise RuntimeError(f"cont2discrete returned a non-diagonal transition ({off_diagonal})")
    return DiscreteModal(transition, b_d[:, 0].copy(), c_d[0].copy(), float(d_d[0, 0]))


def _integer_order_modal(order: float, dt: float) -> DiscreteModal:
    """Orders -1, 0, 1 exactly as the GL operator: rectangle sum, identity, backward difference.

    ``s^{+-1}`` has no zero-order-hold equivalent (``s`` is improper); the toolboxes return
    the exact integer operator for integer orders, and the GL operator's integer orders are
    these sums, so every method agrees on them.
    """
    if order == 0.0:
        return DiscreteModal(np.zeros(0), np.zeros(0), np.zeros(0), 1.0)
    if order == 1.0:  # y_n = (x_n - x_{n-1}) / dt, state s(n) = x_{n-1}
        return DiscreteModal(np.zeros(1), np.ones(1), np.array([-1.0 / dt]), 1.0 / dt)
    # order -1: y_n = dt sum_{j <= n} x_j, state s(n) = sum_{j < n} x_j
    return DiscreteModal(np.ones(1), np.ones(1), np.array([dt]), dt)


class _BandLimitedOperator(OnlineFractionalOperator):
    r"""An online operator realised by a band-limited rational filter per distinct order.

    Every lane carries the filter's state, one double per pole; per step and lane the cost is
    one multiply-add per pole for the output and one for the state update: :math:`O(N)` time
    and memory, independent of the run length.

    Discretisation: zero-order hold (:func:`zoh_modal`). In this loop every signal is a
    sequence of samples held over the step (the plant receives held inputs, the command filter
    is discretised the same way), and ZOH is the filter's exact response to such a staircase:
    poles map exactly, the DC gain is kept, nothing is warped, and the step response is the
    continuous one at every sample whatever dt. Its price is the hold's half-sample lag, a phase
    :math:`-\omega\Delta t/2` against :math:`(j\omega)^a` (0.29 deg at 10 rad/s, 2.9 deg at
    100 rad/s for dt = 1 ms; the first-order GL operator has :math:`-a\omega\Delta t/2`).
    Tustin would avoid that lag but warps the band (:math:`\omega \to \frac{2}{\Delta t}
    \tan\frac{\omega\Delta t}{2}`) and is not exact for any input class of this loop.

    Orders -1, 0 and 1 are realised exactly as the GL operator realises them (rectangle sum,
    identity, backward difference), as the toolboxes return :math:`s^{\pm 1}` exactly.

    Parameters
    ----------
    order, dt, shape, n_steps
        See :class:`~quadsim.fractional.OnlineFractionalOperator`.
    w_b, w_h : float
        Band :math:`[\omega_b, \omega_h]` [rad/s]; required. :math:`0 < \omega_b < \omega_h
        < \pi/\Delta t`: above the Nyquist rate a sampled signal has no content, so the
        filter's upper pairs would shape nothing but the aliases, and the hold's lag reaches
        90 deg at Nyquist. Keep :math:`\omega_h` a decade below :math:`\pi/\Delta t` (the lag is
        then below 9 deg) and the frequencies that matter a decade or more inside the band
        (see :func:`oustaloup_error_bound`).
    n : int
        Approximation order :math:`N`, 1 <= N <= 64; required.
    """

    #: The zpk of the filter of one order in (-1, 1): (order, N, w_b, w_h) -> zpk.
    _zpk: ClassVar[Any]

    def __init__(
        self,
        order: ArrayLike,
        dt: float,
        shape: tuple[int, ...],
        n_steps: int,
        *,
        w_b: float | None = None,
        w_h: float | None = None,
        n: int | float | None = None,
        **options: Any,
    ) -> None:
        super().__init__(order, dt, shape, n_steps, **options)
        if w_b is None or w_h is None or n is None:
            raise ValueError(
                f"the {self.method!r} method approximates D^a only inside a frequency band "
                "and needs the options w_b, w_h (the band [rad/s]) and n (the approximation "
                "order N)"
            )
        self.w_b, self.w_h = float(w_b), float(w_h)
        if not (math.isfinite(self.w_b) and math.isfinite(self.w_h) and 0 < self.w_b < self.w_h):
            raise ValueError(
                f"the band must satisfy 0 < w_b < w_h, got w_b = {w_b}, w_h = {w_h} rad/s"
            )
        nyquist = math.pi / self.dt
        if not self.w_h < nyquist:
            raise ValueError(
                f"w_h = {self.w_h:g} rad/s must lie below the Nyquist rate pi/dt = "
                f"{nyquist:g} rad/s (a sampled operator cannot shape higher frequencies)"
            )
        if isinstance(n, float):
            if not n.is_integer():
                raise ValueError(f"n must be an integer, got {n!r}")
            n = int(n)  # a YAML 4.0
        try:
            self.approximation_order = operator.index(n)
        except TypeError:
            raise ValueError(f"n must be an integer, got {n!r}") from None
        if not 1 <= self.approximation_order <= MAX_N:
            raise ValueError(f"n must lie in [1, {MAX_N}], got {self.approximation_order}")

        # The filter includes its time scale: no dt^-a factor on its output.
        self._lane_scale = np.ones(self._n_lanes)
        self._group_filters = [self._discrete(float(a)) for a in self._group_orders]
        self.n_states = max(1, max((len(f.a) for f in self._group_filters), default=0))
        # Per distinct order, padded to n_states with inert states (A = B = C = 0).
        a, b, c = (np.zeros((self.n_groups, self.n_states)) for _ in range(3))
        for group, f in enumerate(self._group_filters):
            a[group, : len(f.a)], b[group, : len(f.a)], c[group, : len(f.a)] = f.a, f.b, f.c
        d = np.array([f.d for f in self._group_filters])
        self._group_arrays = (a, b, c, d)
        if self.n_groups == 1:
            self._a, self._b, self._c = a[0][:, None], b[0][:, None], c[0][:, None]
            self._d = np.full(self._n_lanes, d[0])
        else:
            lanes = self._lane_group
            self._a, self._b, self._c = (np.ascontiguousarray(v[lanes].T) for v in (a, b, c))
            self._d = d[lanes]
        self._states = np.zeros((self.n_states, self._n_lanes))

    def _discrete(self, order: float) -> DiscreteModal:
        if order in (-1.0, 0.0, 1.0):
            return _integer_order_modal(order, self.dt)
        zeros, poles, gain = type(self)._zpk(order, self.approximation_order, self.w_b, self.w_h)
        return zoh_modal(zeros, poles, gain, self.dt, band=(self.w_b, self.w_h))

    def zpk(self, order: float) -> Zpk:
        """The continuous filter of one order in (-1, 1) with this operator's band and N."""
        return type(self)._zpk(float(order), self.approximation_order, self.w_b, self.w_h)

    def _compiled_bank(self) -> Bank:
        a, b, c, d = self._group_arrays
        fields = empty_bank_fields()
        fields.update(
            weights=np.ascontiguousarray(c),
            wrow=self._lane_group.astype(np.int64),
            scale=np.ones(self._n_lanes),
            modes=np.zeros((self._n_lanes, self.n_states)),
            decay=np.ascontiguousarray(a[:, None, :]),
            gain=np.ascontiguousarray(b),
            feedthrough=np.ascontiguousarray(d),
        )
        return Bank(STATE_SPACE, **fields)

    def _step_impl(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        value = self._d * x + np.einsum("ml,ml->l", np.broadcast_to(self._c, self._states.shape),
                                        self._states)  # fmt: skip
        self._states *= self._a
        self._states += self._b * x
        return value

    def _reset_impl(self) -> None:
        self._states.fill(0.0)


class OustaloupOperator(_BandLimitedOperator):
    """Oustaloup's recursive filter (:func:`oustaloup_zpk`) as an online operator.

    N zero/pole pairs, N states per lane; accuracy inside the band bounded by
    :func:`oustaloup_error_bound`. Parameters, discretisation and cost: see
    :class:`_BandLimitedOperator` (options ``w_b``, ``w_h`` [rad/s] and ``n``, required).
    """

    method = "oustaloup"
    _zpk = staticmethod(oustaloup_zpk)


class RefinedOustaloupOperator(_BandLimitedOperator):
    """Xue's refined Oustaloup filter (:func:`refined_oustaloup_zpk`) as an online operator.

    2N + 3 poles, 2N + 3 states per lane; a constant gain factor (d/b)^a inside the band, as
    published. Parameters, discretisation and cost: see :class:`_BandLimitedOperator`
    (options ``w_b``, ``w_h`` [rad/s] and ``n``, required).
    """

    method = "refined_oustaloup"
    _zpk = staticmethod(refined_oustaloup_zpk)
