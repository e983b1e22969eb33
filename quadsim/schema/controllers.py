"""Schema of the controllers a scenario compares (gains per channel, with units)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from .common import (
    NonNegativePerChannel,
    OrderPerChannel,
    PositivePerChannel,
    StrictModel,
)

NAME_PATTERN = r"^[A-Za-z][A-Za-z0-9_\-]*$"


class OuterLoopSpec(StrictModel):
    """Position loop shared by every attitude-based controller (x/y errors -> roll/pitch)."""

    kp: float = Field(
        1.0, gt=0, description="x/y position gain Kp [1/s^2], > 0 (natural frequency^2)"
    )
    kd: float = Field(2.0, gt=0, description="x/y velocity gain Kd [1/s], > 0")
    tilt_limit_deg: float = Field(
        30.0, gt=0, lt=85, description="clamp of the commanded |roll|, |pitch| [deg], in (0, 85)"
    )
    filter_bandwidth: float = Field(
        40.0,
        gt=0,
        description=(
            "natural frequency of the critically damped command filter that produces the desired "
            "roll/pitch and their first two derivatives [rad/s], > 0"
        ),
    )


class _ControllerBase(StrictModel):
    name: str = Field(
        description="label of this controller in tables and files; letters, digits, _ and -",
        pattern=NAME_PATTERN,
    )
    outer: OuterLoopSpec = Field(default_factory=OuterLoopSpec, description="position loop")
    singularity_limit_deg: float = Field(
        85.0,
        gt=0,
        lt=90,
        description=(
            "thrust singularity guard: cos(phi)cos(theta) is floored at cos of this angle [deg], "
            "in (0, 90)"
        ),
    )


class FBLSpec(_ControllerBase):
    """Feedback linearization with PD(+I) virtual inputs (the paper's baseline)."""

    type: Literal["fbl"] = Field(description="controller type")
    name: str = Field("fbl", description="label in tables and files", pattern=NAME_PATTERN)
    kp: PositivePerChannel = Field(
        description="proportional gains Kp per channel (z, roll, pitch, yaw) [1/s^2], > 0"
    )
    kd: PositivePerChannel = Field(description="derivative gains Kd per channel [1/s], > 0")
    ki: NonNegativePerChannel = Field(
        0.0, description="integral gains Ki per channel [1/s^3], >= 0 (paper: 0)"
    )


class _SlidingModeBase(_ControllerBase):
    lam: PositivePerChannel = Field(
        alias="lambda",
        description="sliding surface slope lambda per channel [1/s], > 0",
    )
    eta: NonNegativePerChannel = Field(
        description="proportional reaching gain eta per channel [1/s], >= 0"
    )
    k: NonNegativePerChannel = Field(
        description=(
            "switching gain k per channel [m/s^2 for z, rad/s^2 for angles, times s^-beta], >= 0"
        )
    )
    switching: Literal["sign", "sat", "tanh"] = Field(
        "sign", description="switching function: sign (paper), sat(S/eps) or tanh(S/eps)"
    )
    boundary_layer: float = Field(
        0.05, gt=0, description="eps of the sat/tanh boundary layer [units of S], > 0"
    )


class FOSMCSpec(_SlidingModeBase):
    """Fractional-order sliding mode control, S = D^beta e_dot + lambda e (the paper's law)."""

    type: Literal["fosmc"] = Field(description="controller type")
    name: str = Field("fosmc", description="label in tables and files", pattern=NAME_PATTERN)
    beta: OrderPerChannel = Field(
        description="fractional order beta per channel, 0 <= beta < 1 (beta = 0 is classical SMC)"
    )


class SMCSpec(_SlidingModeBase):
    """Classical (integer-order) sliding mode control, S = e_dot + lambda e."""

    type: Literal["smc"] = Field(description="controller type")
    name: str = Field("smc", description="label in tables and files", pattern=NAME_PATTERN)


class UncertaintyBoundsSpec(StrictModel):
    """Declared plant uncertainty of the robust FOSMC (paper sec. 4)."""

    mass: tuple[float, float] = Field(description="plant mass range [m_min, m_max] [kg], > 0")
    inertia_scale: tuple[float, float] = Field(
        (1.0, 1.0), description="plant inertia / design inertia range [s_min, s_max] [-], > 0"
    )
    drag: tuple[float, float] | None = Field(
        None, description="translational drag range [Kt_min, Kt_max] [N s/m] (default: design)"
    )
    force: float = Field(0.0, ge=0, description="bound on unmodelled force |F| [N], >= 0")
    torque: float = Field(0.0, ge=0, description="bound on unmodelled torque |M| [N m], >= 0")

    @model_validator(mode="after")
    def _ordered(self) -> UncertaintyBoundsSpec:
        for name in ("mass", "inertia_scale", "drag"):
            pair = getattr(self, name)
            if pair is not None and not (0 <= pair[0] <= pair[1] and pair[1] > 0):
                raise ValueError(f"{name} range must satisfy 0 < min <= max, got {list(pair)}")
        if self.mass[0] <= 0 or self.inertia_scale[0] <= 0:
            raise ValueError("mass and inertia_scale ranges must be positive")
        return self


class RobustFOSMCSpec(_SlidingModeBase):
    """FOSMC whose switching gain k is derived every sample from declared uncertainty bounds.

    k >= zeta (F_bar + eta0) + (zeta - 1) |u_eq| with b_hat = sqrt(b_min b_max),
    zeta = sqrt(b_max / b_min) (Slotine & Li 1991, sec. 7.2; the paper's eq. 68).
    """

    type: Literal["robust_fosmc"] = Field(description="controller type")
    name: str = Field("robust_fosmc", description="label in tables and files", pattern=NAME_PATTERN)
    beta: OrderPerChannel = Field(description="fractional order beta per channel, 0 <= beta < 1")
    k: NonNegativePerChannel = Field(
        0.0, description="unused: k is derived from the bounds (kept for a uniform schema)"
    )
    eta0: NonNegativePerChannel = Field(
        description="reaching margin eta0 per channel [m/s^2 for z, rad/s^2 for angles], >= 0"
    )
    bounds: UncertaintyBoundsSpec = Field(description="declared plant uncertainty")


class AdaptiveFOSMCSpec(_SlidingModeBase):
    """FOSMC with a switching gain adapted online, k_dot = gamma |S| outside a dead zone."""

    type: Literal["adaptive_fosmc"] = Field(description="controller type")
    name: str = Field(
        "adaptive_fosmc", description="label in tables and files", pattern=NAME_PATTERN
    )
    beta: OrderPerChannel = Field(description="fractional order beta per channel, 0 <= beta < 1")
    k: NonNegativePerChannel = Field(description="initial switching gain k(0) per channel, >= 0")
    gamma: NonNegativePerChannel = Field(
        description="adaptation rate gamma per channel [gain units per (S units s)], >= 0"
    )
    dead_zone: NonNegativePerChannel = Field(
        0.01, description="no adaptation while |S| <= this [units of S], >= 0"
    )
    k_max: PositivePerChannel = Field(
        50.0, description="upper bound of the adapted gain (projection) per channel, > 0"
    )


class PIDSpec(_ControllerBase):
    """Cascaded PID with gravity and tilt compensation and clamping anti-windup."""

    type: Literal["pid"] = Field(description="controller type")
    name: str = Field("pid", description="label in tables and files", pattern=NAME_PATTERN)
    kp: PositivePerChannel = Field(description="proportional gains per channel [1/s^2], > 0")
    kd: PositivePerChannel = Field(description="derivative gains per channel [1/s], > 0")
    ki: NonNegativePerChannel = Field(description="integral gains per channel [1/s^3], >= 0")
    integral_limit: PositivePerChannel = Field(
        1.0, description="clamp of |ki * integral| per channel [m/s^2 or rad/s^2], > 0"
    )


ControllerSpec = Annotated[
    FBLSpec | FOSMCSpec | SMCSpec | RobustFOSMCSpec | AdaptiveFOSMCSpec | PIDSpec,
    Field(discriminator="type"),
]
