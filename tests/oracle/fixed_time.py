r"""Fixed-time FOSMC (numpy oracle): FOSMC's surface and inputs with the reaching bracket
lambda e_dot + k1 |S|^a sgn S + k2 |S|^b sgn S + eta S + k sw(S) under one D^-beta.

The reaching-time bound is computed here in its Gamma-function form,
Gamma(m_a) Gamma(m_b) / (k1 (b - a)) (k1/k2)^m_a with m_a = (1 - a)/(b - a), m_b = (b - 1)/(b - a)
(Aldana-Lopez et al. 2019), the controller uses the equal pi / sin form.
"""

from __future__ import annotations

import numpy as np
from scipy.special import gamma

from quadsim.plant.model import VZ

from .cascade import rotational_drift
from .sliding_mode import FractionalSlidingMode


class FixedTimeFOSMC(FractionalSlidingMode):
    kind = "ft_fosmc"

    def __init__(self, specs, design, dt, n_steps, fractional_method="direct", **options):
        super().__init__(specs, design, dt, n_steps, fractional_method, **options)
        self.k1 = self.per_channel(specs, "k1")
        self.k2 = self.per_channel(specs, "k2")
        self.a = np.array([s.a for s in specs])[:, None]
        self.b = np.array([s.b for s in specs])[:, None]
        m_a = (1 - self.a) / (self.b - self.a)
        m_b = (self.b - 1) / (self.b - self.a)
        self.bound = (
            gamma(m_a) * gamma(m_b) / (self.k1 * (self.b - self.a)) * (self.k1 / self.k2) ** m_a
        )

    def channel_inputs(self, error, error_rate, desired_acc, state, attitude_rates, cos_tilt):
        surface = self.surface(error, error_rate)
        magnitude, direction = np.abs(surface), np.sign(surface)
        bracket = (
            self.lam * error_rate
            + self.k1 * magnitude**self.a * direction
            + self.k2 * magnitude**self.b * direction
            + self.eta * surface
            + self.k * self.switch(surface)
        )
        correction = self.reaching(bracket)
        design = self.design
        out = np.empty((self.n_lanes, 4))
        out[:, 0] = (
            design.mass * (desired_acc[:, 0] + design.gravity + correction[:, 0])
            + design.drag[:, 2] * state[:, VZ]
        ) / cos_tilt
        out[:, 1:] = design.inertia * (
            desired_acc[:, 1:] - rotational_drift(state, design) + correction[:, 1:]
        )
        self.diagnostics_surface = surface
        return out

    def compute(self, state, ref):
        inputs = super().compute(state, ref)
        for i, name in enumerate(("t_ft_z", "t_ft_phi", "t_ft_theta", "t_ft_psi")):
            self.diagnostics[name] = self.bound[:, i].copy()
        return inputs
