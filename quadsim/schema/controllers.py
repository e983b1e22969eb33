"""Schema of the controllers a scenario compares (gains per channel, with units)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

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


ControllerSpec = Annotated[FBLSpec | FOSMCSpec | SMCSpec, Field(discriminator="type")]
