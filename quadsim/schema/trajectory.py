"""Schema of the reference trajectory: one validated spec model per trajectory type.

Each spec is a strict pydantic model (unknown keys, NaN and infinity are errors) tagged by a
literal ``type`` field, and builds its numerical :class:`quadsim.plant.trajectories.Trajectory` with
:meth:`build`. :data:`TrajectorySpec` is the discriminated union of all of them.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import ConfigDict, Field, field_validator, model_validator

from ..foundation.fields import (
    MAX_COORDINATE,
    MAX_SPEED,
    Coordinate,
    CountedModel,
    Position2,
    Position3,
)
from ..plant.trajectories import Circle, FigureEight, Hover, Square, Trajectory, Waypoints

__all__ = [
    "HoverStepSpec",
    "HoverSpec",
    "SquareSpec",
    "CircleSpec",
    "FigureEightSpec",
    "WaypointsSpec",
    "TrajectorySpec",
]

#: Latest time anything in a trajectory may happen [s]: the longest run (Scenario.duration).
#: Later events could never be flown, and times near 1e16 s lose the spacing of doubles
#: that separates one switch from the next.
MAX_TIME = 1e5
#: Shortest hold of a square corner [s]: the shortest sample time (Scenario.dt). Corner times
#: t_climb + k hold must stay distinct in floating point.
MIN_HOLD = 1e-6

#: Fastest revolution of a circle [rad/s] (period >= 2 pi / 1000 s): beyond it the reference's
#: acceleration r w^2 exceeds any vehicle's, and the phase w t loses its digits over a long run.
MAX_ANGULAR_SPEED = 1e3
MIN_PERIOD = 2 * math.pi / MAX_ANGULAR_SPEED
Yaw = Annotated[float, Field(ge=-math.pi, le=math.pi)]


class _Spec(CountedModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_default=True)


class HoverStepSpec(_Spec):
    """A step of the hover setpoint to a second position."""

    time: float = Field(
        ge=0, le=MAX_TIME, description="time of the step [s], in [0, 1e5] (the longest run)"
    )
    position: Position3 = Field(
        description="position commanded from `time` on (x, y, z) [m], each in [-1e4, 1e4]"
    )
    transition_time: float = Field(
        0.0,
        ge=0,
        le=MAX_TIME,
        description="0 = ideal step, else minimum-jerk transition duration [s], at least one "
        "sample dt (a shorter one falls between samples) and at most 1e5 (the longest run)",
    )


class HoverSpec(_Spec):
    """Hold a position and yaw, optionally with one step (a step-response test)."""

    type: Literal["hover"] = "hover"
    position: Position3 = Field(
        (0.0, 0.0, 7.0), description="hover position (x, y, z) [m], each in [-1e4, 1e4]"
    )
    yaw: Yaw = Field(0.0, description="desired yaw [rad], in [-pi, pi]")
    step: HoverStepSpec | None = Field(None, description="optional step to a second position")

    def build(self) -> Trajectory:
        if self.step is None:
            return Hover(self.position, self.yaw)
        return Hover(
            self.position,
            self.yaw,
            step_position=self.step.position,
            step_time=self.step.time,
            transition_time=self.step.transition_time,
        )


class SquareSpec(_Spec):
    """The source paper's square reference (§5): climb, then the four corners of a square.

    The paper gives no numbers except its altitude error, 0.077 m = 1.1 %, which implies an
    altitude of 0.077 / 0.011 = 7 m; that is the default. The other defaults are our choice:
    a 2 m side keeps the ideal 2 m position steps within small-angle tilts for a typical
    position loop, and a 10 s hold lets a step response settle (2 % band) before the next
    corner, so overshoot and settling time are measurable per segment. The climb at 1 s leaves
    one second of hover at the start to expose initial transients separately.
    """

    type: Literal["square"] = "square"
    start: Position3 = Field(
        (0.0, 0.0, 0.0), description="initial position (x, y, z) [m], each in [-1e4, 1e4]"
    )
    altitude: float = Field(7.0, gt=0, le=1000, description="altitude of the square [m], (0, 1000]")
    t_climb: float = Field(
        1.0,
        ge=0,
        le=MAX_TIME,
        description="time of the climb to `altitude` [s], in [0, 1e5] (the longest run)",
    )
    side: float = Field(2.0, gt=0, le=1000, description="side length of the square [m], (0, 1000]")
    hold: float = Field(
        10.0,
        ge=MIN_HOLD,
        le=MAX_TIME,
        description="time between corner changes [s], in [1e-6, 1e5] (the shortest sample "
        "time, the longest run)",
    )
    yaw: Yaw = Field(0.0, description="desired yaw [rad], in [-pi, pi]")
    smoothing: Literal["none", "quintic"] = Field(
        "none",
        description="'none' = ideal steps (the paper's figures), 'quintic' = minimum-jerk moves",
    )
    transition_time: float = Field(
        2.0,
        gt=0,
        le=MAX_TIME,
        description="duration of each quintic move [s], in [dt, hold] (a shorter one falls "
        "between samples); ignored for 'none'",
    )

    @model_validator(mode="after")
    def _transition_fits_in_hold(self) -> SquareSpec:
        if self.smoothing == "quintic" and self.transition_time > self.hold:
            raise ValueError(
                f"transition_time ({self.transition_time} s) must not exceed hold "
                f"({self.hold} s): each move must end before the next one begins"
            )
        return self

    def build(self) -> Trajectory:
        return Square(
            start=self.start,
            altitude=self.altitude,
            t_climb=self.t_climb,
            side=self.side,
            hold=self.hold,
            yaw=self.yaw,
            transition_time=self.transition_time if self.smoothing == "quintic" else 0.0,
        )


class CircleSpec(_Spec):
    """A horizontal circle, or a helix when ``climb_rate`` is nonzero.

    Give the speed as exactly one of ``period`` and ``angular_speed`` (= 2 pi / period).
    """

    type: Literal["circle"] = "circle"
    center: Position2 = Field((0.0, 0.0), description="center (x, y) [m], each in [-1e4, 1e4]")
    radius: float = Field(1.0, gt=0, le=1000, description="radius [m], (0, 1000]")
    period: float | None = Field(
        None,
        ge=MIN_PERIOD,
        le=MAX_TIME,
        description="time per revolution [s], in [2 pi / 1000, 1e5]",
    )
    angular_speed: float | None = Field(
        None,
        ge=2 * math.pi / MAX_TIME,
        le=MAX_ANGULAR_SPEED,
        description="angular speed 2 pi / period [rad/s], in [2 pi / 1e5, 1000]",
    )
    direction: Literal["ccw", "cw"] = Field(
        "ccw", description="direction of travel seen from above (z up)"
    )
    altitude: Coordinate = Field(7.0, description="altitude at the start [m], in [-1e4, 1e4]")
    climb_rate: float = Field(
        0.0,
        ge=-MAX_SPEED,
        le=MAX_SPEED,
        description="vertical speed [m/s], in [-300, 300]; nonzero gives a helix",
    )
    phase: float = Field(
        0.0,
        ge=-2 * math.pi,
        le=2 * math.pi,
        description="polar angle of the start point about the center [rad], in [-2 pi, 2 pi]",
    )
    yaw_mode: Literal["fixed", "tangent"] = Field(
        "fixed", description="'fixed' holds `yaw`; 'tangent' faces along the path (plus `yaw`)"
    )
    yaw: Yaw = Field(0.0, description="fixed yaw, or offset from the path heading [rad]")
    ramp_time: float = Field(
        0.0,
        ge=0,
        le=MAX_TIME,
        description="duration of a smooth start from rest [s], in [0, 1e5]; 0 = full speed",
    )

    @model_validator(mode="after")
    def _one_speed(self) -> CircleSpec:
        if (self.period is None) == (self.angular_speed is None):
            raise ValueError("give exactly one of period and angular_speed")
        return self

    def build(self) -> Trajectory:
        period = self.period
        if period is None:
            assert self.angular_speed is not None  # _one_speed: exactly one of the two is given
            period = 2.0 * math.pi / self.angular_speed
        return Circle(
            radius=self.radius,
            period=period,
            center=self.center,
            altitude=self.altitude,
            climb_rate=self.climb_rate,
            phase=self.phase,
            clockwise=self.direction == "cw",
            yaw_mode=self.yaw_mode,
            yaw=self.yaw,
            ramp_time=self.ramp_time,
        )


class FigureEightSpec(_Spec):
    """A figure-eight: x = a sin(2 pi t/P), y = b sin(4 pi t/P) about a center, at an altitude."""

    type: Literal["figure_eight"] = "figure_eight"
    center: Position2 = Field(
        (0.0, 0.0), description="center (crossing point) (x, y) [m], each in [-1e4, 1e4]"
    )
    amplitude_x: float = Field(2.0, gt=0, le=1000, description="half-width along x [m], > 0")
    amplitude_y: float = Field(1.0, gt=0, le=1000, description="half-width along y [m], > 0")
    period: float = Field(
        20.0,
        ge=MIN_PERIOD,
        le=MAX_TIME,
        description="time for one full eight [s], in [2 pi / 1000, 1e5]",
    )
    altitude: Coordinate = Field(7.0, description="altitude [m], in [-1e4, 1e4]")
    yaw: Yaw = Field(0.0, description="desired yaw [rad], in [-pi, pi]")
    ramp_time: float = Field(
        0.0,
        ge=0,
        le=MAX_TIME,
        description="duration of a smooth start from rest [s], in [0, 1e5]; 0 = full speed",
    )

    def build(self) -> Trajectory:
        return FigureEight(
            amplitude_x=self.amplitude_x,
            amplitude_y=self.amplitude_y,
            period=self.period,
            center=self.center,
            altitude=self.altitude,
            yaw=self.yaw,
            ramp_time=self.ramp_time,
        )


Knot = Annotated[list[float], Field(min_length=4, max_length=5)]


class WaypointsSpec(_Spec):
    """Timed waypoints ``[t, x, y, z]`` or ``[t, x, y, z, yaw]``, interpolated, last one held.

    'linear' gives piecewise-constant velocity and zero acceleration; 'cubic' a C2 spline with
    zero velocity at both ends; 'quintic' a C4 spline with zero velocity and acceleration at
    both ends. Knot yaws [rad] are interpolated as given (unwrapped); without them the yaw is
    the constant ``yaw``.
    """

    type: Literal["waypoints"] = "waypoints"
    waypoints: list[Knot] = Field(
        min_length=2,
        description="knots [t s, x m, y m, z m(, yaw rad)], >= 2, times strictly increasing",
    )
    interpolation: Literal["linear", "cubic", "quintic"] = Field(
        "cubic", description="interpolation between knots"
    )
    yaw: Yaw = Field(0.0, description="constant yaw when the knots give none [rad]")

    @field_validator("waypoints")
    @classmethod
    def _consistent_knots(cls, knots: list[list[float]]) -> list[list[float]]:
        if len({len(k) for k in knots}) > 1:
            raise ValueError("waypoints must all have yaw ([t, x, y, z, yaw]) or none")
        times = [k[0] for k in knots]
        if times[0] < 0:
            raise ValueError(f"waypoints times must be >= 0, got {times[0]}")
        if times[-1] > MAX_TIME:
            raise ValueError(f"waypoints times must be <= {MAX_TIME:g} s, got {times[-1]}")
        for i, knot in enumerate(knots):
            far = [v for v in knot[1:4] if abs(v) > MAX_COORDINATE]
            if far:
                raise ValueError(
                    f"knot {i}: coordinates must be in [-{MAX_COORDINATE:g}, "
                    f"{MAX_COORDINATE:g}] m, got {far[0]}"
                )
            if len(knot) == 5 and abs(knot[4]) > MAX_TIME:
                raise ValueError(f"knot {i}: yaw must be in [-1e5, 1e5] rad, got {knot[4]}")
        for i, (earlier, later) in enumerate(zip(times, times[1:], strict=False)):
            if later <= earlier:
                raise ValueError(
                    f"waypoints times must be strictly increasing: knot {i + 1} at {later} s "
                    f"follows knot {i} at {earlier} s"
                )
        return knots

    @model_validator(mode="after")
    def _single_yaw_source(self) -> WaypointsSpec:
        if len(self.waypoints[0]) == 5 and "yaw" in self.model_fields_set:
            raise ValueError("give yaw either per waypoint or as the constant `yaw`, not both")
        return self

    def build(self) -> Trajectory:
        knots = [list(k) for k in self.waypoints]
        times = [k[0] for k in knots]
        positions = [k[1:4] for k in knots]
        yaw = [k[4] for k in knots] if len(knots[0]) == 5 else self.yaw
        return Waypoints(times, positions, yaw=yaw, interpolation=self.interpolation)


TrajectorySpec = Annotated[
    HoverSpec | SquareSpec | CircleSpec | FigureEightSpec | WaypointsSpec,
    Field(discriminator="type"),
]
"""Any trajectory spec, selected by its ``type`` field."""
