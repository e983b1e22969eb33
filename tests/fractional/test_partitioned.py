"""The partitioned (FFT) online operator must reproduce the direct GL sum to round-off."""

from __future__ import annotations

import numpy as np
import pytest

from quadsim.fractional import gl_weights, grunwald_letnikov, make_online_operator

DT = 1e-3
N_STEPS = 20_000  # 20 s at 1 ms: 9 far-field segments with the default near field of 64
# Both evaluations are the same sum in a different order; FFT round-off is O(eps log N) of the
# l1 size of the terms, ~1e-14 here. 1e-12 leaves two orders of magnitude of margin.
RELATIVE_TOLERANCE = 1e-12


def make_signal(kind: str, n_lanes: int, n_steps: int, rng: np.random.Generator) -> np.ndarray:
    """Test inputs of shape (n_lanes, n_steps): white noise, a smooth drifting sine, or the
    sign of a sine (the discontinuous switching term of sliding mode control)."""
    t = DT * np.arange(n_steps)
    if kind == "random":
        return rng.standard_normal((n_lanes, n_steps))
    frequency = rng.uniform(0.2, 5.0, size=(n_lanes, 1))
    phase = rng.uniform(0, 2 * np.pi, size=(n_lanes, 1))
    if kind == "smooth":
        return np.sin(2 * np.pi * frequency * t + phase) + 0.3 * t
    if kind == "sgn":
        return np.sign(np.sin(2 * np.pi * frequency * t + phase))
    raise ValueError(kind)


def term_scale(order: np.ndarray, samples: np.ndarray, per_step: bool = True) -> np.ndarray:
    """dt^-a sum_{j<=n} |w_j| max|x|: the l1 size of the terms of the GL sum, the size the
    round-off is relative to. Per lane and step, or (per_step=False) per lane for the whole run,
    which is the right scale for one long FFT: its round-off is spread over all outputs."""
    order = np.broadcast_to(order, samples.shape[:-1])
    cumulative = np.cumsum(np.abs(gl_weights(order, samples.shape[-1])), axis=-1)
    if not per_step:
        cumulative = cumulative[..., -1:]
    return DT ** -order[..., None] * cumulative * np.abs(samples).max(axis=-1, keepdims=True)


def run(method: str, order, samples: np.ndarray, **options) -> np.ndarray:
    op = make_online_operator(method, order, DT, samples.shape[:-1], samples.shape[-1], **options)
    return np.stack([op.step(samples[..., k]) for k in range(samples.shape[-1])], axis=-1)


def worst_relative_error(actual, desired, order, samples, per_step: bool = True) -> float:
    return float((np.abs(actual - desired) / term_scale(order, samples, per_step)).max())


@pytest.mark.parametrize("kind", ["random", "smooth", "sgn"])
@pytest.mark.parametrize("order", [-0.95, -0.5, 0.5, 0.95])
def test_partitioned_equals_direct_single_lane(kind: str, order: float) -> None:
    rng = np.random.default_rng(10)
    samples = make_signal(kind, 1, N_STEPS, rng)
    error = worst_relative_error(
        run("partitioned", order, samples), run("direct", order, samples), order, samples
    )
    assert error < RELATIVE_TOLERANCE


@pytest.mark.parametrize("kind", ["random", "smooth", "sgn"])
@pytest.mark.parametrize("per_lane_orders", [False, True], ids=["one-order", "per-lane-orders"])
def test_partitioned_equals_exact_sum_batch_of_64(kind: str, per_lane_orders: bool) -> None:
    # Reference: the offline FFT sum, equal to the direct sum to round-off relative to the
    # whole run's scale (tests/fractional/test_offline.py); the direct online operator at 64
    # lanes x 2e4 steps would take ~4 s per case. The per-step comparison with the direct
    # operator is made for one lane above and for a shorter batch run below.
    rng = np.random.default_rng(11)
    samples = make_signal(kind, 64, N_STEPS, rng)
    order = rng.uniform(-0.95, 0.95, size=64) if per_lane_orders else -0.95
    offline = grunwald_letnikov(samples, order, DT)
    partitioned = run("partitioned", order, samples)
    error = worst_relative_error(partitioned, offline, order, samples, per_step=False)
    assert error < RELATIVE_TOLERANCE


@pytest.mark.parametrize(
    ("n_steps", "near_field"),
    [(1, 64), (50, 64), (64, 64), (65, 64), (1000, 5), (777, 1), (4097, 16)],
)
def test_partitioned_block_boundaries(n_steps: int, near_field: int) -> None:
    # Run lengths on, just past and far from block boundaries, odd near fields, and the exact
    # integer orders, in a (2, 3) lane array with per-lane orders.
    rng = np.random.default_rng(12)
    orders = np.array([[-1.0, -0.3, 0.0], [0.7, 1.0, -0.3]])
    samples = rng.standard_normal((2, 3, n_steps))
    partitioned = run("partitioned", orders, samples, near_field=near_field)
    direct = run("direct", orders, samples)
    assert worst_relative_error(partitioned, direct, orders, samples) < RELATIVE_TOLERANCE


def test_partitioned_equals_direct_online_in_a_batch() -> None:
    rng = np.random.default_rng(13)
    samples = make_signal("sgn", 64, 3000, rng)
    orders = rng.choice([-0.9, -0.4, 0.6], size=64)
    error = worst_relative_error(
        run("partitioned", orders, samples), run("direct", orders, samples), orders, samples
    )
    assert error < RELATIVE_TOLERANCE


def test_partitioned_rejects_bad_near_field() -> None:
    with pytest.raises(ValueError, match="near_field"):
        make_online_operator("partitioned", 0.5, DT, (2,), 10, near_field=0)


def test_partitioned_memory_shares_weights_between_equal_orders() -> None:
    one_order = make_online_operator("partitioned", 0.5, DT, (64,), 4096)
    many_orders = make_online_operator("partitioned", np.linspace(-1, 1, 64), DT, (64,), 4096)
    history_bytes = 2 * 4096 * 64 * 8  # history + far-field accumulator
    assert one_order.nbytes < 1.2 * history_bytes
    assert many_orders.nbytes > 1.5 * history_bytes


def test_operators_of_equal_orders_share_their_weight_tables():
    # A batch with several fractional controllers of one beta computes (and holds) the
    # weights and spectra once per distinct set of orders, for as long as an operator uses it
    # or it is one of the few recent small ones.
    import gc

    from quadsim.fractional import partitioned

    first = make_online_operator("partitioned", [0.5, -0.5], 1e-3, (2,), 3000)
    same = make_online_operator("partitioned", [0.5, -0.5], 1e-3, (2,), 3000)
    other = make_online_operator("partitioned", [0.5, -0.4], 1e-3, (2,), 3000)
    longer = make_online_operator("partitioned", [0.5, -0.5], 1e-3, (2,), 5000)
    assert same._spectra is first._spectra and same._loop_weights is first._loop_weights
    assert other._spectra is not first._spectra and longer._spectra is not first._spectra
    key = next(k for k, v in partitioned._TABLES.items() if v is first._tables)
    del first, same
    gc.collect()
    # a few recent small tables stay for the next short runs of the same orders ...
    assert key in partitioned._TABLES
    again = make_online_operator("partitioned", [0.5, -0.5], 1e-3, (2,), 3000)
    assert again._tables is partitioned._TABLES[key]
    del again
    # ... until as many newer ones push them out: then an unused table is let go
    for beta in np.linspace(0.1, 0.3, partitioned._RECENT.maxlen):
        make_online_operator("partitioned", [beta, -0.5], 1e-3, (2,), 3000)
    gc.collect()
    assert key not in partitioned._TABLES
    assert other._tables in partitioned._TABLES.values()
