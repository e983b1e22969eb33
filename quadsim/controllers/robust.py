r"""FOSMC with a switching gain from declared uncertainty bounds, and with an adapted gain.

Robust FOSMC (the paper's sec. 4)
---------------------------------
Write each channel as :math:`\ddot x = f + b\,u` with an estimate :math:`\hat f`,
:math:`|f - \hat f| \le \bar F` and :math:`b \in [b_{min}, b_{max}]`. With the geometric mean
:math:`\hat b = \sqrt{b_{min} b_{max}}` and the gain margin :math:`\zeta = \sqrt{b_{max}/b_{min}}`
(so :math:`\zeta^{-1} \le b/\hat b \le \zeta`),

.. math::

    u = \hat b^{-1}\big[\hat u_{eq} + D^{-\beta}(\eta S + k\,\mathrm{sw}(S))\big], \qquad
    \hat u_{eq} = \ddot x_d - \hat f + D^{-\beta}(\lambda \dot e), \qquad
    k = \zeta(\bar F + \eta_0) + (\zeta - 1)|\hat u_{eq}|,

the bound of Slotine & Li, *Applied Nonlinear Control* (1991) sec. 7.2, evaluated every sample.
For :math:`\beta = 0` it guarantees :math:`S\dot S \le -\eta_0 |S|` for every plant inside the
bounds; for :math:`\beta > 0` the switching term passes through :math:`D^{-\beta}` and the bound
is the paper's transfer of that argument, not a proof.

Per channel: altitude :math:`b_z = c\phi c\theta / m`, so for :math:`m \in [m_{min}, m_{max}]`
the controller uses :math:`\hat m = \sqrt{m_{min} m_{max}}` and
:math:`\zeta_z = \sqrt{m_{max}/m_{min}}`; attitude :math:`b = 1/I`, with
:math:`I \in [s_{min}, s_{max}] I_{design}`. :math:`\bar F` covers the unmodelled force
(:math:`\bar F_{force}/m_{min}`), the drag spread :math:`\max|K_t/m - \hat K_t/\hat m|\,|\dot z|`,
the unmodelled torque (:math:`\bar M / I_{min}`) and the rotational-drag spread. Not covered:
the near-hover approximation :math:`\ddot\phi \approx \dot p` and rotor gyroscopic torques.

Adaptive FOSMC
--------------
The switching gain of each channel follows :math:`\dot k = \gamma |S|` while
:math:`|S| > \varepsilon` (dead zone) and is projected onto :math:`[0, k_{max}]`: the law of
Huang, Kuo & Chang, *IEEE Trans. SMC-B* 38(2), 2008 (Lyapunov function
:math:`V = S^2/2 + (k - k^*)^2/(2\gamma)` gives :math:`\dot V \le 0` for any gain
:math:`k^*` that dominates the uncertainty, with no bound needed in advance). The dead zone
stops the drift of k that chattering causes in discrete time, and the projection keeps k
bounded (Plestan et al., *Int. J. Control* 83(9), 2010, discuss both). As for the robust law,
the guarantee is for the integer-order surface; with :math:`\beta > 0` it is the same law
applied to the fractional surface.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from ..foundation.fields import (
    NonNegativePerChannel,
    OrderPerChannel,
    PositivePerChannel,
    StrictModel,
)
from ..foundation.jit import jit
from ..fractional.compiled import step4
from .base import (
    ACC_D,
    COS_TILT,
    DRAG,
    DT,
    E_DOT,
    GRAVITY,
    ROT_DRAG,
    Controller,
    ParamLayout,
    Y,
    clip,
    label_field,
    rotational_drift,
    switch,
)
from .registry import register
from .sliding_mode import (
    SLIDING_SWEEP_NAMES,
    SURFACE_DIAGNOSTICS,
    SlidingModeSpecBase,
    fractional_surface,
    sliding_mode_inputs,
)

CHANNEL_SUFFIX = ("z", "phi", "theta", "psi")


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


class RobustFOSMCSpec(SlidingModeSpecBase):
    """FOSMC whose switching gain k is derived every sample from declared uncertainty bounds.

    k >= zeta (F_bar + eta0) + (zeta - 1) |u_eq| with b_hat = sqrt(b_min b_max),
    zeta = sqrt(b_max / b_min) (Slotine & Li 1991, sec. 7.2; the paper's eq. 68).
    """

    type: Literal["robust_fosmc"] = Field(description="controller type")
    name: str = label_field("robust_fosmc")
    beta: OrderPerChannel = Field(
        description="fractional order beta per channel [-], 0 <= beta < 1"
    )
    k: NonNegativePerChannel = Field(  # type: ignore[assignment]  # a number, broadcast
        0.0,
        description=(
            "unused [m/s^2 for z, rad/s^2 for angles]: k is derived from the bounds (kept for a "
            "uniform schema)"
        ),
    )
    eta0: NonNegativePerChannel = Field(
        description="reaching margin eta0 per channel [m/s^2 for z, rad/s^2 for angles], >= 0"
    )
    bounds: UncertaintyBoundsSpec = Field(description="declared plant uncertainty")


class AdaptiveFOSMCSpec(SlidingModeSpecBase):
    """FOSMC with a switching gain adapted online, k_dot = gamma |S| outside a dead zone."""

    type: Literal["adaptive_fosmc"] = Field(description="controller type")
    name: str = label_field("adaptive_fosmc")
    beta: OrderPerChannel = Field(
        description="fractional order beta per channel [-], 0 <= beta < 1"
    )
    k: NonNegativePerChannel = Field(
        description=(
            "initial switching gain k(0) per channel [m/s^2 for z, rad/s^2 for angles, times "
            "s^-beta], >= 0"
        )
    )
    gamma: NonNegativePerChannel = Field(
        description="adaptation rate gamma per channel [gain units per (S units s)], >= 0"
    )
    dead_zone: NonNegativePerChannel = Field(  # type: ignore[assignment]  # a number, broadcast
        0.01, description="no adaptation while |S| <= this [units of S], >= 0"
    )
    k_max: PositivePerChannel = Field(  # type: ignore[assignment]  # a number, broadcast
        50.0,
        description="upper bound of the adapted gain (projection) per channel [units of k], > 0",
    )


# -- robust FOSMC -------------------------------------------------------------------------------

ROBUST = ParamLayout(
    lam=4, eta=4, switch=1, boundary=1, beta=4, eta0=4, zeta=4, mass_hat=1, inertia_hat=3,
    drag_spread=1, rot_drag_spread=3, force_term=1, torque_term=3,
)  # fmt: skip
R_LAM, R_ETA, R_SWITCH, R_BOUNDARY = ROBUST.lam, ROBUST.eta, ROBUST.switch, ROBUST.boundary
R_ETA0, R_ZETA, R_MASS, R_INERTIA = ROBUST.eta0, ROBUST.zeta, ROBUST.mass_hat, ROBUST.inertia_hat
R_DRAG_SPREAD, R_ROT_DRAG_SPREAD = ROBUST.drag_spread, ROBUST.rot_drag_spread
R_FORCE, R_TORQUE = ROBUST.force_term, ROBUST.torque_term


@jit
def robust_fosmc_law(params, state, signals, ops, lane, k, u, diag, work):
    """Robust FOSMC for one lane and sample.

    ops[0] = D^beta (surface), ops[1] = D^-beta (reaching), ops[2] = D^-beta (equivalent
    control); diag = S (4), the gain k (4) and u_eq (4).
    """
    rates, surfaces = work[0:4], work[4:8]
    lam_rates, equivalent = work[8:12], work[12:16]
    reaching, correction = work[16:20], work[20:24]
    fractional_surface(params, R_LAM, signals, ops[0], lane, k, rates, surfaces)
    for c in range(4):
        lam_rates[c] = params[R_LAM + c] * signals[E_DOT + c]
    step4(ops[2], lane, k, lam_rates, equivalent)
    m_hat = params[R_MASS]
    ix, iy, iz = params[R_INERTIA], params[R_INERTIA + 1], params[R_INERTIA + 2]
    equivalent[0] += signals[ACC_D] + signals[GRAVITY] + signals[DRAG + 2] / m_hat * signals[Y + 5]
    for axis in range(3):
        equivalent[1 + axis] += signals[ACC_D + 1 + axis] - rotational_drift(
            signals, ix, iy, iz, axis
        )
    for c in range(4):
        surface = surfaces[c]
        if c == 0:
            bound = params[R_FORCE] + params[R_DRAG_SPREAD] * abs(signals[Y + 5])
        else:
            bound = params[R_TORQUE + c - 1] + params[R_ROT_DRAG_SPREAD + c - 1] * signals[
                ROT_DRAG + c - 1
            ] * abs(signals[Y + 8 + c])
        zeta = params[R_ZETA + c]
        gain = zeta * (bound + params[R_ETA0 + c]) + (zeta - 1) * abs(equivalent[c])
        reaching[c] = params[R_ETA + c] * surface + gain * switch(
            params[R_SWITCH], surface, params[R_BOUNDARY]
        )
        diag[c] = surface
        diag[4 + c] = gain
        diag[8 + c] = equivalent[c]
    step4(ops[1], lane, k, reaching, correction)
    u[0] = m_hat * (equivalent[0] + correction[0]) / signals[COS_TILT]
    u[1] = ix * (equivalent[1] + correction[1])
    u[2] = iy * (equivalent[2] + correction[2])
    u[3] = iz * (equivalent[3] + correction[3])


@register
class RobustFractionalSlidingMode(Controller):
    """FOSMC with k derived per sample from the declared bounds (:class:`RobustFOSMCSpec`)."""

    type = "robust_fosmc"
    spec = RobustFOSMCSpec
    law = robust_fosmc_law
    n_fractional = 3
    diagnostics = (
        SURFACE_DIAGNOSTICS
        + tuple(f"k_{c}" for c in CHANNEL_SUFFIX)
        + tuple(f"ueq_{c}" for c in CHANNEL_SUFFIX)
    )
    sweep_names = {
        **{n: f for n, f in SLIDING_SWEEP_NAMES.items() if f != "k"},
        "beta": "beta",
        "eta0": "eta0",
    }
    preset = "robust_fosmc"
    color = "#009E73"  # bluish green

    @classmethod
    def params(cls, specs, design, dt):
        bounds = [s.bounds for s in specs]
        m_lo, m_hi = (np.array([b.mass[i] for b in bounds]) for i in (0, 1))
        s_lo, s_hi = (np.array([b.inertia_scale[i] for b in bounds]) for i in (0, 1))
        mass_hat = np.sqrt(m_lo * m_hi)
        inertia_factor = np.sqrt(s_lo * s_hi)
        inertia_min = design.inertia * s_lo[:, None]
        kt_hat = design.drag[:, 2]
        kt_lo = np.array([b.drag[0] if b.drag else k for b, k in zip(bounds, kt_hat, strict=True)])
        kt_hi = np.array([b.drag[1] if b.drag else k for b, k in zip(bounds, kt_hat, strict=True)])
        corners = [kt / m for kt in (kt_lo, kt_hi) for m in (m_lo, m_hi)]
        # |Kr w / I - Kr w / I_hat| <= |Kr w| / I_design * max |1/s - 1/sqrt(s_lo s_hi)|.
        rot_drag_spread = (
            np.maximum(
                np.abs(1 / s_lo - 1 / inertia_factor), np.abs(1 / s_hi - 1 / inertia_factor)
            )[:, None]
            / design.inertia
        )
        return ROBUST.pack(
            len(specs),
            lam=cls.per_channel(specs, "lam"),
            eta=cls.per_channel(specs, "eta"),
            switch=cls.switch_codes(specs),
            boundary=[s.boundary_layer for s in specs],
            beta=cls.per_channel(specs, "beta"),
            eta0=cls.per_channel(specs, "eta0"),
            zeta=np.column_stack([np.sqrt(m_hi / m_lo), *[np.sqrt(s_hi / s_lo)] * 3]),
            mass_hat=mass_hat,
            inertia_hat=design.inertia * inertia_factor[:, None],
            drag_spread=np.max([np.abs(c - kt_hat / mass_hat) for c in corners], axis=0),
            rot_drag_spread=rot_drag_spread,
            force_term=np.array([b.force for b in bounds]) / m_lo,
            torque_term=np.array([b.torque for b in bounds])[:, None] / inertia_min,
        )

    @classmethod
    def fractional_orders(cls, params):
        beta = params[:, ROBUST.beta : ROBUST.beta + 4]
        return (beta, -beta, -beta)


# -- adaptive FOSMC -----------------------------------------------------------------------------

ADAPTIVE = ParamLayout(
    lam=4, eta=4, k=4, switch=1, boundary=1, beta=4, gamma=4, dead_zone=4, k_max=4
)
A_LAM, A_ETA, A_K, A_SWITCH, A_BOUNDARY = (
    ADAPTIVE.lam, ADAPTIVE.eta, ADAPTIVE.k, ADAPTIVE.switch, ADAPTIVE.boundary
)  # fmt: skip
A_GAMMA, A_DEAD_ZONE, A_K_MAX = ADAPTIVE.gamma, ADAPTIVE.dead_zone, ADAPTIVE.k_max


@jit
def adaptive_fosmc_law(params, state, signals, ops, lane, k, u, diag, work):
    """Adaptive FOSMC for one lane and sample; state = the adapted gains k (4).

    ops[0] = D^beta, ops[1] = D^-beta; diag = S (4) and k (4) after this sample's update.
    """
    rates, surfaces = work[0:4], work[4:8]
    bracket, correction = work[8:12], work[12:16]
    fractional_surface(params, A_LAM, signals, ops[0], lane, k, rates, surfaces)
    for c in range(4):
        surface = surfaces[c]
        # Explicit Euler step of the adaptation law with this sample's |S|.
        magnitude = abs(surface)
        rate = params[A_GAMMA + c] * magnitude if magnitude > params[A_DEAD_ZONE + c] else 0.0
        gain = state[c] + signals[DT] * rate
        gain = clip(gain, 0.0, params[A_K_MAX + c])
        state[c] = gain
        bracket[c] = (
            params[A_LAM + c] * signals[E_DOT + c] + params[A_ETA + c] * surface
            + gain * switch(params[A_SWITCH], surface, params[A_BOUNDARY])
        )  # fmt: skip
        diag[c] = surface
        diag[4 + c] = gain
    step4(ops[1], lane, k, bracket, correction)
    sliding_mode_inputs(signals, correction, u)


@register
class AdaptiveFractionalSlidingMode(Controller):
    """FOSMC with k_dot = gamma |S| outside a dead zone, k in [0, k_max]."""

    type = "adaptive_fosmc"
    spec = AdaptiveFOSMCSpec
    law = adaptive_fosmc_law
    state_size = 4
    n_fractional = 2
    diagnostics = SURFACE_DIAGNOSTICS + tuple(f"k_{c}" for c in CHANNEL_SUFFIX)
    sweep_names = {**SLIDING_SWEEP_NAMES, "beta": "beta", "gamma": "gamma"}
    preset = "adaptive_fosmc"
    color = "#56B4E9"  # sky blue

    @classmethod
    def params(cls, specs, design, dt):
        return ADAPTIVE.pack(
            len(specs),
            lam=cls.per_channel(specs, "lam"),
            eta=cls.per_channel(specs, "eta"),
            k=cls.per_channel(specs, "k"),
            switch=cls.switch_codes(specs),
            boundary=[s.boundary_layer for s in specs],
            beta=cls.per_channel(specs, "beta"),
            gamma=cls.per_channel(specs, "gamma"),
            dead_zone=cls.per_channel(specs, "dead_zone"),
            k_max=cls.per_channel(specs, "k_max"),
        )

    @classmethod
    def init(cls, params):
        # The adapted gain starts at the spec's k(0).
        return params[:, A_K : A_K + 4].copy()

    @classmethod
    def fractional_orders(cls, params):
        beta = params[:, ADAPTIVE.beta : ADAPTIVE.beta + 4]
        return (beta, -beta)
