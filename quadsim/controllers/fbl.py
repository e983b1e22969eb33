r"""Feedback linearization (FBL), the paper's baseline.

Altitude: :math:`v_z = \ddot z_d + K_d \dot e_z + K_p e_z + K_i \int e_z`, inverted through the
design model, :math:`u_1 = \hat m (v_z + g + (\hat K_t/\hat m)\dot z) / (c\phi c\theta)`.

Attitude: with :math:`\eta = (\phi,\theta,\psi)`, :math:`\dot\eta = W\omega` and
:math:`\ddot\eta = W\dot\omega + \dot W\omega`, choose
:math:`v_\eta = \ddot\eta_d + K_d\dot e_\eta + K_p e_\eta (+ K_i\int e_\eta)` and solve
:math:`\tau = \hat I\,(W^{-1}(v_\eta - \dot W\omega) - \hat f(\omega))`: the paper's
:math:`U = (F h)^{-1}(-F f + \ddot Y_d - \lambda_d \dot e - \lambda_p e)` without its garbled
matrices. With a PD law (:math:`K_i = 0`) and a plant mass m against a design mass
:math:`\hat m`, the altitude settles with the error :math:`g (m/\hat m - 1)/K_p`.

State: the integral of the four channel errors (rectangle rule, updated after use).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ..foundation.fields import NonNegativePerChannel, PositivePerChannel
from ..foundation.jit import jit
from .base import (
    ACC_D,
    COS_PHI,
    COS_THETA,
    COS_TILT,
    DRAG,
    DT,
    E_DOT,
    ETA_DOT,
    GRAVITY,
    INERTIA,
    MASS,
    SIN_PHI,
    SIN_THETA,
    Controller,
    ControllerSpecBase,
    E,
    ParamLayout,
    Y,
    label_field,
    rotational_drift,
)
from .registry import register


class FBLSpec(ControllerSpecBase):
    """Feedback linearization with PD(+I) virtual inputs (the paper's baseline)."""

    type: Literal["fbl"] = Field(description="controller type")
    name: str = label_field("fbl")
    kp: PositivePerChannel = Field(
        description="proportional gains Kp per channel (z, roll, pitch, yaw) [1/s^2], > 0"
    )
    kd: PositivePerChannel = Field(description="derivative gains Kd per channel [1/s], > 0")
    ki: NonNegativePerChannel = Field(  # type: ignore[assignment]  # a number, broadcast
        0.0, description="integral gains Ki per channel [1/s^3], >= 0 (paper: 0)"
    )


LAYOUT = ParamLayout(kp=4, kd=4, ki=4)
KP, KD, KI = LAYOUT.kp, LAYOUT.kd, LAYOUT.ki


@jit
def fbl_law(params, state, signals, ops, lane, k, u, diag, work):
    """FBL for one lane and sample (see the module docstring); state = error integrals."""
    virtual0 = virtual1 = virtual2 = virtual3 = 0.0
    for c in range(4):
        v = (
            signals[ACC_D + c] + params[KD + c] * signals[E_DOT + c]
            + params[KP + c] * signals[E + c] + params[KI + c] * state[c]
        )  # fmt: skip
        state[c] += signals[E + c] * signals[DT]
        if c == 0:
            virtual0 = v
        elif c == 1:
            virtual1 = v
        elif c == 2:
            virtual2 = v
        else:
            virtual3 = v
    u[0] = (
        signals[MASS] * (virtual0 + signals[GRAVITY]) + signals[DRAG + 2] * signals[Y + 5]
    ) / signals[COS_TILT]
    q, r = signals[Y + 10], signals[Y + 11]
    s_phi, c_phi = signals[SIN_PHI], signals[COS_PHI]
    s_theta, c_theta = signals[SIN_THETA], signals[COS_THETA]
    phi_dot, theta_dot = signals[ETA_DOT], signals[ETA_DOT + 1]
    a = q * c_phi - r * s_phi
    b = q * s_phi + r * c_phi
    c2 = c_theta**2
    # W_dot(eta, eta_dot) omega: the part of eta_ddot that does not depend on omega_dot.
    wdot_omega_0 = a * phi_dot * s_theta / c_theta + b * theta_dot / c2
    wdot_omega_1 = -b * phi_dot
    wdot_omega_2 = a * phi_dot / c_theta + b * s_theta * theta_dot / c2
    v0 = virtual1 - wdot_omega_0
    v1 = virtual2 - wdot_omega_1
    v2 = virtual3 - wdot_omega_2
    # omega_dot = W^{-1} v
    od0 = v0 - s_theta * v2
    od1 = c_phi * v1 + s_phi * c_theta * v2
    od2 = -s_phi * v1 + c_phi * c_theta * v2
    ix, iy, iz = signals[INERTIA], signals[INERTIA + 1], signals[INERTIA + 2]
    u[1] = ix * (od0 - rotational_drift(signals, ix, iy, iz, 0))
    u[2] = iy * (od1 - rotational_drift(signals, ix, iy, iz, 1))
    u[3] = iz * (od2 - rotational_drift(signals, ix, iy, iz, 2))


@register
class FeedbackLinearization(Controller):
    type = "fbl"
    spec = FBLSpec
    law = fbl_law
    state_size = 4
    sweep_names = {"kp": "kp", "kd": "kd", "ki": "ki"}
    preset = "fbl_paper"
    color = "#0072B2"  # blue

    @classmethod
    def params(cls, specs, design, dt):
        kp, kd, ki = (cls.per_channel(specs, f) for f in ("kp", "kd", "ki"))
        return LAYOUT.pack(len(specs), kp=kp, kd=kd, ki=ki)
