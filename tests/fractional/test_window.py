"""The short-memory operator: exact inside its window, with the closed-form truncation error."""

from __future__ import annotations

import numpy as np
import pytest

from quadsim.fractional import gl_weights, make_online_operator

DT = 1e-3


def run(order, samples, **options) -> np.ndarray:
    op = make_online_operator("window", order, DT, samples.shape[:-1], samples.shape[-1], **options)
    return np.stack([op.step(samples[..., k]) for k in range(samples.shape[-1])], axis=-1)


def test_window_requires_explicit_length() -> None:
    with pytest.raises(ValueError, match="length"):
        make_online_operator("window", 0.5, DT, (2,), 100)
    with pytest.raises(ValueError, match="length"):
        make_online_operator("window", 0.5, DT, (2,), 100, length=0)


def test_window_longer_than_run_is_exact() -> None:
    rng = np.random.default_rng(30)
    samples = rng.standard_normal((3, 400))
    orders = np.array([-0.9, 0.2, 0.9])
    window = run(orders, samples, length=400)
    op = make_online_operator("direct", orders, DT, (3,), 400)
    direct = np.stack([op.step(samples[:, k]) for k in range(400)], axis=-1)
    np.testing.assert_allclose(window, direct, rtol=1e-13, atol=1e-13 * np.abs(direct).max())


@pytest.mark.parametrize("order", [-0.5, 0.5])
def test_window_truncation_error_for_constant_input_is_closed_form(order: float) -> None:
    # For x = 1 the dropped tail is dt^-a sum_{j=l}^{n} w_j = dt^-a (w^(a-1)_n - w^(a-1)_{l-1}),
    # the cumulative sum of the weights being the weights of order a - 1.
    n_steps, length = 3000, 200
    window = run(order, np.ones((1, n_steps)), length=length)[0]
    exact = DT**-order * gl_weights(order - 1.0, n_steps)
    n = np.arange(n_steps)
    dropped = np.where(n >= length, exact - DT**-order * gl_weights(order - 1.0, length)[-1], 0.0)
    np.testing.assert_allclose(window, exact - dropped, rtol=1e-12)
    if order < 0:  # the error of an integral grows like t^beta: it keeps increasing
        assert np.all(np.diff(dropped[length:]) > 0)
