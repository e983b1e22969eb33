"""The compiled per-sample step of every online method equals the method's numpy step."""

import numpy as np
import pytest

from quadsim.foundation.jit import compiled, jit
from quadsim.fractional import make_online_operator
from quadsim.fractional.compiled import step4


@jit(cache=False)  # it takes in the operators' step: see quadsim.foundation.jit.jit
def _drive(bank, inputs, k0, k1, out):
    """Push samples k0 <= n < k1 of inputs (N, L, 4), lane by lane, as the compiled loop does."""
    x = np.empty(4)
    y = np.empty(4)
    for n in range(k0, k1):
        for lane in range(inputs.shape[1]):
            for c in range(4):
                x[c] = inputs[n, lane, c]
            step4(bank, lane, n, x, y)
            for c in range(4):
                out[n, lane, c] = y[c]


CASES = [
    ("partitioned", {}),
    ("partitioned", {"near_field": 16}),
    ("direct", {}),
    ("window", {"length": 37}),
    ("soe", {}),
    ("soe", {"n_exact": 5, "tol": 1e-8}),
    ("oustaloup", {"w_b": 1e-2, "w_h": 1e2, "n": 4}),
    ("oustaloup", {"w_b": 1e-3, "w_h": 1e3, "n": 8}),
    ("refined_oustaloup", {"w_b": 1e-2, "w_h": 1e2, "n": 3}),
]


@pytest.mark.parametrize("method,options", CASES)
@pytest.mark.parametrize("orders", ["shared", "per_lane"])
def test_compiled_step_equals_numpy_step(method, options, orders):
    rng = np.random.default_rng(3)
    n_steps, lanes = 300, 5
    order = 0.35 if orders == "shared" else rng.uniform(-0.9, 0.9, size=(lanes, 4))
    if orders == "per_lane":
        order[0, :3] = (-1.0, 0.0, 1.0)  # integer orders: exact special cases of some methods
    # a smooth part plus a sign-switching part: both kinds of input the controllers feed
    t = np.arange(n_steps) * 1e-3
    inputs = np.sin(7 * t)[:, None, None] + np.sign(rng.standard_normal((n_steps, lanes, 4)))
    reference = make_online_operator(method, order, 1e-3, (lanes, 4), n_steps, **options)
    expected = np.array([reference.step(inputs[n]) for n in range(n_steps)])

    op = make_online_operator(method, order, 1e-3, (lanes, 4), n_steps, **options)
    bank = op.compiled_bank()
    out = np.empty_like(inputs)
    chunk = op.chunk_length or n_steps
    for k0 in range(0, n_steps, chunk):
        k1 = min(n_steps, k0 + chunk)
        compiled(_drive)(bank, inputs, k0, k1, out)
        op.after_chunk(k1)
    # Round-off only: the sums are reordered. Scale: sum_j |w_j| max|x| dt^-a <= ~1e3 here.
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-11 * np.abs(expected).max())


@pytest.mark.parametrize("near_field", [16, 64])
def test_long_run_sums_short_segments_in_the_loop_and_long_ones_by_fft(near_field):
    """Far-field segments up to LOOP_SEGMENT are summed by the compiled step, longer ones by
    FFT between chunks: with 1500 samples both kinds are in play, and the sum equals the
    numpy step's (all by FFT) to round-off."""
    from quadsim.fractional.compiled import LOOP_SEGMENT

    rng = np.random.default_rng(5)
    n_steps, lanes = 1500, 3
    order = rng.uniform(-0.9, 0.9, size=(lanes, 4))
    inputs = rng.standard_normal((n_steps, lanes, 4))
    reference = make_online_operator("partitioned", order, 1e-3, (lanes, 4), n_steps,
                                     near_field=near_field)  # fmt: skip
    expected = np.array([reference.step(inputs[n]) for n in range(n_steps)])
    op = make_online_operator("partitioned", order, 1e-3, (lanes, 4), n_steps,
                              near_field=near_field)  # fmt: skip
    sizes = op._segment_sizes
    assert any(s <= LOOP_SEGMENT for s in sizes) and any(s > LOOP_SEGMENT for s in sizes)
    assert op.chunk_length == 2 * LOOP_SEGMENT
    bank = op.compiled_bank()
    out = np.empty_like(inputs)
    for k0 in range(0, n_steps, op.chunk_length):
        k1 = min(n_steps, k0 + op.chunk_length)
        compiled(_drive)(bank, inputs, k0, k1, out)
        op.after_chunk(k1)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-11 * np.abs(expected).max())
