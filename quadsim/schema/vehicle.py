"""Schema of the vehicle (design model) and of the plant's deviations from it."""

from __future__ import annotations

from typing import Annotated

from pydantic import BeforeValidator, Field, model_validator

from ..foundation.fields import FieldValueError, NonNegative3, StrictModel, _broadcast3

#: Lightest vehicle [kg]: 1 g. Lighter ones make m g, the hover thrust every controller
#: divides by, underflow towards zero.
MIN_MASS = 1e-3
_Moment = Annotated[float, Field(ge=1e-9, le=1e5)]
#: Principal moments of inertia [kg m^2]: the controllers divide by them.
Inertia3 = Annotated[tuple[_Moment, _Moment, _Moment], BeforeValidator(_broadcast3)]


class VehicleSpec(StrictModel):
    """Physical parameters of a quadrotor. As ``vehicle`` it is the controllers' design model."""

    name: str = Field("custom", description="label of this parameter set")
    source: str = Field("", description="where the numbers come from (citation)")
    mass: float = Field(
        ge=MIN_MASS,
        le=1000,
        description="mass m [kg], in [1e-3, 1000] (a 1 g micro air vehicle to a 1 t drone)",
    )
    inertia: Inertia3 = Field(
        description="principal moments of inertia Ix, Iy, Iz [kg m^2], in [1e-9, 1e5] (a 1 g "
        "vehicle of 1 mm size to a 1 t one of 10 m)"
    )
    drag: NonNegative3 = Field(  # type: ignore[assignment]  # a number, broadcast
        0.0, description="linear translational drag Kt per axis [N s/m], >= 0; scalar = all axes"
    )
    rot_drag: NonNegative3 = Field(  # type: ignore[assignment]  # a number, broadcast
        0.0, description="rotational drag Kr per body axis [N m s/rad], >= 0; scalar = all axes"
    )
    rotor_inertia: float = Field(0.0, ge=0, description="rotor inertia Jr [kg m^2], >= 0")
    arm_length: float | None = Field(None, gt=0, description="arm length l [m], > 0")
    thrust_coeff: float | None = Field(
        None, gt=0, description="rotor thrust coefficient b [N s^2] (thrust = b w^2), > 0"
    )
    torque_coeff: float | None = Field(
        None, gt=0, description="rotor drag-torque coefficient d [N m s^2], > 0"
    )
    gravity: float = Field(
        9.81,
        ge=0.1,
        le=30,
        description="gravitational acceleration g [m/s^2], in [0.1, 30] (Ceres' 0.28 to "
        "beyond Jupiter's 24.8; hover thrust m g must not vanish)",
    )


class PlantSpec(StrictModel):
    """How the simulated plant differs from the design model (``vehicle``).

    Give a quantity either absolutely (``mass``) or as a factor (``mass_scale``), not both.
    Unset fields equal the design model.
    """

    mass: float | None = Field(
        None, ge=MIN_MASS, le=1000, description="plant mass [kg], in [1e-3, 1000]"
    )
    mass_scale: float | None = Field(
        None, gt=0, le=100, description="plant mass / design mass [-], in (0, 100]"
    )
    inertia: Inertia3 | None = Field(None, description="plant Ix, Iy, Iz [kg m^2], in [1e-9, 1e5]")
    inertia_scale: float | None = Field(
        None, gt=0, le=100, description="plant inertia / design inertia [-], in (0, 100]"
    )
    drag: NonNegative3 | None = Field(None, description="plant translational drag [N s/m], >= 0")
    drag_scale: float | None = Field(
        None, ge=0, le=100, description="plant drag / design drag [-], in [0, 100]"
    )
    rot_drag: NonNegative3 | None = Field(
        None, description="plant rotational drag [N m s/rad], >= 0"
    )
    rotor_inertia: float | None = Field(None, ge=0, description="plant rotor inertia [kg m^2]")

    @model_validator(mode="after")
    def _absolute_or_scale(self) -> PlantSpec:
        for quantity in ("mass", "inertia", "drag"):
            if (
                getattr(self, quantity) is not None
                and getattr(self, f"{quantity}_scale") is not None
            ):
                raise FieldValueError(
                    (f"{quantity}_scale",),
                    f"give either plant.{quantity} or plant.{quantity}_scale, not both",
                )
        return self

    def apply(self, design: VehicleSpec) -> VehicleSpec:
        """The plant's parameters: the design model with this spec's deviations applied."""
        return design.model_copy(update=self.updates(design))

    def updates(self, design: VehicleSpec) -> dict[str, object]:
        """The fields of ``design`` this spec changes, with their plant values."""
        updates: dict[str, object] = {}
        fields = self.__dict__  # read once per scenario of a batch: no getattr per field
        for quantity, scaled in (("mass", "mass_scale"), ("inertia", "inertia_scale"),
                                 ("drag", "drag_scale")):  # fmt: skip
            absolute, scale = fields[quantity], fields[scaled]
            if absolute is not None:
                updates[quantity] = absolute
            elif scale is not None:
                base = getattr(design, quantity)
                updates[quantity] = (
                    base * scale if quantity == "mass" else tuple(v * scale for v in base)
                )
        for quantity in ("rot_drag", "rotor_inertia"):
            if fields[quantity] is not None:
                updates[quantity] = fields[quantity]
        return updates
