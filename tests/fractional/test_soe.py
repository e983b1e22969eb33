"""The sum-of-exponentials operator: kernel accuracy as stated, and the operator against the
direct sum within the error bound that the kernel accuracy implies."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import poch, rgamma

from quadsim.fractional import gl_weights, grunwald_letnikov, make_online_operator, soe_tail_modes

DT = 1e-3
ROUND_OFF = 1e-13  # relative to dt^-a sum |w_j| max|x|, as for the exact methods


def sample_lags(n_exact: int, n_steps: int) -> np.ndarray:
    """Every lag near the start of the tail, then log-spaced lags up to n_steps - 1."""
    dense = np.arange(n_exact, min(n_steps, n_exact + 500))
    sparse = np.geomspace(n_exact, n_steps - 1, 1500).astype(np.int64)
    return np.unique(np.concatenate((dense, sparse)))


def tail_weights(rates: np.ndarray, amplitudes: np.ndarray, lags: np.ndarray) -> np.ndarray:
    return (amplitudes[:, None] * np.exp(-rates[:, None] * lags)).sum(axis=0)


@pytest.mark.parametrize("tol", [1e-6, 1e-10])
@pytest.mark.parametrize("n_exact", [2, 16])
@pytest.mark.parametrize("n_steps", [300, 100_000])
@pytest.mark.parametrize("order", [-0.999, -0.95, -0.5, -0.05, 0.001, 0.3, 0.95, 0.999])
def test_kernel_relative_error_within_tolerance(order, n_exact, n_steps, tol) -> None:
    rates, amplitudes = soe_tail_modes(order, n_exact, n_steps, tol)
    lags = sample_lags(n_exact, n_steps)
    exact = gl_weights(order, n_steps)[lags]
    relative_error = np.abs(tail_weights(rates, amplitudes, lags) / exact - 1.0)
    assert relative_error.max() <= tol


def test_kernel_against_independent_gamma_ratio_at_a_million_lags() -> None:
    # w_j = Gamma(j - a) / (Gamma(-a) Gamma(j + 1)) = poch(j + 1, -a - 1) / Gamma(-a), evaluated
    # by scipy independently of the recursion (and accurate to ~1e-13 at these large j).
    n_steps, tol = 1_000_000, 1e-10
    lags = np.geomspace(1e4, n_steps - 1, 200).astype(np.int64)
    for order in (-0.7, 0.4):
        rates, amplitudes = soe_tail_modes(order, 16, n_steps, tol)
        exact = poch(lags + 1.0, -order - 1.0) * rgamma(-order)
        assert np.abs(tail_weights(rates, amplitudes, lags) / exact - 1.0).max() <= tol


def test_mode_count_grows_logarithmically_with_run_length() -> None:
    counts = [len(soe_tail_modes(-0.5, 16, n, 1e-10)[0]) for n in (10**4, 10**5, 10**6, 10**7)]
    increments = np.diff(counts)
    # One decade of run length adds a fixed number of log-spaced panels' worth of modes.
    assert np.all(increments > 0) and np.ptp(increments) <= 15 and counts[-1] < 120


def test_integer_orders_have_exact_modes() -> None:
    for order in (0.0, 1.0):
        rates, _ = soe_tail_modes(order, 2, 1000)
        assert rates.size == 0
    rates, amplitudes = soe_tail_modes(-1.0, 2, 1000)
    np.testing.assert_array_equal(tail_weights(rates, amplitudes, np.arange(2, 1000)), 1.0)


def run(method, order, samples, **options) -> np.ndarray:
    op = make_online_operator(method, order, DT, samples.shape[:-1], samples.shape[-1], **options)
    return np.stack([op.step(samples[..., k]) for k in range(samples.shape[-1])], axis=-1)


def error_bound(order, samples, tol, n_exact, whole_run_round_off=False) -> np.ndarray:
    """tol dt^-a sum_{K<=j<=n} |w_j| max|x| (kernel) + round-off, per lane and step.

    The round-off is relative to the size of the terms up to step n, or of the whole run when
    the reference is the offline FFT sum, whose round-off is spread over all outputs."""
    order = np.broadcast_to(order, samples.shape[:-1])[..., None]
    abs_weights = np.abs(gl_weights(order[..., 0], samples.shape[-1]))
    tail = np.cumsum(np.where(np.arange(samples.shape[-1]) >= n_exact, abs_weights, 0.0), -1)
    terms = np.cumsum(abs_weights, axis=-1)
    if whole_run_round_off:
        terms = terms[..., -1:]
    size = DT**-order * np.abs(samples).max(axis=-1, keepdims=True)
    return size * (tol * tail + ROUND_OFF * terms)


@pytest.mark.parametrize("tol", [1e-4, 1e-10])
@pytest.mark.parametrize("kind", ["random", "sgn"])
def test_soe_operator_within_stated_bound(kind: str, tol: float) -> None:
    rng = np.random.default_rng(20)
    n_steps, n_lanes = 20_000, 6
    t = DT * np.arange(n_steps)
    if kind == "random":
        samples = rng.standard_normal((n_lanes, n_steps))
    else:
        samples = np.sign(np.sin(2 * np.pi * rng.uniform(0.2, 5, (n_lanes, 1)) * t))
    orders = np.array([-1.0, -0.95, -0.5, 0.3, 0.95, 0.999])
    soe = run("soe", orders, samples, tol=tol)
    # Reference: the offline FFT sum (the direct online sum over 2e4 steps is slow to test).
    exact = grunwald_letnikov(samples, orders, DT)
    bound = error_bound(orders, samples, tol, 16, whole_run_round_off=True)
    assert np.all(np.abs(soe - exact) <= bound)


def test_soe_constant_input_shows_kernel_error() -> None:
    # A constant input integrates the kernel error with one sign per mode group, so a loose
    # tolerance gives an error well above round-off but inside the stated bound.
    n_steps, tol = 5000, 1e-4
    samples = np.ones((1, n_steps))
    soe = run("soe", -0.5, samples, tol=tol)
    direct = run("direct", -0.5, samples)
    error = np.abs(soe - direct)
    bound = error_bound(-0.5, samples, tol, 16)
    assert np.all(error <= bound)
    assert error.max() > 1e-3 * bound.max()  # the check is not vacuous


def test_soe_per_lane_orders_in_a_batch_and_memory() -> None:
    rng = np.random.default_rng(21)
    samples = rng.standard_normal((4, 8, 3000))
    orders = rng.choice([-0.8, -0.2, 0.5], size=(4, 1))
    soe = run("soe", orders, samples)
    direct = run("direct", orders, samples)
    assert np.all(np.abs(soe - direct) <= error_bound(orders, samples, 1e-10, 16))
    short = make_online_operator("soe", 0.5, DT, (64,), 10**3)
    long = make_online_operator("soe", 0.5, DT, (64,), 10**6)
    assert long.nbytes < 2 * short.nbytes  # memory independent of run length up to log N


def test_soe_rejects_bad_options() -> None:
    with pytest.raises(ValueError, match="n_exact"):
        make_online_operator("soe", 0.5, DT, (2,), 100, n_exact=1)
    with pytest.raises(ValueError, match="tol"):
        make_online_operator("soe", 0.5, DT, (2,), 100, tol=1e-15)
