"""Schema of the optional hardware models: rotors (mixer, saturation, lag) and sensors."""

from __future__ import annotations

from typing import Annotated

from pydantic import BeforeValidator, Field

from ..foundation.fields import NonNegative3, StrictModel, Vector3, _broadcast3

#: A signed 3-vector; a scalar means the same value on all three axes (a default too: see
#: :data:`quadsim.foundation.fields.NonNegative3` for its ``type: ignore[assignment]``).
Signed3 = Annotated[Vector3, BeforeValidator(_broadcast3)]


class RotorSpec(StrictModel):
    """Plus-configuration rotors between controller and plant (see :mod:`quadsim.plant.rotors`).

    Needs ``thrust_coeff``, ``torque_coeff`` and ``arm_length`` in the vehicle.
    """

    enabled: bool = Field(False, description="put the rotor model in the loop")
    max_speed: float | None = Field(
        None, gt=0, le=1e5, description="top rotor speed omega_max [rad/s] (none: no upper limit)"
    )
    time_constant: float = Field(
        0.0, ge=0, le=10, description="first-order motor lag tau_m on the rotor speed [s] (0: none)"
    )


class SensorNoiseSpec(StrictModel):
    """Standard deviations of white Gaussian measurement noise, per sample and axis."""

    position: NonNegative3 = Field(  # type: ignore[assignment]  # a number, broadcast
        0.0, description="x, y, z [m], >= 0; scalar = all axes"
    )
    velocity: NonNegative3 = Field(  # type: ignore[assignment]  # a number, broadcast
        0.0, description="vx, vy, vz [m/s], >= 0; scalar = all axes"
    )
    attitude: NonNegative3 = Field(  # type: ignore[assignment]  # a number, broadcast
        0.0, description="roll, pitch, yaw [rad], >= 0; scalar = all axes"
    )
    rates: NonNegative3 = Field(  # type: ignore[assignment]  # a number, broadcast
        0.0, description="p, q, r [rad/s], >= 0; scalar = all axes"
    )


class SensorBiasSpec(StrictModel):
    """Constant measurement biases, per axis."""

    position: Signed3 = Field(  # type: ignore[assignment]  # a number, broadcast
        0.0, description="x, y, z [m]; scalar = all axes"
    )
    velocity: Signed3 = Field(  # type: ignore[assignment]  # a number, broadcast
        0.0, description="vx, vy, vz [m/s]; scalar = all axes"
    )
    attitude: Signed3 = Field(  # type: ignore[assignment]  # a number, broadcast
        0.0, description="roll, pitch, yaw [rad]; scalar = all axes"
    )
    rates: Signed3 = Field(  # type: ignore[assignment]  # a number, broadcast
        0.0, description="p, q, r [rad/s]; scalar = all axes"
    )


class SensorSpec(StrictModel):
    """What the controllers measure: true state + bias + noise, delayed (see quadsim.plant.sensors).

    The noise of a run is the stream "sensors" of the scenario seed, and of nothing else (common
    random numbers, see quadsim.foundation.streams).
    """

    noise_std: SensorNoiseSpec = Field(
        default_factory=SensorNoiseSpec, description="noise standard deviations per group"
    )
    bias: SensorBiasSpec = Field(default_factory=SensorBiasSpec, description="constant biases")
    delay: float = Field(
        0.0, ge=0, le=10, description="measurement delay [s], a whole number of samples dt"
    )
