r"""Fractional-order PID baseline, PI^λD^μ (Podlubny), on the PID's cascade.

For each channel i in (z, phi, theta, psi), with e = reference - measured and the measured
error rate :math:`\dot e`,

.. math::

    v_i = K_{p,i} e_i + K_{d,i} D^{\mu_i - 1} \dot e_i
          + \mathrm{clip}\big(K_{i,i}\, I^{\lambda_i} \tilde e_i \,(t_{n-1}),\ \pm I_{max,i}\big),
    \qquad u_1 = \hat m (g + v_z) / (c\phi c\theta), \qquad \tau = \hat I\, v_{\phi,\theta,\psi},

the cascade, gravity/tilt compensation and anti-windup of :mod:`.pid` (no feedforward, no
drag or gyroscopic cancellation), with the integer integral and derivative replaced by
fractional ones of orders :math:`0 < \lambda, \mu \le 1`, realised by the scenario's
``fractional.method`` (two operators, ``n_fractional = 2``):

* **Derivative** :math:`D^\mu e = D^{\mu-1} \dot e`: the operator of order :math:`\mu - 1`
  acts on the measured rate, as FOSMC's :math:`D^\beta \dot e` does. This is the Caputo
  derivative (the RL/GL one of e adds :math:`e(0) t^{-\mu}/\Gamma(1-\mu)`, a kick at t = 0
  from the initial error). For the GL methods it is the discrete :math:`D^\mu e` exactly,
  with :math:`D^1 e` taken as the measured rate, because GL weights compose
  (:math:`w^{(\mu-1)} * w^{(1)} = w^{(\mu)}`). At :math:`\mu = 1` it is :math:`\dot e`
  itself (order 0: the identity, for every method).
* **Integral** :math:`I^\lambda = D^{-\lambda}` of the error, used one sample late: the term
  of sample n is the operator's output of sample n - 1, :math:`\Delta t^\lambda
  \sum_{j \le n-1} w_j^{(-\lambda)} \tilde e_{n-1-j}`. The PID's integral is the same
  strictly causal sum (forward Euler, :math:`\Delta t \sum_{j<n} e_j`), so at
  :math:`\lambda = 1` (weights 1: the rectangle sum) the two agree to round-off; the lag is
  one sample, within the first-order accuracy of the GL operator.
* **Anti-windup**: conditional integration as in the PID. While
  :math:`|K_i I^\lambda| \ge I_{max}` and the error has the integral's sign, the operator is
  fed :math:`\tilde e = 0` instead of e. For :math:`\lambda < 1` the integral then decays
  (a fractional integral forgets), so it stays near the clamp rather than frozen at it.

With :math:`\lambda = \mu = 1` the law is the ``pid`` type's, term by term and in the same
floating-point order, except that the integral is the operator's sum instead of a running sum:
``tests/controllers/test_control_laws.py`` checks the two to round-off.

State: the integral outputs of the previous sample (4). Units: :math:`K_p` [1/s^2],
:math:`K_i` [s^-(2+λ)], :math:`K_d` [s^(μ-2)], so that every term of v is an acceleration
[m/s^2 for z, rad/s^2 for the angles].
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BeforeValidator, Field

from ..foundation.fields import CHANNELS, NonNegativePerChannel, PositivePerChannel, _Channels
from ..foundation.jit import jit
from ..fractional.compiled import step4
from .base import (
    E_DOT,
    Controller,
    ControllerSpecBase,
    E,
    ParamLayout,
    clip,
    label_field,
    sign,
)
from .pid import pid_inputs
from .registry import register


class UnitOrderChannels(_Channels):
    """Fractional orders in (0, 1] for the four channels."""

    z: float = Field(gt=0, le=1, description="altitude channel, 0 < order <= 1")
    roll: float = Field(gt=0, le=1, description="roll channel, 0 < order <= 1")
    pitch: float = Field(gt=0, le=1, description="pitch channel, 0 < order <= 1")
    yaw: float = Field(gt=0, le=1, description="yaw channel, 0 < order <= 1")


def _broadcast(value: Any) -> Any:
    if isinstance(value, int | float) and not isinstance(value, bool):
        return {c: value for c in CHANNELS}
    return value


UnitOrderPerChannel = Annotated[UnitOrderChannels, BeforeValidator(_broadcast)]


class FOPIDSpec(ControllerSpecBase):
    """Fractional-order PID, PI^lambda D^mu, on the PID's cascade with clamping anti-windup."""

    type: Literal["fopid"] = Field(description="controller type")
    name: str = label_field("fopid")
    kp: PositivePerChannel = Field(description="proportional gains per channel [1/s^2], > 0")
    kd: PositivePerChannel = Field(
        description="derivative gains per channel [s^(mu-2)] (1/s at mu = 1), > 0"
    )
    ki: NonNegativePerChannel = Field(
        description="integral gains per channel [s^-(2+lambda)] (1/s^3 at lambda = 1), >= 0"
    )
    i_order: UnitOrderPerChannel = Field(
        description="order lambda of the integral I^lambda per channel [-], in (0, 1]"
    )
    d_order: UnitOrderPerChannel = Field(
        description="order mu of the derivative D^mu per channel [-], in (0, 1]"
    )
    integral_limit: PositivePerChannel = Field(  # type: ignore[assignment]  # a number, broadcast
        1.0, description="clamp of |ki * I^lambda e| per channel [m/s^2 or rad/s^2], > 0"
    )


LAYOUT = ParamLayout(kp=4, kd=4, ki=4, limit=4, i_order=4, d_order=4)
KP, KD, KI, LIMIT = LAYOUT.kp, LAYOUT.kd, LAYOUT.ki, LAYOUT.limit


@jit
def fopid_law(params, state, signals, ops, lane, k, u, diag, work):
    """FOPID for one lane and sample: ops[0] = I^lambda, ops[1] = D^(mu-1); state = the
    integral outputs of the previous sample."""
    integrand, integral = work[0:4], work[4:8]
    rates, derivative, virtual = work[8:12], work[12:16], work[16:20]
    for c in range(4):
        error = signals[E + c]
        rates[c] = signals[E_DOT + c]
        # Conditional integration, the PID's rule on the integral used this sample.
        held = abs(params[KI + c] * state[c]) >= params[LIMIT + c]
        integrand[c] = error if (not held or sign(error) != sign(state[c])) else 0.0
    step4(ops[1], lane, k, rates, derivative)
    step4(ops[0], lane, k, integrand, integral)
    for c in range(4):
        limit = params[LIMIT + c]
        # Same expression shape as pid_law, so that lambda = mu = 1 rounds the same way.
        virtual[c] = (params[KP + c] * signals[E + c] + params[KD + c] * derivative[c]) + clip(
            params[KI + c] * state[c], -limit, limit
        )
        state[c] = integral[c]  # used from the next sample on
    pid_inputs(signals, virtual, u)


@register
class FOPID(Controller):
    """PI^lambda D^mu per channel (:class:`FOPIDSpec`); lambda = mu = 1 is the ``pid`` type."""

    type = "fopid"
    spec = FOPIDSpec
    law = fopid_law
    state_size = 4
    n_fractional = 2
    sweep_names = {
        "kp": "kp",
        "kd": "kd",
        "ki": "ki",
        "integral_limit": "integral_limit",
        "i_order": "i_order",
        "d_order": "d_order",
    }
    preset = "fopid"
    color = "#8C510A"  # brown

    @classmethod
    def params(cls, specs, design, dt):
        return LAYOUT.pack(
            len(specs),
            kp=cls.per_channel(specs, "kp"),
            kd=cls.per_channel(specs, "kd"),
            ki=cls.per_channel(specs, "ki"),
            limit=cls.per_channel(specs, "integral_limit"),
            i_order=cls.per_channel(specs, "i_order"),
            d_order=cls.per_channel(specs, "d_order"),
        )

    @classmethod
    def fractional_orders(cls, params):
        lam = params[:, LAYOUT.i_order : LAYOUT.i_order + 4]
        mu = params[:, LAYOUT.d_order : LAYOUT.d_order + 4]
        return (-lam, mu - 1.0)
