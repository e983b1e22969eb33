r"""Sliding mode controllers: fractional order (FOSMC, the paper's) and classical (SMC).

For each channel i in (z, phi, theta, psi) with tracking error e (reference - measured):

FOSMC
    :math:`S = D^\beta \dot e + \lambda e`, reaching law
    :math:`\dot S = -\eta S - k\,\mathrm{sw}(S)`, which gives (paper eqs. 27-33, signs restored)

    .. math::

        u_1 &= \frac{\hat m}{c\phi c\theta}\Big[\ddot z_d + \frac{\hat K_t}{\hat m}\dot z + g
              + D^{-\beta}\big(\lambda \dot e_z + \eta S_z + k\,\mathrm{sw}(S_z)\big)\Big] \\
        u_\phi &= \hat I_x \Big[\ddot\phi_d - \hat f_\phi
              + D^{-\beta}\big(\lambda \dot e_\phi + \eta S_\phi + k\,\mathrm{sw}(S_\phi)\big)\Big]

    and likewise for theta and psi. The paper's :math:`\lambda D^{1-\beta} e + \eta D^{-\beta} S
    + k D^{-\beta}\mathrm{sgn} S` is written as one :math:`D^{-\beta}` of the bracket: the
    Grunwald-Letnikov weights compose exactly (:math:`w^{(-\beta)} * w^{(1)} = w^{(1-\beta)}`),
    so each channel needs two online operators instead of four. :math:`D^1 e` is taken as the
    measured :math:`\dot e` (reference derivative minus measured rate), not a difference of
    positions. The attitude channels use :math:`\ddot\phi \approx \dot p` (the paper's
    near-hover simplification).

SMC
    :math:`S = \dot e + \lambda e` and the bracket without the fractional integral; FOSMC at
    beta = 0 reduces to it exactly, which the tests check against this separate law.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from ..foundation.fields import NonNegativePerChannel, OrderPerChannel, PositivePerChannel
from ..foundation.jit import jit
from ..fractional.compiled import step4
from .base import (
    ACC_D,
    COS_TILT,
    DRAG,
    E_DOT,
    GRAVITY,
    INERTIA,
    MASS,
    Controller,
    ControllerSpecBase,
    E,
    ParamLayout,
    Y,
    label_field,
    rotational_drift,
    switch,
)
from .registry import register


class SlidingModeSpecBase(ControllerSpecBase):
    """Fields of every sliding-mode controller: surface slope, reaching and switching gains."""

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


class FOSMCSpec(SlidingModeSpecBase):
    """Fractional-order sliding mode control, S = D^beta e_dot + lambda e (the paper's law)."""

    type: Literal["fosmc"] = Field(description="controller type")
    name: str = label_field("fosmc")
    beta: OrderPerChannel = Field(
        description=(
            "fractional order beta per channel [-], 0 <= beta < 1 (beta = 0 is classical SMC)"
        )
    )


class SMCSpec(SlidingModeSpecBase):
    """Classical (integer-order) sliding mode control, S = e_dot + lambda e."""

    type: Literal["smc"] = Field(description="controller type")
    name: str = label_field("smc")


#: Short sweep names of every sliding-mode type.
SLIDING_SWEEP_NAMES = {
    "lambda": "lambda",
    "lam": "lambda",
    "eta": "eta",
    "k": "k",
    "switching": "switching",
    "boundary_layer": "boundary_layer",
}
SURFACE_DIAGNOSTICS = ("s_z", "s_phi", "s_theta", "s_psi")

LAYOUT = ParamLayout(lam=4, eta=4, k=4, switch=1, boundary=1, beta=4)
LAM, ETA, K, SWITCH, BOUNDARY = LAYOUT.lam, LAYOUT.eta, LAYOUT.k, LAYOUT.switch, LAYOUT.boundary


@jit(inline="always")
def sliding_mode_inputs(signals, correction, u):
    """Thrust and torques of the sliding-mode laws from the correction of each channel."""
    u[0] = (
        signals[MASS] * (signals[ACC_D] + signals[GRAVITY] + correction[0])
        + signals[DRAG + 2] * signals[Y + 5]
    ) / signals[COS_TILT]
    ix, iy, iz = signals[INERTIA], signals[INERTIA + 1], signals[INERTIA + 2]
    u[1] = ix * (signals[ACC_D + 1] - rotational_drift(signals, ix, iy, iz, 0) + correction[1])
    u[2] = iy * (signals[ACC_D + 2] - rotational_drift(signals, ix, iy, iz, 1) + correction[2])
    u[3] = iz * (signals[ACC_D + 3] - rotational_drift(signals, ix, iy, iz, 2) + correction[3])


@jit(inline="always")
def fractional_surface(params, lam, signals, derivative, lane, k, rates, out):
    """The FOSMC surface S = D^beta e_dot + lambda e of the four channels, into ``out``.

    ``lam`` is the offset of lambda in the law's parameter row; ``derivative`` the operator of
    order beta; ``rates`` four floats of scratch.
    """
    for c in range(4):
        rates[c] = signals[E_DOT + c]
    step4(derivative, lane, k, rates, out)
    for c in range(4):
        out[c] = out[c] + params[lam + c] * signals[E + c]


@jit
def smc_law(params, state, signals, ops, lane, k, u, diag, work):
    """Classical SMC for one lane and sample; diag = the sliding variables S."""
    correction = work[0:4]
    for c in range(4):
        surface = signals[E_DOT + c] + params[LAM + c] * signals[E + c]
        diag[c] = surface
        correction[c] = (
            params[LAM + c] * signals[E_DOT + c] + params[ETA + c] * surface
            + params[K + c] * switch(params[SWITCH], surface, params[BOUNDARY])
        )  # fmt: skip
    sliding_mode_inputs(signals, correction, u)


@jit
def fosmc_law(params, state, signals, ops, lane, k, u, diag, work):
    """FOSMC for one lane and sample: ops[0] = D^beta, ops[1] = D^-beta; diag = S."""
    rates, surfaces = work[0:4], work[4:8]
    bracket, correction = work[8:12], work[12:16]
    fractional_surface(params, LAM, signals, ops[0], lane, k, rates, surfaces)
    for c in range(4):
        surface = surfaces[c]
        diag[c] = surface
        bracket[c] = (
            params[LAM + c] * signals[E_DOT + c] + params[ETA + c] * surface
            + params[K + c] * switch(params[SWITCH], surface, params[BOUNDARY])
        )  # fmt: skip
    step4(ops[1], lane, k, bracket, correction)
    sliding_mode_inputs(signals, correction, u)


def sliding_mode_params(cls: type[Controller], specs: list, beta: bool) -> np.ndarray:
    """The parameter row shared by the sliding-mode laws (beta 0 where there is none)."""
    return LAYOUT.pack(
        len(specs),
        lam=cls.per_channel(specs, "lam"),
        eta=cls.per_channel(specs, "eta"),
        k=cls.per_channel(specs, "k"),
        switch=cls.switch_codes(specs),
        boundary=[s.boundary_layer for s in specs],
        beta=cls.per_channel(specs, "beta") if beta else 0.0,
    )


@register
class SlidingMode(Controller):
    """Classical integer-order SMC: S = e_dot + lambda e."""

    type = "smc"
    spec = SMCSpec
    law = smc_law
    diagnostics = SURFACE_DIAGNOSTICS
    sweep_names = SLIDING_SWEEP_NAMES
    preset = "smc_classical"
    color = "#CC79A7"  # reddish purple

    @classmethod
    def params(cls, specs, design, dt):
        return sliding_mode_params(cls, specs, beta=False)


@register
class FractionalSlidingMode(Controller):
    """FOSMC with per-lane, per-channel fractional order beta (0 <= beta < 1)."""

    type = "fosmc"
    spec = FOSMCSpec
    law = fosmc_law
    n_fractional = 2
    diagnostics = SURFACE_DIAGNOSTICS
    sweep_names = {**SLIDING_SWEEP_NAMES, "beta": "beta"}
    preset = "fosmc_paper"
    color = "#D55E00"  # vermillion

    @classmethod
    def params(cls, specs, design, dt):
        return sliding_mode_params(cls, specs, beta=True)

    @classmethod
    def fractional_orders(cls, params):
        beta = params[:, LAYOUT.beta : LAYOUT.beta + 4]
        return (beta, -beta)
