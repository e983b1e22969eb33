"""Schema of the reference trajectory: one validated spec model per trajectory type.

Each spec is a strict pydantic model (unknown keys, NaN and infinity are errors) tagged by a
literal ``type`` field, and builds its numerical :class:`quadsim.plant.trajectories.Trajectory` with
:meth:`build`. :data:`TrajectorySpec` is the discriminated union of all of them.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from quadsim.plant.trajectories import Circle, FigureEight, Hover, Square, Trajectory, Waypoints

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

Vector2 = tuple[float, float]
Vector3 = tuple[float, float, float]
Yaw = Annotated[float, Field(ge=-math.pi, le=math.pi)]


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_default=True)


class HoverStepSpec(_Spec):
    """A step of the hover setpoint to a second position."""

    time: float = Field(
        ge=0, le=MAX_TIME, description="time of the step [s], in [0, 1e5] (the longest run)"
    )
    position: Vector3 = Field(description="position commanded from `time` on (x, y, z) [m]")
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
    position: Vector3 = Field((0.0, 0.0, 7.0), description="hover position (x, y, z) [m]")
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
    start: Vector3 = Field((0.0, 0.0, 0.0), description="initial position (x, y, z) [m]")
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
    center: Vector2 = Field((0.0, 0.0), description="center (x, y) [m]")
    radius: float = Field(1.0, gt=0, le=1000, description="radius [m], (0, 1000]")
    period: float | None = Field(None, gt=0, description="time per revolution [s], > 0")
    angular_speed: float | None = Field(
        None, gt=0, description="angular speed 2 pi / period [rad/s], > 0"
    )
    direction: Literal["ccw", "cw"] = Field(
        "ccw", description="direction of travel seen from above (z up)"
    )
    altitude: float = Field(7.0, description="altitude at the start [m]")
    climb_rate: float = Field(0.0, description="vertical speed [m/s]; nonzero gives a helix")
    phase: float = Field(0.0, description="polar angle of the start point about the center [rad]")
    yaw_mode: Literal["fixed", "tangent"] = Field(
        "fixed", description="'fixed' holds `yaw`; 'tangent' faces along the path (plus `yaw`)"
    )
    yaw: Yaw = Field(0.0, description="fixed yaw, or offset from the path heading [rad]")
    ramp_time: float = Field(
        0.0, ge=0, description="duration of a smooth start from rest [s], >= 0; 0 = full speed"
    )

    @model_validator(mode="after")
    def _one_speed(self) -> CircleSpec:
        if (self.period is None) == (self.angular_speed is None):
            raise ValueError("give exactly one of period and angular_speed")
        return self

    def build(self) -> Trajectory:
        period = self.period if self.period is not None else 2.0 * math.pi / self.angular_speed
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
    center: Vector2 = Field((0.0, 0.0), description="center (crossing point) (x, y) [m]")
    amplitude_x: float = Field(2.0, gt=0, le=1000, description="half-width along x [m], > 0")
    amplitude_y: float = Field(1.0, gt=0, le=1000, description="half-width along y [m], > 0")
    period: float = Field(20.0, gt=0, description="time for one full eight [s], > 0")
    altitude: float = Field(7.0, description="altitude [m]")
    yaw: Yaw = Field(0.0, description="desired yaw [rad], in [-pi, pi]")
    ramp_time: float = Field(
        0.0, ge=0, description="duration of a smooth start from rest [s], >= 0; 0 = full speed"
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
