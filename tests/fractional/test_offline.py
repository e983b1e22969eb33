"""Tests of the GL weights and the offline operator against closed forms and direct sums."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import binom, gamma, rgamma

from quadsim.fractional import gl_weights, grunwald_letnikov

EPS = np.finfo(np.float64).eps


def direct_gl_sum(x: np.ndarray, order: float, dt: float) -> np.ndarray:
    """Plain O(n^2) double loop over the GL sum, the independent reference."""
    n = len(x)
    w = gl_weights(order, n)
    return np.array([dt**-order * np.dot(w[: k + 1], x[k::-1]) for k in range(n)])


def mittag_leffler(alpha: float, beta: float, z: np.ndarray, n_terms: int = 60) -> np.ndarray:
    """E_{alpha,beta}(z) = sum_k z^k / Gamma(alpha k + beta) by its power series.

    For |z| <= 1 and alpha >= 1 the terms fall faster than 1/k!, so 60 terms are exact to
    round-off; 1/Gamma is evaluated with rgamma so the poles (beta - alpha k <= 0) give 0.
    """
    k = np.arange(n_terms)
    return (np.asarray(z)[..., None] ** k * rgamma(alpha * k + beta)).sum(axis=-1)


def first_order_slope(errors: list[float], steps: list[float]) -> float:
    """Least-squares slope of log(error) against log(step)."""
    return float(np.polyfit(np.log(steps), np.log(errors), 1)[0])


# --- weights -------------------------------------------------------------------------------


@pytest.mark.parametrize("order", [-0.95, -0.5, 0.0, 0.3, 0.95, 1.0, 1.7])
def test_weights_equal_signed_binomial_coefficients(order: float) -> None:
    # w_j = (-1)^j binom(a, j): the recursion is a product of j factors, so its relative error
    # is at most ~j eps; 100 terms -> 1e-13 is a safe bound.
    j = np.arange(100)
    expected = (-1.0) ** j * binom(order, j)
    np.testing.assert_allclose(gl_weights(order, 100), expected, rtol=1e-13, atol=1e-300)


@pytest.mark.parametrize("order", [-0.8, -0.2, 0.4, 0.9])
def test_weights_match_gamma_ratio(order: float) -> None:
    j = np.arange(1, 150)
    expected = gamma(j - order) / (gamma(-order) * gamma(j + 1))
    np.testing.assert_allclose(gl_weights(order, 150)[1:], expected, rtol=1e-12)


@pytest.mark.parametrize("order", [-0.9, -0.4, 0.25, 0.8])
def test_weights_are_taylor_coefficients_of_one_minus_z_power(order: float) -> None:
    # sum_j w_j z^j = (1 - z)^a; at z = 1/2 the truncation after 200 terms is below 2^-190.
    z = 0.5
    w = gl_weights(order, 200)
    assert np.dot(w, z ** np.arange(200)) == pytest.approx((1 - z) ** order, rel=1e-14)


def test_weights_broadcast_over_order_arrays() -> None:
    orders = np.array([[0.1, -0.6, 0.9], [0.0, 1.0, -1.0]])
    w = gl_weights(orders, 7)
    assert w.shape == (2, 3, 7)
    for index in np.ndindex(orders.shape):
        np.testing.assert_array_equal(w[index], gl_weights(orders[index], 7))
    assert gl_weights(0.5, 0).shape == (0,)


def test_weights_reject_bad_arguments() -> None:
    with pytest.raises(ValueError):
        gl_weights(0.5, -1)
    with pytest.raises(ValueError):
        gl_weights(np.nan, 3)
    with pytest.raises(TypeError):
        gl_weights(0.5, 2.5)


@settings(max_examples=60, deadline=None)
@given(
    a=st.floats(-1.0, 1.0),
    b=st.floats(-1.0, 1.0),
    n=st.integers(1, 300),
)
def test_weights_compose_exactly(a: float, b: float, n: int) -> None:
    # (1 - z)^a (1 - z)^b = (1 - z)^(a + b): the truncated convolution of the weight sequences
    # equals the weights of a + b. Error budget: n-term sums of products plus the j*eps error of
    # each recursion, bounded by 4 n eps ||w_a||_1 ||w_b||_1.
    wa, wb = gl_weights(a, n), gl_weights(b, n)
    composed = np.convolve(wa, wb)[:n]
    tolerance = 4 * n * EPS * np.abs(wa).sum() * np.abs(wb).sum()
    np.testing.assert_allclose(composed, gl_weights(a + b, n), rtol=0, atol=tolerance)


# --- offline operator ----------------------------------------------------------------------


def test_offline_equals_plain_direct_sum() -> None:
    rng = np.random.default_rng(1)
    n, dt = 700, 0.01
    x = rng.standard_normal((3, 2, n))
    orders = np.array([[-0.95, 0.5], [0.5, 0.0], [0.95, -0.3]])
    y = grunwald_letnikov(x, orders, dt)
    assert y.shape == x.shape
    for index in np.ndindex(orders.shape):
        a = orders[index]
        reference = direct_gl_sum(x[index], a, dt)
        # FFT convolution error is O(eps log n) times the l1 size of the sum's terms.
        scale = dt**-a * np.abs(gl_weights(a, n)).sum() * np.abs(x[index]).max()
        np.testing.assert_allclose(y[index], reference, rtol=0, atol=1e-13 * scale)


def test_offline_integer_orders_and_single_sample() -> None:
    # Orders 1, -1, 0 are the backward difference, the rectangle rule and the identity; the
    # FFT leaves round-off of a few eps times the signal size (here 4).
    x = np.arange(5.0)
    atol = 1e-14
    np.testing.assert_allclose(grunwald_letnikov(x, 1.0, 0.5), np.r_[0.0, 2, 2, 2, 2], atol=atol)
    np.testing.assert_allclose(grunwald_letnikov(x, -1.0, 0.5), 0.5 * np.cumsum(x), atol=atol)
    np.testing.assert_allclose(grunwald_letnikov(x, 0.0, 0.5), x, atol=atol)
    np.testing.assert_allclose(grunwald_letnikov([3.0], 0.4, 0.1), [3.0 * 0.1**-0.4])
    assert grunwald_letnikov(np.zeros((2, 0)), 0.5, 0.1).shape == (2, 0)


def test_offline_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="broadcast"):
        grunwald_letnikov(np.zeros((3, 10)), np.zeros(2), 0.1)
    with pytest.raises(ValueError):
        grunwald_letnikov(np.zeros(10), 0.5, 0.0)
    with pytest.raises(ValueError):
        grunwald_letnikov(1.0, 0.5, 0.1)


def _closed_form_cases() -> list[tuple[str, float, object, object]]:
    """(label, order, signal, exact RL value), evaluated on t in (0, 1]."""
    cases = []
    for a in (-0.7, -0.3, 0.3, 0.7, 0.95):
        cases.append(("constant", a, np.ones_like, lambda t, a=a: t**-a * rgamma(1 - a)))
        cases.append(("t", a, lambda t: t, lambda t, a=a: t ** (1 - a) * rgamma(2 - a)))
        cases.append(("t^2", a, lambda t: t**2, lambda t, a=a: 2 * t ** (2 - a) * rgamma(3 - a)))
        cases.append(("exp", a, np.exp, lambda t, a=a: t**-a * mittag_leffler(1.0, 1.0 - a, t)))
        cases.append(
            ("sin", a, np.sin, lambda t, a=a: t ** (1 - a) * mittag_leffler(2.0, 2.0 - a, -(t**2)))
        )
    return cases


def test_mittag_leffler_helper_reduces_to_elementary_functions() -> None:
    z = np.linspace(-1, 1, 9)
    np.testing.assert_allclose(mittag_leffler(1.0, 1.0, z), np.exp(z), rtol=1e-14)
    np.testing.assert_allclose(mittag_leffler(2.0, 2.0, -(z**2)) * z, np.sin(z), atol=1e-15)


@pytest.mark.parametrize(
    ("label", "order", "signal", "exact"),
    _closed_form_cases(),
    ids=[f"{c[0]}-a{c[1]}" for c in _closed_form_cases()],
)
def test_offline_converges_first_order_to_closed_forms(label, order, signal, exact) -> None:
    # GL is first order for smooth x (also for x(0) != 0): the fitted slope of log error vs
    # log dt over a 16x refinement must be 1 to within the O(dt) relative size of the
    # second-order error term (dt <= 1e-2, so a few per cent at most).
    step_counts = [100, 200, 400, 800, 1600]
    steps, errors = [], []
    for n in step_counts:
        dt = 1.0 / n
        t = dt * np.arange(n + 1)
        value = grunwald_letnikov(signal(t), order, dt)
        # Error at t = 1 and t = 1/2: fixed physical times, present in every grid.
        errors.append(max(abs(value[-1] - exact(1.0)), abs(value[n // 2] - exact(0.5))))
        steps.append(dt)
    slope = first_order_slope(errors, steps)
    assert 0.97 < slope < 1.03, (label, order, slope, errors)


@settings(max_examples=40, deadline=None)
@given(
    a=st.floats(-1.0, 1.0),
    b=st.floats(-1.0, 1.0),
    n=st.integers(1, 200),
    seed=st.integers(0, 2**32 - 1),
)
def test_offline_operators_compose(a: float, b: float, n: int, seed: int) -> None:
    # D^b (D^a x) = D^(a+b) x exactly in discrete GL (the dt powers multiply too). Error budget:
    # the FFT round-off of both stages, each O(eps log n) of its term size; the inner stage's
    # error is amplified by the outer weights' l1 norm.
    dt = 0.01
    x = np.random.default_rng(seed).standard_normal(n)
    composed = grunwald_letnikov(grunwald_letnikov(x, a, dt), b, dt)
    direct = grunwald_letnikov(x, a + b, dt)
    size = dt ** -(a + b) * np.abs(gl_weights(a, n)).sum() * np.abs(gl_weights(b, n)).sum()
    np.testing.assert_allclose(composed, direct, rtol=0, atol=1e-13 * size * np.abs(x).max())
