r"""Tests of quadsim.simulation.metrics against closed forms and independent root finding.

Tolerances are derived, not tuned:

* Composite trapezoidal rule on [0, T] with step h: :math:`|E| \le T h^2 \max|f''| / 12`.
* A crossing time found by linear interpolation between samples is off by at most
  :math:`h^2 \max|y''| / (8 |\dot y|)` (interpolation error of the chord divided by the slope);
  we allow twice that to cover the variation of :math:`\dot y, \ddot y` within one step.
* A sampled maximum misses the true peak by at most :math:`\max|y''| h^2 / 8` (the peak is at
  most h/2 from a sample, where the error is quadratic).
* Round-off: 1e-12 relative where the computation is exact in exact arithmetic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from quadsim.simulation.metrics import MetricSettings, divergence, input_metrics, tracking_metrics

try:
    from quadsim.plant.trajectories import StepSegment
except ImportError:  # pragma: no cover - only before trajectories.py lands

    @dataclass(frozen=True)
    class StepSegment:
        axis: int
        t_start: float
        t_end: float
        initial: float
        final: float


ROUND_OFF = 1e-12


def grid(duration: float, dt: float) -> np.ndarray:
    return np.arange(round(duration / dt) + 1) * dt


def interpolation_time_error(dt: float, curvature: float, slope: float) -> float:
    """Bound on the timing error of a linearly interpolated crossing (see module docstring)."""
    return 2.0 * dt**2 * curvature / (8.0 * abs(slope)) + ROUND_OFF


@dataclass(frozen=True)
class SecondOrder:
    r"""Unit step response of :math:`\omega_n^2 / (s^2 + 2\zeta\omega_n s + \omega_n^2)`."""

    zeta: float
    omega_n: float

    @property
    def omega_d(self) -> float:
        return self.omega_n * np.sqrt(1.0 - self.zeta**2)

    @property
    def decay(self) -> float:
        return self.zeta * self.omega_n

    def __call__(self, t):
        root = np.sqrt(1.0 - self.zeta**2)
        phase = np.arccos(self.zeta)
        return 1.0 - np.exp(-self.decay * t) / root * np.sin(self.omega_d * t + phase)

    def slope(self, t):
        return (
            self.omega_n
            / np.sqrt(1 - self.zeta**2)
            * np.exp(-self.decay * t)
            * np.sin(self.omega_d * t)
        )

    def curvature_bound(self, t):
        # |y''| = w_n/sqrt(1-z^2) e^{-z w_n t} |w_d cos - z w_n sin| <= w_n^2 e^{-z w_n t}/sqrt(.)
        return self.omega_n**2 * np.exp(-self.decay * t) / np.sqrt(1 - self.zeta**2)

    def overshoot_pct(self) -> float:
        return 100.0 * np.exp(-self.zeta * np.pi / np.sqrt(1.0 - self.zeta**2))

    def crossing(self, level: float) -> float:
        """First time the response reaches ``level`` < 1 (it rises monotonically until the peak)."""
        return brentq(lambda s: self(s) - level, 0.0, np.pi / self.omega_d, xtol=1e-15)

    def settling(self, band: float) -> float:
        r"""Exact last entry into :math:`|y - 1| \le` band, by root finding.

        The extrema of :math:`y - 1` are at :math:`t_k = k\pi/\omega_d` with magnitude
        :math:`e^{-\zeta\omega_n t_k}`; the last one above the band is followed by a single,
        monotone passage of :math:`|y - 1|` through the band before the next extremum.
        """
        k = 0
        while np.exp(-self.decay * (k + 1) * np.pi / self.omega_d) > band:
            k += 1
        t_k, t_next = k * np.pi / self.omega_d, (k + 1) * np.pi / self.omega_d
        zero = (np.ceil((self.omega_d * t_k + np.arccos(self.zeta)) / np.pi) * np.pi
                - np.arccos(self.zeta)) / self.omega_d  # fmt: skip
        assert t_k < zero < t_next
        return brentq(lambda s: abs(self(s) - 1.0) - band, t_k, zero, xtol=1e-15)

    def envelope_settling_bound(self, band: float) -> float:
        """Time after which the envelope e^{-z w_n t}/sqrt(1-z^2) is inside the band."""
        return -np.log(band * np.sqrt(1.0 - self.zeta**2)) / self.decay


def column(x: np.ndarray) -> np.ndarray:
    return np.asarray(x, dtype=float)[:, None]


# --------------------------------------------------------------------------------------------
# First-order step response y = 1 - exp(-t/tau)


TAU, DT_FIRST, T_FIRST = 0.5, 1e-3, 10.0


@pytest.fixture(scope="module")
def first_order():
    t = grid(T_FIRST, DT_FIRST)
    y = 1.0 - np.exp(-t / TAU)
    segment = StepSegment(axis=2, t_start=0.0, t_end=T_FIRST, initial=0.0, final=1.0)
    return t, tracking_metrics(t, column(y), np.ones((t.size, 1)), [segment])


def test_first_order_rise_and_settling_times(first_order):
    _, m = first_order
    # y' = (1 - L)/tau at level L and |y''| = (1 - L)/tau^2 there: error dt^2/(8 tau) each.
    per_crossing = interpolation_time_error(DT_FIRST, 1.0 / TAU**2, 1.0 / TAU)
    assert m["rise_time"][0] == pytest.approx(TAU * np.log(9.0), abs=2 * per_crossing)
    assert m["settling_time"][0] == pytest.approx(TAU * np.log(50.0), abs=per_crossing)
    assert m["overshoot_pct"][0] == 0.0  # monotone approach from below


def test_first_order_integral_criteria(first_order):
    t, m = first_order
    decay = np.exp(-T_FIRST / TAU)
    trap = T_FIRST * DT_FIRST**2 / 12.0  # times max|f''| per criterion
    iae = TAU * (1.0 - decay)  # -> tau for an infinite horizon
    ise = TAU / 2.0 * (1.0 - decay**2)
    itae = TAU**2 * (1.0 - decay * (1.0 + T_FIRST / TAU))
    assert m["iae"][0] == pytest.approx(iae, abs=trap / TAU**2)  # f = e^{-t/tau}
    assert m["ise"][0] == pytest.approx(ise, abs=trap * 4.0 / TAU**2)  # f = e^{-2t/tau}
    assert m["itae"][0] == pytest.approx(itae, abs=trap * 2.0 / TAU)  # f'' = e^(t/tau - 2/tau)
    assert m["rmse"][0] == pytest.approx(np.sqrt(ise / T_FIRST), rel=trap * 4.0 / TAU**2 / ise)


def test_integrals_discriminate_trapezoid_from_rectangle_rule(first_order):
    # Guard on the tolerances above: a left Riemann sum is off by ~dt/2, far outside them.
    t, m = first_order
    left_sum = np.sum(np.exp(-t[:-1] / TAU)) * DT_FIRST
    exact = TAU * (1.0 - np.exp(-T_FIRST / TAU))
    assert abs(left_sum - exact) > 100 * abs(m["iae"][0] - exact)


# --------------------------------------------------------------------------------------------
# Underdamped second-order step response


DT_SECOND = 1e-3


@pytest.mark.parametrize("zeta, omega_n", [(0.3, 4.0), (0.5, 2.0), (0.7, 6.0)])
def test_second_order_overshoot_rise_settling(zeta, omega_n):
    response = SecondOrder(zeta, omega_n)
    t = grid(12.0, DT_SECOND)
    step = StepSegment(axis=0, t_start=0.0, t_end=t[-1], initial=0.0, final=1.0)
    m = tracking_metrics(t, column(response(t)), np.ones((t.size, 1)), [step])

    peak_miss = 100.0 * omega_n**2 * DT_SECOND**2 / 8.0
    assert m["overshoot_pct"][0] == pytest.approx(response.overshoot_pct(), abs=peak_miss)

    low, high = response.crossing(0.1), response.crossing(0.9)
    rise_tol = sum(
        interpolation_time_error(DT_SECOND, response.curvature_bound(0.0), response.slope(s))
        for s in (low, high)
    )
    assert m["rise_time"][0] == pytest.approx(high - low, abs=rise_tol)

    t_settle = response.settling(0.02)
    settle_tol = interpolation_time_error(
        DT_SECOND, response.curvature_bound(t_settle - DT_SECOND), response.slope(t_settle)
    )
    assert m["settling_time"][0] == pytest.approx(t_settle, abs=settle_tol)
    assert m["settling_time"][0] <= response.envelope_settling_bound(0.02) + settle_tol


# --------------------------------------------------------------------------------------------
# Simple signals with exact answers


def test_rmse_of_sine_over_whole_periods():
    # The trapezoidal rule is exact for sin^2 over whole periods with >= 3 samples per period.
    amplitude, period = 0.7, 0.25
    t = grid(3 * period, period / 40)
    y = column(amplitude * np.sin(2 * np.pi * t / period))
    m = tracking_metrics(t, y, np.zeros_like(y))
    assert m["rmse"][0] == pytest.approx(amplitude / np.sqrt(2.0), rel=ROUND_OFF)
    assert m["ise"][0] == pytest.approx(amplitude**2 * t[-1] / 2.0, rel=ROUND_OFF)
    assert np.isnan(m["ss_error_pct"][0])  # reference 0: a percentage is meaningless


@pytest.mark.parametrize("reference", [2.0, -2.0])
def test_steady_state_error_of_constant_offset(reference):
    offset = 0.01
    t = grid(5.0, 0.01)
    r = np.full((t.size, 1), reference)
    m = tracking_metrics(t, r - offset, r)
    assert m["ss_error_abs"][0] == pytest.approx(offset, rel=ROUND_OFF)
    assert m["ss_error_pct"][0] == pytest.approx(100 * offset / abs(reference), rel=ROUND_OFF)
    assert m["iae"][0] == pytest.approx(offset * t[-1], rel=ROUND_OFF)


@pytest.mark.parametrize("window", [0.1, 0.25, 1.0])
def test_steady_state_window_covers_the_stated_fraction(window):
    # With e = t the window mean is the midpoint of the window, T (1 - w/2), iff the window
    # holds exactly the samples of the last w*T seconds (both ends included).
    t = grid(10.0, 0.01)
    y = column(1.0 - t)
    m = tracking_metrics(t, y, np.ones_like(y), settings=MetricSettings(ss_window=window))
    assert m["ss_error_abs"][0] == pytest.approx(10.0 * (1 - window / 2), rel=ROUND_OFF)


def test_effort_of_constant_input_and_several_inputs():
    t = grid(4.0, 0.01)
    levels = np.array([[19.6, 0.0, -0.3]])  # (B=1, M=3), e.g. thrust [N] and torques [N m]
    u = np.broadcast_to(levels, (t.size, 1, 3))
    m = input_metrics(t, u)
    assert m["effort"].shape == (1, 3)
    np.testing.assert_allclose(m["effort"], levels**2 * t[-1], rtol=ROUND_OFF)
    np.testing.assert_array_equal(m["chattering"], 0.0)


def test_chattering_of_square_wave():
    amplitude, samples_per_half_period, dt = 1.5, 7, 0.002
    k = np.arange(500)
    u = amplitude * (-1.0) ** (k // samples_per_half_period)
    switches = (k.size - 1) // samples_per_half_period
    m = input_metrics(k * dt, column(u))
    expected = 2 * amplitude * switches / ((k.size - 1) * dt)
    assert m["chattering"][0] == pytest.approx(expected, rel=ROUND_OFF)
    # Effort of a +-A square wave is A^2 T: the trapezoid over a switch averages A^2 and A^2.
    assert m["effort"][0] == pytest.approx(amplitude**2 * (k.size - 1) * dt, rel=ROUND_OFF)


# --------------------------------------------------------------------------------------------
# Step segments: several per run, down-steps, degenerate cases


def piecewise_step_response(t, segments, responses):
    """Reference and output of a staircase, each segment answered by its own SecondOrder."""
    y, r = np.zeros_like(t), np.zeros_like(t)
    for seg, response in zip(segments, responses, strict=True):
        after = t >= seg.t_start - 1e-12
        r[after] = seg.final
        y[after] = seg.initial + (seg.final - seg.initial) * response(t[after] - seg.t_start)
    return y, r


def test_multi_segment_with_down_step():
    segments = [
        StepSegment(axis=0, t_start=0.0, t_end=2.0, initial=0.0, final=0.0),  # hold: skipped
        StepSegment(axis=0, t_start=2.0, t_end=8.0, initial=0.0, final=1.0),
        StepSegment(axis=0, t_start=8.0, t_end=14.0, initial=1.0, final=-0.5),  # down
        StepSegment(axis=0, t_start=14.0, t_end=20.0, initial=-0.5, final=0.0),
    ]
    # Overshoot is largest on the down-step (least damping), settling slowest on the last
    # segment (smallest zeta*omega_n), rise time belongs to the first nonzero step.
    responses = [
        SecondOrder(0.5, 4.0),
        SecondOrder(0.5, 4.0),
        SecondOrder(0.2, 8.0),
        SecondOrder(0.7, 1.5),
    ]
    t = grid(20.0, DT_SECOND)
    y, r = piecewise_step_response(t, segments, responses)
    m = tracking_metrics(t, column(y), column(r), segments)

    active = responses[1:]
    peak_miss = 100.0 * max(s.omega_n for s in active) ** 2 * DT_SECOND**2 / 8.0
    expected_overshoot = max(s.overshoot_pct() for s in active)
    assert expected_overshoot == responses[2].overshoot_pct()
    assert m["overshoot_pct"][0] == pytest.approx(expected_overshoot, abs=peak_miss)

    settling = [s.settling(0.02) for s in active]
    assert np.argmax(settling) == 2
    slowest, t_settle = active[2], settling[2]
    settle_tol = interpolation_time_error(
        DT_SECOND, slowest.curvature_bound(t_settle - DT_SECOND), slowest.slope(t_settle)
    )
    assert m["settling_time"][0] == pytest.approx(t_settle, abs=settle_tol)

    first = responses[1]
    low, high = first.crossing(0.1), first.crossing(0.9)
    rise_tol = sum(
        interpolation_time_error(DT_SECOND, first.curvature_bound(0.0), first.slope(s))
        for s in (low, high)
    )
    assert m["rise_time"][0] == pytest.approx(high - low, abs=rise_tol)


def test_step_metrics_without_segments_are_nan():
    t = grid(1.0, 0.01)
    y = column(np.sin(t))
    m = tracking_metrics(t, y, y + 0.1)
    for key in ("overshoot_pct", "rise_time", "settling_time"):
        assert np.isnan(m[key][0])
    assert m["ss_error_abs"][0] == pytest.approx(0.1, rel=ROUND_OFF)


def test_settling_never_and_always():
    t = grid(10.0, 0.01)
    step = StepSegment(axis=2, t_start=0.0, t_end=10.0, initial=0.0, final=1.0)
    oscillating = 1.0 + 0.5 * np.cos(2 * np.pi * t)  # sustained, outside the band at t_end
    on_target = np.ones_like(t)  # already at the final value
    y = np.stack([oscillating, on_target], axis=1)
    m = tracking_metrics(t, y, np.ones_like(y), [step])
    assert np.isnan(m["settling_time"][0])
    assert m["overshoot_pct"][0] == pytest.approx(50.0, rel=ROUND_OFF)  # cos(2 pi t) hits 1
    assert m["settling_time"][1] == 0.0
    assert m["overshoot_pct"][1] == 0.0
    assert m["rise_time"][1] == 0.0  # past both levels at the first sample


@pytest.mark.parametrize(
    "tau, t_end, settled",
    [
        # Band entry t* = tau ln 50 (1.956 s for tau = 0.5, 7.824 s for tau = 2).
        (0.5, 2.3, False),  # in the band for 0.344 s < the 0.5 s floor
        (0.5, 2.5, True),  # 0.544 s >= max(0.5, 0.25)
        (2.0, 8.5, False),  # 0.676 s: above the floor but < 10 % of the 8.5 s segment
        (2.0, 9.0, True),  # 1.176 s >= max(0.5, 0.9)
        (0.5, 10.0, True),
    ],
)
def test_settling_needs_a_dwell_in_the_band(tau, t_end, settled):
    r"""y = 1 - e^{-t/tau} enters the 2 % band at t* = tau ln 50 and stays; it counts as settled
    only if the record shows it there for max(0.5 s, 10 % of the segment)."""
    t = grid(t_end, DT_FIRST)
    y = column(1.0 - np.exp(-t / tau))
    segment = StepSegment(axis=2, t_start=0.0, t_end=t_end, initial=0.0, final=1.0)
    m = tracking_metrics(t, y, np.ones_like(y), [segment])
    t_star = tau * np.log(50.0)
    dwell = t_end - t_star
    assert (dwell >= MetricSettings().required_dwell(0.0, t_end)) == settled  # the case holds
    if settled:
        tol = interpolation_time_error(DT_FIRST, 1.0 / tau**2, 1.0 / tau)
        assert m["settling_time"][0] == pytest.approx(t_star, abs=tol)
    else:
        assert np.isnan(m["settling_time"][0])


def test_entering_the_band_in_the_final_samples_is_not_settled():
    """The issue's case: an oscillation of +-0.19 about the final value up to 9.92 s of a 10 s
    run (a 1 m step, 2 % band = 0.02 m) was reported as settled at 7.92 s after a 2 s step."""
    t = grid(10.0, 0.01)
    y = np.where(t <= 9.92, 1.0 + 0.19 * np.cos(2 * np.pi * t), 1.0)
    segment = StepSegment(axis=2, t_start=2.0, t_end=10.0, initial=0.0, final=1.0)
    m = tracking_metrics(t, column(y), np.ones((t.size, 1)), [segment])
    assert np.isnan(m["settling_time"][0])
    # With the dwell requirement off, the old reading comes back: entry just after 9.92 s.
    lax = MetricSettings(settling_dwell=0.0, settling_min_dwell=0.0)
    m0 = tracking_metrics(t, column(y), np.ones((t.size, 1)), [segment], lax)
    assert 7.92 <= m0["settling_time"][0] <= 7.93


@pytest.mark.parametrize(
    "kwargs", [{"settling_dwell": 1.0}, {"settling_dwell": -0.1}, {"settling_min_dwell": -1.0}]
)
def test_dwell_settings_are_checked(kwargs):
    with pytest.raises(ValueError, match="settling_"):
        MetricSettings(**kwargs)


@settings(max_examples=25, deadline=None)
@given(
    offset=st.floats(-100.0, 100.0),
    scale=st.floats(0.01, 100.0),
    flip=st.booleans(),
)
def test_step_metrics_are_invariant_under_affine_maps(offset, scale, flip):
    # Mapping every signal and segment value by v -> a + c v (c < 0 turns up-steps into
    # down-steps) must leave the %/time metrics unchanged and scale the error integrals by |c|.
    gain = -scale if flip else scale
    response = SecondOrder(0.4, 5.0)
    t = grid(4.0, 2e-3)
    base = StepSegment(axis=0, t_start=0.0, t_end=4.0, initial=0.0, final=1.0)
    mapped = StepSegment(axis=0, t_start=0.0, t_end=4.0, initial=offset, final=offset + gain)
    y = column(response(t))
    ref = np.ones_like(y)
    m0 = tracking_metrics(t, y, ref, [base])
    m1 = tracking_metrics(t, offset + gain * y, offset + gain * ref, [mapped])
    for key in ("overshoot_pct", "rise_time", "settling_time"):
        np.testing.assert_allclose(m1[key], m0[key], rtol=1e-7, err_msg=key)
    for key in ("iae", "rmse"):
        np.testing.assert_allclose(m1[key], scale * m0[key], rtol=1e-7, err_msg=key)


# --------------------------------------------------------------------------------------------
# Divergence and NaN safety


def test_divergence_detection():
    dt = 0.01
    t = grid(5.0, dt)
    envelope = np.array([np.inf, 100.0])
    states = np.zeros((t.size, 4, 2))
    states[:, 0, 1] = 99.0 * np.sin(t)  # inside
    states[:, 1, 1] = np.exp(t)  # leaves |x| <= 100 at t = ln 100
    states[:, 2, 0] = np.exp(t)  # large but unbounded component: fine
    states[123:, 3, 0] = np.nan  # integrator blew up
    diverged, t_div = divergence(t, states, envelope)
    np.testing.assert_array_equal(diverged, [False, True, False, True])
    first_outside = (np.floor(np.log(100.0) / dt) + 1) * dt  # first grid time past ln 100
    np.testing.assert_allclose(t_div[[1, 3]], [first_outside, t[123]], rtol=ROUND_OFF)
    assert np.isnan(t_div[[0, 2]]).all()


def test_inf_in_unbounded_component_is_divergence():
    t = grid(1.0, 0.1)
    states = np.zeros((t.size, 1, 1))
    states[4:, 0, 0] = np.inf
    diverged, t_div = divergence(t, states, [np.inf])
    assert diverged[0] and t_div[0] == pytest.approx(t[4], rel=ROUND_OFF)


@pytest.mark.filterwarnings("error")
def test_nan_runs_are_isolated_and_silent():
    response = SecondOrder(0.5, 4.0)
    t = grid(6.0, 1e-3)
    step = StepSegment(axis=2, t_start=0.0, t_end=6.0, initial=0.0, final=1.0)
    healthy = response(t)
    with_nan, with_inf, huge = healthy.copy(), healthy.copy(), healthy.copy()
    with_nan[2000:] = np.nan
    with_inf[3000] = np.inf
    huge[4000:] = 1e300  # finite, but its square overflows
    y = np.stack([healthy, with_nan, with_inf, huge], axis=1)
    ref = np.ones_like(y)

    alone = tracking_metrics(t, column(healthy), np.ones((t.size, 1)), [step])
    batch = tracking_metrics(t, y, ref, [step])
    for key, value in batch.items():
        assert value.shape == (4,)
        np.testing.assert_allclose(value[0], alone[key][0], rtol=ROUND_OFF, err_msg=key)
        assert np.isnan(value[1:3]).all(), key
    assert np.isinf(batch["ise"][3])  # overflow is reported, not hidden as NaN

    u = np.stack([healthy, with_nan, with_inf], axis=1)
    effort = input_metrics(t, u)
    for key, value in effort.items():
        assert np.isfinite(value[0]) and np.isnan(value[1:]).all(), key


def test_input_validation():
    t = grid(1.0, 0.1)
    with pytest.raises(ValueError):
        tracking_metrics(t, np.zeros((t.size - 1, 1)), np.zeros((t.size - 1, 1)))
    with pytest.raises(ValueError):
        tracking_metrics(t[::-1], np.zeros((t.size, 1)), np.zeros((t.size, 1)))
    with pytest.raises(ValueError):
        divergence(t, np.zeros((t.size, 1, 2)), [1.0])
    with pytest.raises(ValueError):
        MetricSettings(rise_low=0.9, rise_high=0.1)
    with pytest.raises(ValueError):
        MetricSettings(ss_window=0.0)


def test_every_summary_metric_has_a_unit():
    """Figures label their axes with metric_unit: no metric column of a run may lack one."""
    from support import make_scenario

    from quadsim.simulation.batch import simulate
    from quadsim.simulation.columns import ID_COLUMNS
    from quadsim.simulation.metrics import metric_unit

    summary = simulate(make_scenario()).summary
    missing = [c for c in summary.columns if c not in ID_COLUMNS and not metric_unit(c)]
    assert missing == []
    assert metric_unit("z_iae") == "m s"
    assert metric_unit("theta_ise") == "rad^2 s"
    assert metric_unit("u_phi_chattering") == "N m/s"
    assert metric_unit("x_overshoot_pct") == "%"
