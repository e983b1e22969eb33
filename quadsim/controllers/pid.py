r"""Cascaded PID baseline with gravity/tilt compensation and clamping anti-windup.

For each channel i in (z, phi, theta, psi), with e = reference - measured,

.. math::

    v_i = K_{p,i} e_i + K_{d,i} \dot e_i + \mathrm{clip}(K_{i,i} \textstyle\int e_i\,dt,
          \pm I_{max,i}),
    \qquad u_1 = \hat m (g + v_z) / (c\phi c\theta), \qquad \tau = \hat I\, v_{\phi,\theta,\psi}.

Unlike FBL there is no reference-acceleration feedforward, no drag or gyroscopic cancellation:
only the hover thrust :math:`\hat m g` and the tilt factor are model-based, as in most flight
stacks. Anti-windup by clamping: the integral state stops growing once
:math:`|K_i \int e|` reaches :math:`I_{max}` (conditional integration), so a long saturation or a
large initial error does not leave a wound-up integrator behind.

State: the integral of the four channel errors.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ..foundation.fields import NonNegativePerChannel, PositivePerChannel
from ..foundation.jit import jit
from .base import (
    COS_TILT,
    DT,
    E_DOT,
    GRAVITY,
    INERTIA,
    MASS,
    Controller,
    ControllerSpecBase,
    E,
    ParamLayout,
    clip,
    label_field,
    sign,
)
from .registry import register


class PIDSpec(ControllerSpecBase):
    """Cascaded PID with gravity and tilt compensation and clamping anti-windup."""

    type: Literal["pid"] = Field(description="controller type")
    name: str = label_field("pid")
    kp: PositivePerChannel = Field(description="proportional gains per channel [1/s^2], > 0")
    kd: PositivePerChannel = Field(description="derivative gains per channel [1/s], > 0")
    ki: NonNegativePerChannel = Field(description="integral gains per channel [1/s^3], >= 0")
    integral_limit: PositivePerChannel = Field(  # type: ignore[assignment]  # a number, broadcast
        1.0, description="clamp of |ki * integral| per channel [m/s^2 or rad/s^2], > 0"
    )


LAYOUT = ParamLayout(kp=4, kd=4, ki=4, limit=4)
KP, KD, KI, LIMIT = LAYOUT.kp, LAYOUT.kd, LAYOUT.ki, LAYOUT.limit


@jit(inline="always")
def pid_inputs(signals, virtual, u):
    """Thrust and torques of the PID-type laws from the virtual accelerations (4): hover
    thrust and tilt compensation through the design mass, torques through its inertia."""
    u[0] = signals[MASS] * (signals[GRAVITY] + virtual[0]) / signals[COS_TILT]
    u[1] = signals[INERTIA] * virtual[1]
    u[2] = signals[INERTIA + 1] * virtual[2]
    u[3] = signals[INERTIA + 2] * virtual[3]


@jit
def pid_law(params, state, signals, ops, lane, k, u, diag, work):
    """PID for one lane and sample; state = error integrals."""
    virtual = work[0:4]
    for c in range(4):
        error = signals[E + c]
        scaled = params[KI + c] * state[c]
        limit = params[LIMIT + c]
        virtual[c] = (params[KP + c] * error + params[KD + c] * signals[E_DOT + c]) + clip(
            scaled, -limit, limit
        )
        # Conditional integration: integrate only while the clamp is not active, or when the
        # error drives the integral back towards the inside.
        if not abs(scaled) >= limit or sign(error) != sign(state[c]):
            state[c] += error * signals[DT]
    pid_inputs(signals, virtual, u)


@register
class PID(Controller):
    type = "pid"
    spec = PIDSpec
    law = pid_law
    state_size = 4
    sweep_names = {"kp": "kp", "kd": "kd", "ki": "ki", "integral_limit": "integral_limit"}
    preset = "pid"
    color = "#E69F00"  # orange

    @classmethod
    def params(cls, specs, design, dt):
        return LAYOUT.pack(
            len(specs),
            kp=cls.per_channel(specs, "kp"),
            kd=cls.per_channel(specs, "kd"),
            ki=cls.per_channel(specs, "ki"),
            limit=cls.per_channel(specs, "integral_limit"),
        )
