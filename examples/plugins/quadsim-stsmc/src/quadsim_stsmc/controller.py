r"""Super-twisting sliding mode control (Levant's second-order SMC) as a quadsim controller.

The law
-------
For each channel c in (z, phi, theta, psi), with the tracking error e = reference - measured
(quadsim's convention) and the sliding variable of classical SMC,

.. math::

    S = \dot e + \lambda e,

the super-twisting algorithm (Levant 1993; in the form of Moreno & Osorio 2012) is

.. math::

    v = -k_1 |S|^{1/2} \operatorname{sgn} S + z, \qquad \dot z = -k_2 \operatorname{sgn} S .

It is applied, like quadsim's SMC, as a correction to the desired acceleration through the
design model (hats): the channel acceleration is commanded to :math:`\ddot x_d + \lambda \dot e
- v`, i.e.

.. math::

    u_1 &= \frac{\hat m \big(\ddot z_d + g + \lambda \dot e_z - v_z\big) + \hat K_{t,z} \dot z}
                {c\phi\, c\theta}, \\
    u_\phi &= \hat I_x \big(\ddot\phi_d - \hat f_\phi(\omega) + \lambda \dot e_\phi - v_\phi\big)

and likewise for theta and psi (the near-hover simplification :math:`\ddot\phi \approx \dot p`
of quadsim's sliding-mode laws). On the design model this gives :math:`\dot S = v + \rho`,
where :math:`\rho` collects every model error (mass and inertia mismatch, unmodelled forces,
wind, the near-hover simplification): the closed loop is the super-twisting system with a
matched perturbation. If :math:`|\dot\rho| \le L`, gains with :math:`k_2 > L` and :math:`k_1`
large enough bring S and :math:`\dot S` to zero in finite time (Levant 1993, Moreno & Osorio
2012 give sufficient conditions); then e decays as :math:`e^{-\lambda t}`. A constant
perturbation is absorbed by the integral term, :math:`z \to -\rho`, so unlike first-order SMC
with a boundary layer it leaves no steady-state error, and unlike SMC with sgn the applied
input is continuous (the discontinuity sits in :math:`\dot z`).

Default gains
-------------
:math:`k_1 = 1.5 \sqrt L`, :math:`k_2 = 1.1 L`, the choice Levant (1998) recommends for the
super-twisting differentiator (the same algorithm, with :math:`|\dot\rho| \le L`), for
lambda = 5 1/s (as quadsim's FOSMC and SMC presets, so the surfaces compare) and

- L = 60 m/s^3 on the altitude channel: the peak jerk :math:`60\,\Delta/T^3` of the 1 m,
  T = 1 s minimum-jerk step of quadsim's hover scenarios. With a design mass of half the
  plant's (the paper's case) the step's perturbation rate is about
  :math:`(1 - \hat m/m)\,\dddot z_d \le 30` m/s^3 while the control gain :math:`\hat m/m`
  halves too: L = 60 is that bound with a factor 2 for the halved gain. In
  ``examples/plugins/stsmc_hover.yaml`` the integral term's rate, averaged over 21 ms, peaks
  at 60 m/s^3, below k2 = 66.
- L = 20 rad/s^3 on the attitude channels, a choice rather than a bound: their design model
  is exact up to the near-hover simplification and the coupling terms. In the same scenario
  the pitch channel leaves the sliding set briefly when the position loop's tilt command
  saturates during the x step (:math:`|S_\theta| \le 0.07` rad/s) and returns.

The price of large gains is sample-rate chattering: in discrete time z steps by
:math:`\pm k_2 \Delta t` every sample, so the thrust alternates by about
:math:`\hat m k_2 \Delta t` = 0.13 N at 1 ms. On ``stsmc_hover.yaml``, L_z = 5, 10, 20, 60
give z RMSE 0.18, 0.064, 0.016, 0.0019 m and u1 total variation 16, 26, 46, 120 N/s (FOSMC:
0.086 m, 12 N/s), every one with a steady-state error below 3e-7 m; lower L trades the
tracking of the step for a smoother thrust.

Discretisation
--------------
quadsim runs the law once per control sample :math:`t_k = k\,\Delta t`: :math:`v_k` uses
:math:`z_k`, and :math:`z` is then advanced by one explicit Euler step at the sample rate,
:math:`z_{k+1} = z_k - \Delta t\, k_2 \operatorname{sgn} S_k`, with :math:`z_0 = 0` (the
rectangle rule of FBL's integral). With sampled measurements the algorithm keeps
:math:`|S| = O(\Delta t^2)` and :math:`|\dot S| = O(\Delta t)` (Levant 1993), so no boundary
layer is needed.

The integral state z (four floats per lane) is the controller's explicit state; the law
records S and z per sample as the diagnostics ``s_<channel>`` and ``integral_<channel>``.

References
----------
A. Levant, "Sliding order and sliding accuracy in sliding mode control", *International
Journal of Control* 58(6), 1247-1263, 1993.

A. Levant, "Robust exact differentiation via sliding mode technique", *Automatica* 34(3),
379-384, 1998.

J. A. Moreno and M. Osorio, "Strict Lyapunov functions for the super-twisting algorithm",
*IEEE Transactions on Automatic Control* 57(4), 1035-1040, 2012.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field

from quadsim.controllers import Controller, ControllerSpecBase, ParamLayout
from quadsim.controllers.base import (
    ACC_D,
    COS_TILT,
    DRAG,
    DT,
    E_DOT,
    GRAVITY,
    INERTIA,
    MASS,
    E,
    Y,
    label_field,
    rotational_drift,
    sign,
)
from quadsim.jit import jit
from quadsim.model import VehicleParams
from quadsim.schema.common import PositivePerChannel

__all__ = [
    "DEFAULT_K1",
    "DEFAULT_K2",
    "DEFAULT_L",
    "LAYOUT",
    "STSMCSpec",
    "SuperTwisting",
    "stsmc_law",
]

#: Bound L of |d rho / dt| behind the default gains, per channel (z [m/s^3], angles
#: [rad/s^3]); see the module docstring.
DEFAULT_L = {"z": 60.0, "roll": 20.0, "pitch": 20.0, "yaw": 20.0}
#: Levant's choice k1 = 1.5 sqrt(L), k2 = 1.1 L, rounded to three significant digits so the
#: YAML that a run saves reads as plainly as the defaults here.
DEFAULT_K1 = {c: float(f"{1.5 * math.sqrt(value):.3g}") for c, value in DEFAULT_L.items()}
DEFAULT_K2 = {c: float(f"{1.1 * value:.3g}") for c, value in DEFAULT_L.items()}


class STSMCSpec(ControllerSpecBase):
    """Super-twisting sliding mode control: S = e_dot + lambda e, v = -k1 |S|^1/2 sgn S + z."""

    type: Literal["stsmc"] = Field(description="controller type")
    name: str = label_field("stsmc")
    lam: PositivePerChannel = Field(
        5.0,
        alias="lambda",
        description="sliding surface slope lambda per channel [1/s], > 0",
    )
    k1: PositivePerChannel = Field(
        DEFAULT_K1,
        description=(
            "proportional super-twisting gain k1 per channel [m^1/2 s^-3/2 for z, "
            "rad^1/2 s^-3/2 for angles], > 0 (default 1.5 sqrt(L))"
        ),
    )
    k2: PositivePerChannel = Field(
        DEFAULT_K2,
        description=(
            "integral super-twisting gain k2 per channel [m/s^3 for z, rad/s^3 for angles], > 0 "
            "(default 1.1 L); must exceed the bound L of the perturbation's rate"
        ),
    )


#: The law's parameter row: lambda, k1, k2 of the four channels.
LAYOUT = ParamLayout(lam=4, k1=4, k2=4)
LAM, K1, K2 = LAYOUT.lam, LAYOUT.k1, LAYOUT.k2


@jit
def stsmc_law(params, state, signals, ops, lane, k, u, diag, work):
    """Super-twisting SMC for one lane and sample (see the module docstring).

    state = the integral terms z of the four channels; diag = S (4), then z (4) as used at
    this sample (before its Euler step).
    """
    correction = work[0:4]  # the acceleration added to the reference's, per channel
    for c in range(4):
        surface = signals[E_DOT + c] + params[LAM + c] * signals[E + c]
        integral = state[c]
        direction = sign(surface)
        v = -params[K1 + c] * math.sqrt(abs(surface)) * direction + integral
        correction[c] = params[LAM + c] * signals[E_DOT + c] - v
        # Explicit Euler at the sample rate, after use: z_{k+1} = z_k - dt k2 sgn S_k.
        state[c] = integral - signals[DT] * params[K2 + c] * direction
        diag[c] = surface
        diag[4 + c] = integral
    # Inversion through the design model: thrust along the tilted body axis, torques from
    # the desired angular accelerations minus the design model's drift.
    u[0] = (
        signals[MASS] * (signals[ACC_D] + signals[GRAVITY] + correction[0])
        + signals[DRAG + 2] * signals[Y + 5]
    ) / signals[COS_TILT]
    ix, iy, iz = signals[INERTIA], signals[INERTIA + 1], signals[INERTIA + 2]
    u[1] = ix * (signals[ACC_D + 1] - rotational_drift(signals, ix, iy, iz, 0) + correction[1])
    u[2] = iy * (signals[ACC_D + 2] - rotational_drift(signals, ix, iy, iz, 1) + correction[2])
    u[3] = iz * (signals[ACC_D + 3] - rotational_drift(signals, ix, iy, iz, 2) + correction[3])


class SuperTwisting(Controller):
    """Super-twisting sliding mode control (Levant's second-order SMC), type ``stsmc``."""

    type = "stsmc"
    spec = STSMCSpec
    law = stsmc_law
    state_size = 4
    diagnostics = (
        "s_z", "s_phi", "s_theta", "s_psi",
        "integral_z", "integral_phi", "integral_theta", "integral_psi",
    )  # fmt: skip
    # lambda means the surface slope for every sliding-mode type: one sweep reaches them all.
    sweep_names = {"lambda": "lambda", "lam": "lambda", "k1": "k1", "k2": "k2"}
    # The spec's defaults are the justified gains; no preset file is needed.
    preset = None
    layout = LAYOUT

    @classmethod
    def params(cls, specs: list, design: VehicleParams, dt: float) -> np.ndarray:
        """Rows (L, 12): lambda [1/s], k1, k2 of the four channels, from the specs."""
        return LAYOUT.pack(
            len(specs),
            lam=cls.per_channel(specs, "lam"),
            k1=cls.per_channel(specs, "k1"),
            k2=cls.per_channel(specs, "k2"),
        )
