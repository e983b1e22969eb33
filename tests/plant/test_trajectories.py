"""Tests of the reference trajectories against closed forms and finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import TypeAdapter, ValidationError

from quadsim.plant.trajectories import (
    Circle,
    FigureEight,
    Hover,
    Reference,
    Square,
    StepSegment,
    Trajectory,
    Waypoints,
    minimum_jerk,
)
from quadsim.schema.trajectory import CircleSpec, SquareSpec, TrajectorySpec

H = 1e-4
# Central differences err by at most h^2/6 max|f'''| plus rounding ~eps |f| / h. The third
# derivatives of the differenced quantities (pos, vel, yaw, yaw rate) stay below 1000 in their
# units in every case below (the largest, ~200 m/s^4, is the snap of the quintic waypoint
# spline), and |f| <= 20, so this bounds the error by ~2e-6, while a wrong factor or sign in a
# derivative is off by O(1).
FD_TOL = H**2 / 6 * 1000 + 20 * np.finfo(float).eps / H
DERIVATIVE_PAIRS = [("pos", "vel"), ("vel", "acc"), ("yaw", "yaw_rate"), ("yaw_rate", "yaw_acc")]

SPEC = TypeAdapter(TrajectorySpec)


def assert_derivatives_consistent(traj: Trajectory, t: np.ndarray) -> None:
    """vel, acc (and yaw rate, acc) match central differences of pos (and yaw) at t."""
    ref, plus, minus = traj.evaluate(t), traj.evaluate(t + H), traj.evaluate(t - H)
    for value, rate in DERIVATIVE_PAIRS:
        central = (getattr(plus, value) - getattr(minus, value)) / (2 * H)
        np.testing.assert_allclose(getattr(ref, rate), central, rtol=0, atol=FD_TOL, err_msg=rate)


SMOOTH_CASES = {
    "square_quintic": Square(start=(0.5, -1, 0), t_climb=1, side=2, hold=4, transition_time=3),
    "hover_quintic_step": Hover((0, 0, 1), step_position=(1, -2, 3), step_time=1,
                                transition_time=2),
    "helix_ramp_tangent": Circle(1.5, 4.0, center=(1, 2), climb_rate=0.3, phase=0.7,
                                 yaw_mode="tangent", ramp_time=2.0),
    "circle_cw_tangent": Circle(2.0, 6.0, clockwise=True, yaw_mode="tangent"),
    "figure_eight_ramp": FigureEight(2.0, 1.0, 8.0, center=(1, 0), ramp_time=3.0),
    "waypoints_cubic": Waypoints([0, 1, 3, 4], [[0, 0, 0], [1, 2, 3], [-1, 0, 2], [0, 1, 1]],
                                 yaw=[0, 0.5, -0.3, 1.0], interpolation="cubic"),
    "waypoints_quintic": Waypoints([0, 1, 3, 4], [[0, 0, 0], [1, 2, 3], [-1, 0, 2], [0, 1, 1]],
                                   yaw=[0, 0.5, -0.3, 1.0], interpolation="quintic"),
}  # fmt: skip


@pytest.mark.parametrize("name", SMOOTH_CASES)
def test_derivatives_are_consistent(name: str) -> None:
    times = np.random.default_rng(0).uniform(0.0, 25.0, 400)
    if name.startswith("waypoints"):
        # Cubic spline accelerations jump at the last knot; stay inside the span.
        times = times * 4 / 25
    assert_derivatives_consistent(SMOOTH_CASES[name], times)


def test_reference_shapes_and_scalar_time() -> None:
    ref = SMOOTH_CASES["helix_ramp_tangent"].evaluate(np.linspace(0, 1, 7))
    assert isinstance(ref, Reference)
    assert ref.pos.shape == ref.vel.shape == ref.acc.shape == (7, 3)
    assert ref.t.shape == ref.yaw.shape == ref.yaw_rate.shape == ref.yaw_acc.shape == (7,)
    assert Square().evaluate(3.0).pos.shape == (1, 3)


def test_minimum_jerk_endpoints_and_derivatives() -> None:
    sigma, dsigma, d2sigma = minimum_jerk(np.array([-1.0, 0.0, 1.0, 2.0]))
    np.testing.assert_array_equal(sigma, [0, 0, 1, 1])
    np.testing.assert_array_equal(dsigma, 0)
    np.testing.assert_array_equal(d2sigma, 0)
    u = np.linspace(0.01, 0.99, 50)
    h = 1e-5
    # |sigma'''| <= 60 and |sigma''''| <= 360 on [0, 1].
    np.testing.assert_allclose(
        minimum_jerk(u)[1], (minimum_jerk(u + h)[0] - minimum_jerk(u - h)[0]) / (2 * h), atol=1e-8
    )
    np.testing.assert_allclose(
        minimum_jerk(u)[2], (minimum_jerk(u + h)[1] - minimum_jerk(u - h)[1]) / (2 * h), atol=1e-7
    )
    # Point symmetry sigma(1 - u) = 1 - sigma(u) of the rest-to-rest blend.
    np.testing.assert_allclose(minimum_jerk(1 - u)[0], 1 - minimum_jerk(u)[0], atol=1e-15)


def test_quintic_square_moves_rest_to_rest() -> None:
    square = Square(start=(0, 0, 0), altitude=5, t_climb=1, side=3, hold=4, transition_time=2.5)
    segments = square.step_segments(duration=30)
    starts = np.array([s.t_start for s in segments])
    at_start, at_end = square.evaluate(starts), square.evaluate(starts + 2.5)
    halfway = square.evaluate(starts + 1.25)
    for k, seg in enumerate(segments):
        assert at_start.pos[k, seg.axis] == pytest.approx(seg.initial, abs=1e-12)
        assert at_end.pos[k, seg.axis] == pytest.approx(seg.final, abs=1e-12)
        assert halfway.pos[k, seg.axis] == pytest.approx((seg.initial + seg.final) / 2, abs=1e-12)
    for ref in (at_start, at_end):
        np.testing.assert_allclose(ref.vel, 0, atol=1e-12)
        np.testing.assert_allclose(ref.acc, 0, atol=1e-12)
    # Minimum-jerk peak speed is 15/8 of the mean speed (side / transition_time).
    assert np.abs(halfway.vel[:, 0]).max() == pytest.approx(15 / 8 * 3 / 2.5)


def test_square_step_segments_visit_the_corners() -> None:
    x0, y0, z0, side, hold, t_climb, altitude = 1.0, -2.0, 0.5, 2.0, 10.0, 1.0, 7.0
    square = Square((x0, y0, z0), altitude, t_climb, side, hold)
    corners = [(x0 + side, y0), (x0 + side, y0 + side), (x0, y0 + side), (x0, y0)]
    # Each corner change moves exactly one axis, starting one hold after the previous change.
    expected = [StepSegment(2, t_climb, 60.0, z0, altitude)]
    previous = (x0, y0)
    for k, corner in enumerate(corners, start=1):
        axis = 0 if corner[0] != previous[0] else 1
        expected.append(StepSegment(axis, t_climb + k * hold, 60.0, previous[axis], corner[axis]))
        previous = corner
    # A segment ends when the next change of the same axis begins.
    for i, seg in enumerate(expected):
        later = [s.t_start for s in expected[i + 1 :] if s.axis == seg.axis]
        if later:
            expected[i] = StepSegment(seg.axis, seg.t_start, later[0], seg.initial, seg.final)
    assert square.step_segments(60.0) == expected
    # Ideal steps: the reference holds `final` over the whole segment, at rest.
    for seg in expected:
        ref = square.evaluate(np.linspace(seg.t_start, seg.t_end, 5, endpoint=False))
        np.testing.assert_array_equal(ref.pos[:, seg.axis], seg.final)
        np.testing.assert_array_equal(ref.vel, 0)
        np.testing.assert_array_equal(ref.acc, 0)
    assert square.evaluate(t_climb - 1e-9).pos[0, 2] == z0  # right-continuous step
    # A shorter run drops segments starting after it and ends the open ones at its end.
    short = square.step_segments(25.0)
    assert [(s.axis, s.t_start, s.t_end) for s in short] == [(2, 1, 25), (0, 11, 25), (1, 21, 25)]


def test_hover_step_segments_only_for_changed_axes() -> None:
    assert Hover((0, 0, 2)).step_segments(10) == []
    hover = Hover((0, 0, 2), step_position=(1, 0, 2), step_time=3)
    assert hover.step_segments(10) == [StepSegment(0, 3.0, 10.0, 0.0, 1.0)]
    assert hover.evaluate([2.9, 3.0]).pos[:, 0].tolist() == [0.0, 1.0]


def test_circle_speed_and_centripetal_acceleration() -> None:
    radius, period, climb, ramp = 1.5, 4.0, 0.3, 2.0
    circle = Circle(radius, period, center=(1, 2), altitude=3, climb_rate=climb, phase=0.7,
                    yaw_mode="tangent", ramp_time=ramp)  # fmt: skip
    start = circle.evaluate(0.0)
    np.testing.assert_allclose(start.vel, 0, atol=1e-15)
    expected_start = [1 + radius * np.cos(0.7), 2 + radius * np.sin(0.7), 3]
    np.testing.assert_allclose(start.pos[0], expected_start, rtol=1e-15)
    ref = circle.evaluate(np.linspace(ramp, ramp + 3 * period, 200))
    offset = ref.pos[:, :2] - (1, 2)
    np.testing.assert_allclose(np.hypot(*offset.T), radius, rtol=1e-12)
    speed = 2 * np.pi * radius / period
    np.testing.assert_allclose(np.hypot(*ref.vel[:, :2].T), speed, rtol=1e-12)
    np.testing.assert_allclose(ref.vel[:, 2], climb, rtol=1e-12)
    # Uniform circular motion: acceleration is -omega^2 times the offset, magnitude v^2 / R.
    np.testing.assert_allclose(ref.acc[:, :2], -((2 * np.pi / period) ** 2) * offset, atol=1e-12)
    np.testing.assert_allclose(np.hypot(*ref.acc[:, :2].T), speed**2 / radius, rtol=1e-12)
    # Tangent yaw is the heading of the horizontal velocity (compared modulo 2 pi).
    heading = np.arctan2(ref.vel[:, 1], ref.vel[:, 0])
    np.testing.assert_allclose(np.exp(1j * ref.yaw), np.exp(1j * heading), atol=1e-12)
    # After the ramp the clock lags the unramped one by ramp / 2.
    np.testing.assert_allclose(
        ref.pos[:, :2],
        Circle(radius, period, center=(1, 2), phase=0.7).evaluate(ref.t - ramp / 2).pos[:, :2],
        atol=1e-12,
    )


def test_clockwise_circle_heading() -> None:
    ref = Circle(2.0, 6.0, clockwise=True, yaw_mode="tangent").evaluate(np.linspace(0, 6, 13))
    heading = np.arctan2(ref.vel[:, 1], ref.vel[:, 0])
    np.testing.assert_allclose(np.exp(1j * ref.yaw), np.exp(1j * heading), atol=1e-12)
    assert np.all(ref.yaw_rate < 0)


def test_figure_eight_is_a_one_to_two_lissajous_curve() -> None:
    a, b, period = 2.0, 1.0, 8.0
    eight = FigureEight(a, b, period, center=(1, -1), altitude=4, ramp_time=3)
    ref = eight.evaluate(np.linspace(0, 30, 301))
    u, w = (ref.pos[:, 0] - 1) / a, (ref.pos[:, 1] + 1) / b
    # sin 2θ = 2 sin θ cos θ  =>  w^2 = 4 u^2 (1 - u^2).
    np.testing.assert_allclose(w**2, 4 * u**2 * (1 - u**2), atol=1e-12)
    np.testing.assert_array_equal(ref.pos[:, 2], 4)
    np.testing.assert_allclose(eight.evaluate(0.0).vel, 0, atol=1e-15)
    after_ramp = np.linspace(3, 20, 50)
    np.testing.assert_allclose(
        eight.evaluate(after_ramp + period).pos, eight.evaluate(after_ramp).pos, atol=1e-12
    )


WAYPOINT_TIMES = np.array([0.5, 1.5, 2.0, 4.0])
WAYPOINT_POS = np.array([[0, 0, 1], [2, 1, 3], [2, -1, 3], [0, 0, 2]], dtype=float)


@pytest.mark.parametrize("interpolation", ["linear", "cubic", "quintic"])
def test_waypoints_pass_through_knots_and_hold(interpolation: str) -> None:
    yaw = np.array([0.0, 0.3, -0.2, 0.1])
    traj = Waypoints(WAYPOINT_TIMES, WAYPOINT_POS, yaw=yaw, interpolation=interpolation)
    at_knots = traj.evaluate(WAYPOINT_TIMES)
    np.testing.assert_allclose(at_knots.pos, WAYPOINT_POS, atol=1e-12)
    np.testing.assert_allclose(at_knots.yaw, yaw, atol=1e-12)
    before, after = traj.evaluate([0.0, 0.4]), traj.evaluate([4.0, 5.0, 100.0])
    np.testing.assert_allclose(before.pos, WAYPOINT_POS[[0, 0]], atol=1e-12)
    np.testing.assert_allclose(after.pos, WAYPOINT_POS[[-1, -1, -1]], atol=1e-12)
    for ref in (before, after):
        for field in ("vel", "acc", "yaw_rate", "yaw_acc"):
            np.testing.assert_array_equal(getattr(ref, field), 0)
    if interpolation != "linear":
        # Clamped ends: the splines start and arrive at rest.
        np.testing.assert_allclose(traj.evaluate(WAYPOINT_TIMES[-1] - 1e-12).vel, 0, atol=1e-9)


def test_linear_waypoints_have_piecewise_constant_velocity() -> None:
    traj = Waypoints(WAYPOINT_TIMES, WAYPOINT_POS, interpolation="linear")
    slopes = np.diff(WAYPOINT_POS, axis=0) / np.diff(WAYPOINT_TIMES)[:, None]
    mid = (WAYPOINT_TIMES[:-1] + WAYPOINT_TIMES[1:]) / 2
    ref = traj.evaluate(mid)
    np.testing.assert_allclose(ref.vel, slopes, rtol=1e-12)
    np.testing.assert_array_equal(ref.acc, 0)
    # Right-continuous at a knot: the velocity is that of the interval that begins there.
    np.testing.assert_allclose(traj.evaluate(WAYPOINT_TIMES[1]).vel[0], slopes[1], rtol=1e-12)


def test_two_knot_quintic_spline_is_the_minimum_jerk_blend() -> None:
    start, end, t0, duration = np.array([0, 1, 2.0]), np.array([3, -1, 2.5]), 1.0, 2.0
    traj = Waypoints([t0, t0 + duration], [start, end], interpolation="quintic")
    t = np.linspace(t0, t0 + duration, 21)[:-1]
    sigma, dsigma, d2sigma = minimum_jerk((t - t0) / duration)
    ref = traj.evaluate(t)
    np.testing.assert_allclose(ref.pos, start + np.outer(sigma, end - start), atol=1e-12)
    np.testing.assert_allclose(ref.vel, np.outer(dsigma / duration, end - start), atol=1e-12)
    np.testing.assert_allclose(ref.acc, np.outer(d2sigma / duration**2, end - start), atol=1e-11)


def test_linear_waypoint_derivatives_between_knots() -> None:
    traj = Waypoints(WAYPOINT_TIMES, WAYPOINT_POS, interpolation="linear")
    assert_derivatives_consistent(traj, np.array([0.7, 1.0, 1.7, 3.0, 3.9]))


# --- spec models -----------------------------------------------------------------------------


def test_specs_build_the_matching_trajectory() -> None:
    assert isinstance(SPEC.validate_python({"type": "square"}).build(), Square)
    default = SquareSpec().build()
    assert default.step_segments(50)[0] == StepSegment(2, 1.0, 50.0, 0.0, 7.0)
    quintic = SPEC.validate_python({"type": "square", "smoothing": "quintic"}).build()
    assert quintic.transition_time == 2.0
    assert SquareSpec(transition_time=5.0).build().transition_time == 0.0  # ignored for 'none'
    t = np.linspace(0, 10, 11)
    by_period = CircleSpec(radius=2, period=5).build().evaluate(t)
    by_rate = SPEC.validate_python(
        {"type": "circle", "radius": 2, "angular_speed": 2 * math.pi / 5}
    ).build()
    np.testing.assert_allclose(by_rate.evaluate(t).pos, by_period.pos, atol=1e-12)
    hover = SPEC.validate_python(
        {"type": "hover", "position": [0, 0, 1], "step": {"time": 2, "position": [0, 0, 3]}}
    ).build()
    assert hover.step_segments(5) == [StepSegment(2, 2.0, 5.0, 1.0, 3.0)]
    assert isinstance(SPEC.validate_python({"type": "figure_eight"}).build(), FigureEight)
    knots = [[0, 0, 0, 1, 0.2], [2, 1, 0, 1, 0.4]]
    waypoints = SPEC.validate_python({"type": "waypoints", "waypoints": knots}).build()
    np.testing.assert_allclose(waypoints.evaluate(2.0).yaw, 0.4)


def _error_locations(data: dict) -> list[tuple]:
    with pytest.raises(ValidationError) as info:
        SPEC.validate_python(data)
    return [(e["loc"], e["type"], e["msg"]) for e in info.value.errors()]


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"type": "square", "side": -1.0}, "side"),
        ({"type": "square", "altitude": float("nan")}, "altitude"),
        ({"type": "square", "hold": float("inf")}, "hold"),
        ({"type": "square", "sidee": 2.0}, "sidee"),
        ({"type": "circle", "radius": 0, "period": 3}, "radius"),
        ({"type": "waypoints", "waypoints": [[0, 0, 0, 1], [2, 1, 0, 1], [1, 0, 0, 0]]},
         "waypoints"),
        ({"type": "waypoints", "waypoints": [[0, 0, 0, 1], [1, 1, 0]]}, "waypoints"),
        ({"type": "hover", "step": {"time": -1, "position": [0, 0, 1]}}, "time"),
    ],
)  # fmt: skip
def test_spec_rejects_bad_field_values(data: dict, field: str) -> None:
    errors = _error_locations(data)
    assert len(errors) == 1
    assert field in errors[0][0]


@pytest.mark.parametrize(
    ("data", "words"),
    [
        ({"type": "square", "smoothing": "quintic", "transition_time": 11.0, "hold": 10.0},
         ("transition_time", "hold")),
        ({"type": "circle", "period": 3, "angular_speed": 2.0}, ("period", "angular_speed")),
        ({"type": "circle"}, ("period", "angular_speed")),
        ({"type": "waypoints", "waypoints": [[0, 0, 0, 1, 0], [1, 1, 0, 1, 0]], "yaw": 0.1},
         ("yaw",)),
        ({"type": "waypoints", "waypoints": [[0, 0, 0, 1, 0], [1, 1, 0, 1]]}, ("waypoints",)),
        ({"type": "spiral"}, ("type",)),
    ],
)  # fmt: skip
def test_spec_rejects_impossible_combinations(data: dict, words: tuple[str, ...]) -> None:
    errors = _error_locations(data)
    assert len(errors) == 1
    text = " ".join(map(str, errors[0][0])) + " " + errors[0][2]
    for word in words:
        assert word in text
