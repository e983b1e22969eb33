"""Oustaloup and refined Oustaloup operators: the continuous filters against (jw)^a, the
realisation against scipy.signal, the discrete operator against the continuous filter."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from quadsim.fractional import (
    make_online_operator,
    oustaloup_error_bound,
    oustaloup_zpk,
    refined_oustaloup_zpk,
)
from quadsim.fractional.oustaloup import REFINED_B, REFINED_D, zoh_modal

BANDS = [(1e-2, 1e2), (1e-3, 1e3), (0.1, 10.0), (1.0, 2.0)]
ORDERS = [0.5, -0.5, 0.1, 0.9, -0.95, 0.999]


def response(zpk, w):
    """scipy.signal's frequency response of a zpk (the independent evaluation)."""
    zeros, poles, gain = zpk
    _, h = scipy.signal.freqresp(scipy.signal.ZerosPolesGain(zeros, poles, gain), w)
    return h


@pytest.mark.parametrize("band", BANDS, ids=str)
@pytest.mark.parametrize("n", [1, 2, 4, 8, 16])
@pytest.mark.parametrize("order", ORDERS)
def test_oustaloup_within_its_derived_bound_over_the_whole_band(band, n, order):
    """Phase and log-magnitude errors against (jw)^a stay within oustaloup_error_bound.

    The bound is derived from N, the band and the order (lattice ripple by Poisson summation,
    plus the pairs missing beyond the edges), not fitted; the only slack is round-off.
    """
    w_b, w_h = band
    w = np.geomspace(w_b, w_h, 2001)
    h = response(oustaloup_zpk(order, n, w_b, w_h), w)
    phase_error = np.abs(np.angle(h) - order * np.pi / 2)
    magnitude_error = np.abs(np.log(np.abs(h)) - order * np.log(w))
    phase_bound, magnitude_bound = oustaloup_error_bound(order, n, w_b, w_h, w)
    assert np.all(phase_error <= phase_bound * (1 + 1e-9) + 1e-12)
    assert np.all(magnitude_error <= magnitude_bound * (1 + 1e-9) + 1e-12)
    # ... and it is not vacuous: the phase error reaches 75 % of it somewhere (measured
    # 0.83 for N = 1 on 6 decades, 0.87-1.0 otherwise)
    assert np.max(phase_error / phase_bound) > 0.75


def test_oustaloup_accuracy_is_set_by_pairs_per_decade_and_by_the_edges():
    # The documented numbers (docs/fractional.md): band [1e-2, 1e2], a = 0.5.
    w_b, w_h = 1e-2, 1e2
    centre = math.sqrt(w_b * w_h)
    ripple = {}
    for n in (2, 4, 8):
        h = response(oustaloup_zpk(0.5, n, w_b, w_h), np.array([centre]))
        ripple[n] = abs(np.log(abs(h[0])))
        phase, magnitude = oustaloup_error_bound(0.5, n, w_b, w_h, np.array([centre]))
        assert ripple[n] <= magnitude[0]
    # the gain is exact at the geometric centre (mirror symmetry of the lattice)
    assert max(ripple.values()) < 1e-12
    # phase at a decade inside the top edge: the edge term, which tends to a w / w_h rad
    # (2.86 deg) for large N, dominates: 2.79 deg at N = 8, 2.86 deg at N = 16
    w = np.array([w_h / 10])
    for n in (8, 16):
        h = response(oustaloup_zpk(0.5, n, w_b, w_h), w)[0]
        assert 2.7 < np.degrees(abs(np.angle(h) - np.pi / 4)) < 2.9


@pytest.mark.parametrize("order", [0.3, -0.3, 0.7, -0.7])
def test_oustaloup_of_minus_a_is_the_inverse_filter(order):
    zeros, poles, gain = oustaloup_zpk(order, 5, 1e-2, 1e2)
    zeros_neg, poles_neg, gain_neg = oustaloup_zpk(-order, 5, 1e-2, 1e2)
    np.testing.assert_allclose(zeros_neg, poles, rtol=1e-14)
    np.testing.assert_allclose(poles_neg, zeros, rtol=1e-14)
    assert gain_neg == pytest.approx(1 / gain, rel=1e-14)


@pytest.mark.parametrize("n", [2, 4, 8])
@pytest.mark.parametrize("order", [0.3, 0.5, 0.9, -0.3, -0.5, -0.9])
def test_refined_oustaloup_phase_within_one_degree_inside_the_band(n, order):
    """Xue's filter: phase within 1 deg on [10 w_b, w_h / 10] of a 4-decade band (measured
    <= 0.55 deg for N >= 2), where the standard filter is off by up to 14 deg (N = 2) and still
    2.8 deg at N = 8. Its magnitude carries the published constant factor (d/b)^g (g = a, or
    1 + a for integrals, the integer part split off); without it, within 1.1 % there for
    N = 2 and 0.15 % for N >= 4 (measured 1.08 % and 0.14 %).
    """
    w_b, w_h = 1e-2, 1e2
    w = np.geomspace(10 * w_b, w_h / 10, 801)
    h = response(refined_oustaloup_zpk(order, n, w_b, w_h), w)
    phase_error = np.degrees(np.abs(np.angle(h) - order * np.pi / 2))
    assert phase_error.max() < 1.0
    gamma = order if order > 0 else 1 + order
    offset = gamma * math.log(REFINED_D / REFINED_B)
    magnitude_error = np.abs(np.log(np.abs(h)) - order * np.log(w) - offset)
    assert magnitude_error.max() < (0.012 if n == 2 else 0.002)
    standard = response(oustaloup_zpk(order, n, w_b, w_h), w)
    assert np.degrees(np.abs(np.angle(standard) - order * np.pi / 2)).max() > phase_error.max()


def test_refined_oustaloup_structure():
    zeros, poles, _ = refined_oustaloup_zpk(0.5, 3, 1e-2, 1e2)
    assert len(poles) == 2 * 3 + 3 and len(zeros) == len(poles)
    zeros, poles, _ = refined_oustaloup_zpk(-0.5, 3, 1e-2, 1e2)
    assert len(poles) == 2 * 3 + 3 and len(zeros) == len(poles) - 1  # strictly proper
    assert np.all(poles < 0)  # stable, also for integrals (the s of the factor cancels 1/s)
    with pytest.raises(ValueError, match="complex poles"):
        refined_oustaloup_zpk(0.5, 3, 1e-3, 0.5)


@pytest.mark.parametrize(
    "zpk",
    [
        oustaloup_zpk(0.5, 8, 1e-2, 1e2),
        oustaloup_zpk(-0.7, 16, 1e-3, 1e3),
        oustaloup_zpk(0.2, 4, 1e-4, 1e-2),  # poles closer than scipy.signal.residue's 1e-3
        refined_oustaloup_zpk(0.5, 8, 1e-2, 1e2),
        refined_oustaloup_zpk(-0.5, 4, 1e-3, 1e3),
    ],
    ids=["oust8", "oust16_neg", "oust_low_band", "refined8", "refined4_neg"],
)
def test_modal_zoh_realisation_against_scipy(zpk):
    """The modal ZOH realisation: its continuous form has scipy's frequency response of the zpk
    (1e-9 relative; measured 5e-10 at the lowest frequency of the refined filter, whose zero
    at s = 0 makes the modal sum cancel there, 1e-13 elsewhere), and its discretisation is the
    closed form of the ZOH of a diagonal system, A = e^{p dt}, B = (e^{p dt} - 1)/p (1e-12)."""
    zeros, poles, gain = zpk
    dt = 1e-3
    modal = zoh_modal(zeros, poles, gain, dt)
    # B is the ZOH of the unit input column, C the residues, D the direct term.
    p = np.log(modal.a) / dt
    np.testing.assert_allclose(p, poles, rtol=1e-9)
    np.testing.assert_allclose(modal.b, np.expm1(poles * dt) / poles, rtol=1e-12)
    w = np.geomspace(np.abs(poles).min() / 10, np.abs(poles).max() * 10, 400)
    # C (jw - A)^-1 B + D of the diagonal continuous system (scipy's StateSpace.freqresp goes
    # through the expanded polynomials, badly conditioned at these orders)
    h_modal = modal.d + np.sum(modal.c / (1j * w[:, None] - poles), axis=1)
    h = response(zpk, w)
    assert np.max(np.abs(h_modal / h - 1)) < 1e-9


def step_samples(method, order, dt, n_samples, **options):
    op = make_online_operator(method, order, dt, (1,), n_samples, **options)
    return np.array([op.step(np.ones(1))[0] for _ in range(n_samples)]), op


@pytest.mark.parametrize("method", ["oustaloup", "refined_oustaloup"])
@pytest.mark.parametrize("order", [0.5, -0.5, 0.8, -0.2])
def test_discrete_step_response_is_the_continuous_one(method, order):
    """A step is held over every sample, so the ZOH operator reproduces the continuous filter's
    step response (scipy.signal.step, its own realisation and integration) at every sample, for
    any dt: the dt -> 0 limit is reached at every dt, to round-off."""
    options = {"w_b": 1e-2, "w_h": 1e2, "n": 4}
    for dt in (1e-2, 1e-3, 1e-4):
        n_samples = int(round(2.0 / dt))
        y, op = step_samples(method, order, dt, n_samples, **options)
        t = np.arange(n_samples) * dt
        _, expected = scipy.signal.step(scipy.signal.ZerosPolesGain(*op.zpk(order)), T=t)
        np.testing.assert_allclose(y, expected, rtol=1e-9, atol=1e-11 * np.abs(expected).max())


@pytest.mark.parametrize("method", ["oustaloup", "refined_oustaloup"])
@pytest.mark.parametrize("order", [0.5, -0.5])
def test_discrete_operator_converges_to_the_continuous_filter(method, order):
    """For a smooth input, samples held over each step differ from the input by O(dt), so the
    operator converges to the continuous filter's response at first order in dt. Reference:
    scipy.signal.lsim of the continuous zpk on a 1e-5 s grid with linear interpolation
    (second order in its step: ~1e-10 here)."""
    options = {"w_b": 1e-2, "w_h": 1e2, "n": 4}
    duration = 3.0
    fine = np.linspace(0.0, duration, 300_001)

    def signal(t):
        return np.sin(3.0 * t) + 0.5 * np.cos(0.7 * t)

    op = make_online_operator(method, order, 1e-3, (1,), 2, **options)
    zpk = scipy.signal.ZerosPolesGain(*op.zpk(order))
    _, reference, _ = scipy.signal.lsim(zpk, signal(fine), fine, interp=True)
    errors = []
    steps = (1e-2, 5e-3, 2.5e-3, 1.25e-3)
    for dt in steps:
        n_samples = int(round(duration / dt)) + 1
        op = make_online_operator(method, order, dt, (1,), n_samples, **options)
        t = np.arange(n_samples) * dt
        y = np.array([op.step(np.array([signal(tk)]))[0] for tk in t])
        errors.append(np.max(np.abs(y - reference[:: int(round(dt / 1e-5))])))
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert 0.9 < slope < 1.1, (errors, slope)
    assert errors[-1] < 0.02 * np.abs(reference).max()


@pytest.mark.parametrize("method", ["oustaloup", "refined_oustaloup"])
def test_integer_orders_are_the_gl_operators(method):
    rng = np.random.default_rng(5)
    n, dt = 60, 0.01
    x = rng.standard_normal((3, n))
    op = make_online_operator(method, np.array([1.0, 0.0, -1.0]), dt, (3,), n, w_b=1, w_h=10, n=3)
    reference = make_online_operator("direct", np.array([1.0, 0.0, -1.0]), dt, (3,), n)
    y = np.stack([op.step(x[:, k]) for k in range(n)], axis=-1)
    expected = np.stack([reference.step(x[:, k]) for k in range(n)], axis=-1)
    np.testing.assert_allclose(y, expected, rtol=1e-13, atol=1e-13)
    assert op.n_states == 1


@pytest.mark.parametrize("method", ["oustaloup", "refined_oustaloup"])
def test_per_lane_orders_equal_one_operator_per_order(method):
    rng = np.random.default_rng(6)
    orders = np.array([[0.3, -0.3, 0.7, 0.3], [-0.7, 0.3, 0.0, 1.0]])
    options = {"w_b": 1e-2, "w_h": 1e2, "n": 3}
    x = rng.standard_normal((50, 2, 4))
    op = make_online_operator(method, orders, 1e-3, (2, 4), 50, **options)
    assert op.n_groups == 6
    y = np.array([op.step(xk) for xk in x])
    for i in range(2):
        for c in range(4):
            alone = make_online_operator(method, orders[i, c], 1e-3, (1,), 50, **options)
            expected = np.array([alone.step(xk[i, c : c + 1])[0] for xk in x])
            np.testing.assert_allclose(y[:, i, c], expected, rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("method", ["oustaloup", "refined_oustaloup"])
def test_memory_is_o_n_per_lane_and_independent_of_the_run(method):
    small = make_online_operator(method, 0.5, 1e-3, (100, 4), 1_000, w_b=1e-2, w_h=1e2, n=4)
    long = make_online_operator(method, 0.5, 1e-3, (100, 4), 1_000_000, w_b=1e-2, w_h=1e2, n=4)
    assert small.nbytes == long.nbytes
    states = 4 if method == "oustaloup" else 2 * 4 + 3
    assert small.n_states == states
    # per lane the state and four doubles of bookkeeping (order, scale, group, D); A, B, C
    # once for the single order (a few hundred bytes)
    assert 8 * 400 * states < small.nbytes < 8 * 400 * (states + 5)


@pytest.mark.parametrize("method", ["oustaloup", "refined_oustaloup"])
def test_options_are_validated(method):
    def make(**options):
        return make_online_operator(method, 0.5, 1e-3, (2,), 10, **options)

    with pytest.raises(ValueError, match="needs the options w_b, w_h"):
        make()
    with pytest.raises(ValueError, match="needs the options"):
        make(w_b=0.1, w_h=10)
    with pytest.raises(ValueError, match="0 < w_b < w_h"):
        make(w_b=10, w_h=10, n=3)
    with pytest.raises(ValueError, match="0 < w_b < w_h"):
        make(w_b=-1, w_h=10, n=3)
    with pytest.raises(ValueError, match="Nyquist"):
        make(w_b=1, w_h=math.pi / 1e-3, n=3)
    with pytest.raises(ValueError, match=r"n must lie in \[1, 64\]"):
        make(w_b=1, w_h=10, n=0)
    with pytest.raises(ValueError, match="n must be an integer"):
        make(w_b=1, w_h=10, n=2.5)
    with pytest.raises(TypeError, match="unexpected option"):
        make(w_b=1, w_h=10, n=3, length=4)
    assert make(w_b=1, w_h=10, n=3.0).approximation_order == 3


def test_scenario_checks_the_band_against_its_sample_time():
    from quadsim.foundation.errors import ScenarioError
    from quadsim.schema import scenario_from_dict

    data = {
        "name": "band",
        "duration": 1.0,
        "dt": 0.01,
        "vehicle": "paper_2kg",
        "trajectory": {"type": "hover", "position": [0, 0, 1]},
        "controllers": ["fosmc_paper"],
        "fractional": {"method": "oustaloup", "options": {"w_b": 0.01, "w_h": 400.0, "n": 4}},
    }
    with pytest.raises(ScenarioError, match="Nyquist"):
        scenario_from_dict(data)
    data["dt"] = 0.001
    assert scenario_from_dict(data).fractional.options["n"] == 4


@pytest.mark.parametrize("n", [4, 6])
@pytest.mark.parametrize("order", [0.85, 0.9, 0.95, 0.99])
@pytest.mark.parametrize("band", [(1e-3, 1e3), (1e-2, 1e2)])
def test_refined_filter_of_orders_near_one_is_built_and_follows_s_to_the_a(order, n, band):
    """Orders near 1 (once refused as "nearly coincident poles": the check measured the
    cancellation of the modal sum a decade below the band, where the filter tends to 0 like
    s^a, not the realisation's error) are built, and the discrete operator's frequency response
    follows (jw)^a with Xue's in-band gain (d/b)^a. Between a decade inside each band edge the
    measured phase error is < 0.01 rad and the magnitude within 0.02 dB of (d/b)^a w^a for
    N = 4 and 6; the bounds below leave a factor of 2-5."""
    w_b, w_h = band
    dt = 1e-5
    op = make_online_operator("refined_oustaloup", order, dt, (1,), 2, w_b=w_b, w_h=w_h, n=n)
    modal = zoh_modal(*op.zpk(order), dt, band=band)
    w = np.geomspace(10 * w_b, w_h / 10, 300)
    # The continuous form of the realisation the operator runs: C (jw - A)^-1 B + D with the
    # poles p = ln(A_d) / dt of its discrete transition.
    poles = np.log(modal.a) / dt
    h = modal.d + np.sum(modal.c / (1j * w[:, None] - poles), axis=1)
    phase_error = np.abs(np.angle(h) - order * math.pi / 2)
    assert phase_error.max() < 0.02
    magnitude_db = 20 * np.log10(np.abs(h) / (REFINED_D / REFINED_B) ** order / w**order)
    assert np.abs(magnitude_db).max() < 0.1


@pytest.mark.parametrize("n", [2, 4, 6, 8])
@pytest.mark.parametrize("order", [0.8, 0.85, 0.9, 0.95, 0.99])
def test_refined_filter_near_one_on_an_asymmetric_band_is_built(order, n):
    # The band [1e-3, 1e2] at N = 4-8 refused these orders; its realisation is checked in band.
    op = make_online_operator("refined_oustaloup", order, 1e-3, (1,), 2, w_b=1e-3, w_h=1e2, n=n)
    assert np.isfinite(op.step(np.ones(1))).all()
