r"""Fixed-time FOSMC: FOSMC's fractional surface with a fixed-time reaching law.

For each channel, with FOSMC's surface :math:`S = D^\beta \dot e + \lambda e`
(:mod:`.sliding_mode`), the reaching law is

.. math::

    \dot S = -k_1 |S|^a \,\mathrm{sgn}\, S - k_2 |S|^b \,\mathrm{sgn}\, S
             - \eta S - k\,\mathrm{sw}(S), \qquad 0 < a < 1 < b,

and, exactly as FOSMC turns its law into inputs (the bracket through one :math:`D^{-\beta}`),

.. math::

    u_1 = \frac{\hat m}{c\phi c\theta}\Big[\ddot z_d + \frac{\hat K_t}{\hat m}\dot z + g
          + D^{-\beta}\big(\lambda \dot e_z + k_1|S_z|^a \mathrm{sgn} S_z
          + k_2|S_z|^b \mathrm{sgn} S_z + \eta S_z + k\,\mathrm{sw}(S_z)\big)\Big]

and likewise for the attitude channels.

Which law, and why
------------------
The two power terms are Polyakov's fixed-time law (A. Polyakov, *Nonlinear feedback design for
fixed-time stabilization of linear control systems*, IEEE TAC 57(8), 2012, Lemma 1): the
:math:`|S|^b` term dominates far from the surface and brings any :math:`|S(0)|` to 1 in bounded
time, the :math:`|S|^a` term finishes in finite time, so the reaching time is bounded
independently of the initial error. This is the fixed-time reaching structure of the
fractional-order fixed-time sliding-mode controllers for UAVs the seed paper refers to
(Benaddy et al., *Fixed-Time Fractional-Order Sliding Mode Control for UAVs under External
Disturbances*, Fractal Fract. 7(11), 775, 2023, whose full law we could not check here: their
abstract describes a fractional sliding manifold with a fixed-time switching controller added
for the disturbance bound). The optional :math:`\eta S` and :math:`k\,\mathrm{sw}(S)` terms
(both 0 by default) only make :math:`d|S|/dt` more negative, so they keep the bound; a
:math:`k` above the bound of a matched disturbance keeps the surface reachable under it, which
the two power terms alone do not (both vanish at :math:`S = 0`).

Settling-time bound
-------------------
For :math:`d|S|/dt \le -k_1 |S|^a - k_2 |S|^b` the reaching time from any :math:`S(0)` is at
most the time from infinity,

.. math::

    T_{max} = \int_0^\infty \frac{ds}{k_1 s^a + k_2 s^b}
            = \frac{\pi}{(b-a)\, k_1 \sin\big(\pi \frac{1-a}{b-a}\big)}
              \Big(\frac{k_1}{k_2}\Big)^{\frac{1-a}{b-a}},

the least upper bound (Aldana-López, Gómez-Gutiérrez, Jiménez-Rodríguez, Sánchez-Torres &
Defoort, *Enhancing the settling time estimation of a class of fixed-time stable systems*,
IJRNC 29(12), 2019; the integral is a Beta function, :math:`t = (k_2/k_1) s^{b-a}`). It is
below Polyakov's :math:`1/(k_1(1-a)) + 1/(k_2(b-1))` (split the integral at 1), e.g.
:math:`\pi/\sqrt{k_1 k_2}` against :math:`2/k_1 + 2/k_2` for :math:`a, b = 1/2, 3/2`. Each lane
records it per channel as the diagnostics ``t_ft_z`` ... ``t_ft_psi`` [s].

What it guarantees here: the bound is for the reaching law itself, i.e. for the nominal model
(design = plant) in continuous time. In the discrete loop the GL operators compose
(:math:`D^\beta D^{-\beta} = 1`), so on the nominal model
:math:`S_{n+1} - S_n = -\Delta t\,\mathrm{reach}_n - \lambda \frac{\Delta t^2}{2} c_n`
(:math:`c_n` the correction): an explicit Euler step of the law, which for a decreasing law
reaches no later than the flow, plus a term that sums to :math:`\lambda \frac{\Delta t}{2}`
times the velocity change (the error is sampled, not integrated). The cap therefore holds up to
that O(dt) term; ``tests/controllers/test_fixed_time.py`` measures 0.90 s against a 1 s bound from
:math:`|S(0)| = 50`. Near :math:`S = 0` the discrete finite-time term chatters in the band
:math:`|S| \lesssim (\Delta t\, k_1 a / 2)^{1/(1-a)}`, where its map
:math:`S \mapsto S - \Delta t\, k_1 |S|^a \mathrm{sgn}\, S` is expanding (2e-6 for the
preset). Under a model error the surface dynamics carry it as a disturbance; as for the other
sliding-mode types with :math:`\beta > 0`, the fractional integral in the loop is the paper's
construction, not part of Polyakov's proof.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from ..foundation.fields import NonNegativePerChannel, OrderPerChannel, PositivePerChannel
from ..foundation.jit import jit
from ..fractional.compiled import step4
from .base import E_DOT, Controller, E, ParamLayout, label_field, sign, switch
from .registry import register
from .sliding_mode import (
    SLIDING_SWEEP_NAMES,
    SURFACE_DIAGNOSTICS,
    SlidingModeSpecBase,
    sliding_mode_inputs,
)


class FixedTimeFOSMCSpec(SlidingModeSpecBase):
    """FOSMC surface with Polyakov's fixed-time reaching law (plus optional eta S, k sw(S))."""

    type: Literal["ft_fosmc"] = Field(description="controller type")
    name: str = label_field("ft_fosmc")
    beta: OrderPerChannel = Field(
        description="fractional order beta per channel [-], 0 <= beta < 1 (as FOSMC)"
    )
    k1: PositivePerChannel = Field(
        description="gain of |S|^a sgn S per channel [units of S^(1-a) per s], > 0"
    )
    k2: PositivePerChannel = Field(
        description="gain of |S|^b sgn S per channel [units of S^(1-b) per s], > 0"
    )
    a: float = Field(
        0.5, gt=0, lt=1, description="exponent a of the finite-time term [-], 0 < a < 1"
    )
    b: float = Field(
        1.5, gt=1, le=3, description="exponent b of the fixed-time term [-], 1 < b <= 3"
    )
    eta: NonNegativePerChannel = Field(  # type: ignore[assignment]  # a number, broadcast
        0.0, description="optional linear reaching gain eta per channel [1/s], >= 0"
    )
    k: NonNegativePerChannel = Field(  # type: ignore[assignment]  # a number, broadcast
        0.0,
        description=(
            "optional switching gain k per channel (bound of a matched disturbance) "
            "[m/s^2 for z, rad/s^2 for angles, times s^-beta], >= 0"
        ),
    )

    @model_validator(mode="after")
    def _exponents(self) -> FixedTimeFOSMCSpec:
        if not 0 < self.a < 1 < self.b:
            raise ValueError(f"need 0 < a < 1 < b, got a = {self.a}, b = {self.b}")
        return self


def fixed_time_bound(k1: np.ndarray, k2: np.ndarray, a: float, b: float) -> np.ndarray:
    r"""Least upper bound of the reaching time of :math:`\dot s = -k_1 s^a - k_2 s^b` [s].

    Parameters
    ----------
    k1, k2 : ndarray
        Gains, > 0 [units of S^(1-a) and S^(1-b) per s].
    a, b : float
        Exponents, 0 < a < 1 < b.

    Returns
    -------
    ndarray
        :math:`\frac{\pi}{(b-a) k_1 \sin(\pi m)} (k_1/k_2)^m`, :math:`m = (1-a)/(b-a)`.
    """
    k1, k2 = np.asarray(k1, dtype=float), np.asarray(k2, dtype=float)
    m = (1.0 - a) / (b - a)
    return math.pi / ((b - a) * k1 * math.sin(math.pi * m)) * (k1 / k2) ** m


LAYOUT = ParamLayout(lam=4, eta=4, k=4, switch=1, boundary=1, beta=4, k1=4, k2=4, a=1, b=1, bound=4)
LAM, ETA, K, SWITCH, BOUNDARY = LAYOUT.lam, LAYOUT.eta, LAYOUT.k, LAYOUT.switch, LAYOUT.boundary
K1, K2, EXP_A, EXP_B, BOUND = LAYOUT.k1, LAYOUT.k2, LAYOUT.a, LAYOUT.b, LAYOUT.bound


@jit
def ft_fosmc_law(params, state, signals, ops, lane, k, u, diag, work):
    """Fixed-time FOSMC for one lane and sample: ops[0] = D^beta, ops[1] = D^-beta;
    diag = S (4) and the reaching-time bound (4) [s]."""
    rates, fractional = work[0:4], work[4:8]
    bracket, correction = work[8:12], work[12:16]
    for c in range(4):
        rates[c] = signals[E_DOT + c]
    step4(ops[0], lane, k, rates, fractional)
    for c in range(4):
        surface = fractional[c] + params[LAM + c] * signals[E + c]
        magnitude = abs(surface)
        direction = sign(surface)
        bracket[c] = (
            params[LAM + c] * signals[E_DOT + c]
            + params[K1 + c] * magnitude ** params[EXP_A] * direction
            + params[K2 + c] * magnitude ** params[EXP_B] * direction
            + params[ETA + c] * surface
            + params[K + c] * switch(params[SWITCH], surface, params[BOUNDARY])
        )  # fmt: skip
        diag[c] = surface
        diag[4 + c] = params[BOUND + c]
    step4(ops[1], lane, k, bracket, correction)
    sliding_mode_inputs(signals, correction, u)


@register
class FixedTimeFractionalSlidingMode(Controller):
    """FOSMC with a fixed-time reaching law (:class:`FixedTimeFOSMCSpec`)."""

    type = "ft_fosmc"
    spec = FixedTimeFOSMCSpec
    law = ft_fosmc_law
    n_fractional = 2
    diagnostics = SURFACE_DIAGNOSTICS + ("t_ft_z", "t_ft_phi", "t_ft_theta", "t_ft_psi")
    sweep_names = {
        **SLIDING_SWEEP_NAMES,
        "beta": "beta",
        "k1": "k1",
        "k2": "k2",
        "ft_a": "a",
        "ft_b": "b",
    }
    preset = "ft_fosmc"
    color = "#000000"  # black

    @classmethod
    def params(cls, specs, design, dt):
        k1, k2 = cls.per_channel(specs, "k1"), cls.per_channel(specs, "k2")
        a = np.array([s.a for s in specs])
        b = np.array([s.b for s in specs])
        return LAYOUT.pack(
            len(specs),
            lam=cls.per_channel(specs, "lam"),
            eta=cls.per_channel(specs, "eta"),
            k=cls.per_channel(specs, "k"),
            switch=cls.switch_codes(specs),
            boundary=[s.boundary_layer for s in specs],
            beta=cls.per_channel(specs, "beta"),
            k1=k1,
            k2=k2,
            a=a,
            b=b,
            bound=np.array(
                [fixed_time_bound(k1[i], k2[i], a[i], b[i]) for i in range(len(specs))]
            ).reshape(len(specs), 4),
        )

    @classmethod
    def fractional_orders(cls, params):
        beta = params[:, LAYOUT.beta : LAYOUT.beta + 4]
        return (beta, -beta)
