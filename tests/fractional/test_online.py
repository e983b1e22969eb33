"""Tests of the online GL operators: interface, bookkeeping and agreement with the offline sum."""

from __future__ import annotations

import numpy as np
import pytest

from quadsim.fractional import (
    ONLINE_METHODS,
    OnlineFractionalOperator,
    gl_weights,
    grunwald_letnikov,
    make_online_operator,
)

# Options each method needs for the interface tests (the approximate ones need parameters).
METHOD_OPTIONS: dict[str, dict] = {
    "window": {"length": 16},
    "oustaloup": {"w_b": 0.01, "w_h": 100.0, "n": 4},
    "refined_oustaloup": {"w_b": 0.01, "w_h": 100.0, "n": 4},
}


def run_online(op: OnlineFractionalOperator, samples: np.ndarray) -> np.ndarray:
    """Push samples (time on the last axis) one by one; return outputs in the same layout."""
    return np.stack([op.step(samples[..., k]) for k in range(samples.shape[-1])], axis=-1)


def sum_scale(order: np.ndarray, samples: np.ndarray, dt: float) -> np.ndarray:
    """dt^-a sum_{j<=n} |w_j| max|x|: the size of the terms of the GL sum, per lane and step,
    against which round-off is measured."""
    n = samples.shape[-1]
    order = np.broadcast_to(order, samples.shape[:-1])
    cumulative = np.cumsum(np.abs(gl_weights(order, n)), axis=-1)
    return dt ** -order[..., None] * cumulative * np.abs(samples).max(axis=-1, keepdims=True)


def assert_close_to_scale(actual: np.ndarray, desired: np.ndarray, tolerance: np.ndarray) -> None:
    """|actual - desired| <= tolerance elementwise (tolerance may vary per element)."""
    ratio = np.abs(actual - desired) / tolerance
    assert np.all(ratio <= 1.0), f"worst error is {ratio.max():.3g} x the tolerance"


def test_online_methods_registry() -> None:
    assert "direct" in ONLINE_METHODS
    for method in ONLINE_METHODS:
        op = make_online_operator(method, 0.5, 0.01, (2,), 10, **METHOD_OPTIONS.get(method, {}))
        assert isinstance(op, OnlineFractionalOperator)
        assert op.method == method
    with pytest.raises(ValueError, match="unknown online fractional method"):
        make_online_operator("magic", 0.5, 0.01, (2,), 10)


@pytest.mark.parametrize("shape", [(), (5,), (3, 4)])
def test_direct_equals_offline_at_every_step(shape: tuple[int, ...]) -> None:
    rng = np.random.default_rng(2)
    n, dt = 300, 1e-3
    samples = rng.standard_normal(shape + (n,))
    order = rng.uniform(-1, 1, size=shape)
    op = make_online_operator("direct", order, dt, shape, n)
    online = run_online(op, samples)
    offline = grunwald_letnikov(samples, order, dt)
    # Both are the same sum, one by BLAS, one by FFT: round-off only.
    assert_close_to_scale(online, offline, 1e-13 * sum_scale(order, samples, dt))
    assert op.n == n


def test_direct_integer_orders_are_classical_operators() -> None:
    rng = np.random.default_rng(3)
    n, dt = 50, 0.1
    x = rng.standard_normal((3, n))
    op = make_online_operator("direct", np.array([1.0, 0.0, -1.0]), dt, (3,), n)
    y = run_online(op, x)
    np.testing.assert_allclose(y[0], np.diff(x[0], prepend=0.0) / dt, rtol=1e-14, atol=1e-13)
    np.testing.assert_allclose(y[1], x[1], rtol=1e-15)
    np.testing.assert_allclose(y[2], dt * np.cumsum(x[2]), rtol=1e-13, atol=1e-13)


def test_order_broadcast_groups_equal_orders() -> None:
    # One order per batch row, shared by the 4 channels; 3 distinct values among 8 rows.
    orders = np.array([0.5, -0.5, 0.5, 0.2, 0.2, 0.5, -0.5, 0.5])[:, None]
    op = make_online_operator("direct", orders, 0.01, (8, 4), 20)
    assert op.n_groups == 3
    assert op.order.shape == (8, 4)
    assert not op.order.flags.writeable
    single = make_online_operator("direct", 0.5, 0.01, (4096, 4), 20)
    assert single.n_groups == 1


@pytest.mark.parametrize("method", ONLINE_METHODS)
def test_reset_restarts_from_time_zero(method: str) -> None:
    rng = np.random.default_rng(4)
    x = rng.standard_normal((2, 40))
    op = make_online_operator(method, 0.3, 0.01, (2,), 40, **METHOD_OPTIONS.get(method, {}))
    first = run_online(op, x)
    op.reset()
    assert op.n == 0
    np.testing.assert_array_equal(run_online(op, x), first)


@pytest.mark.parametrize("method", ONLINE_METHODS)
def test_step_returns_a_new_array(method: str) -> None:
    op = make_online_operator(method, -0.5, 0.01, (3,), 5, **METHOD_OPTIONS.get(method, {}))
    y0 = op.step(np.ones(3))
    y0_copy = y0.copy()
    op.step(np.full(3, 7.0))
    np.testing.assert_array_equal(y0, y0_copy)


@pytest.mark.parametrize("method", ONLINE_METHODS)
def test_bad_samples_and_too_many_steps(method: str) -> None:
    options = METHOD_OPTIONS.get(method, {})
    op = make_online_operator(method, 0.5, 0.01, (2, 3), 2, **options)
    with pytest.raises(ValueError, match="shape"):
        op.step(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="shape"):
        op.step(np.zeros(6))
    assert op.n == 0
    op.step(np.zeros((2, 3)))
    op.step(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="n_steps"):
        op.step(np.zeros((2, 3)))
    assert op.n == 2


@pytest.mark.parametrize("method", ONLINE_METHODS)
def test_bad_construction_arguments(method: str) -> None:
    options = METHOD_OPTIONS.get(method, {})
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        make_online_operator(method, 1.5, 0.01, (2,), 10, **options)
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        make_online_operator(method, np.array([0.5, np.nan]), 0.01, (2,), 10, **options)
    with pytest.raises(ValueError, match="broadcast"):
        make_online_operator(method, np.zeros(3), 0.01, (2,), 10, **options)
    with pytest.raises(ValueError, match="dt"):
        make_online_operator(method, 0.5, -0.01, (2,), 10, **options)
    with pytest.raises(ValueError, match="n_steps"):
        make_online_operator(method, 0.5, 0.01, (2,), 0, **options)
    with pytest.raises(TypeError, match="unexpected option"):
        make_online_operator(method, 0.5, 0.01, (2,), 10, no_such_option=1, **options)
