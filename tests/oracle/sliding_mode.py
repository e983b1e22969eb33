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
    beta = 0 reduces to it exactly, which the tests check against this separate code.
"""

from __future__ import annotations

import abc

import numpy as np

from quadsim.fractional import make_online_operator
from quadsim.plant.model import VZ

from .cascade import CascadedController, rotational_drift


class _SlidingMode(CascadedController):
    def __init__(self, specs, design, dt, n_steps, **options):
        super().__init__(specs, design, dt, n_steps, **options)
        self.lam = self.per_channel(specs, "lam")
        self.eta = self.per_channel(specs, "eta")
        self.k = self.per_channel(specs, "k")
        self.switching = np.array([s.switching for s in specs])
        self.boundary = np.array([s.boundary_layer for s in specs])[:, None]
        if len(set(self.switching)) > 1:
            raise ValueError("lanes of one sliding-mode controller must share the switching law")
        self._switch_kind = str(self.switching[0])

    def switch(self, surface: np.ndarray) -> np.ndarray:
        """sgn(S), sat(S/eps) or tanh(S/eps)."""
        if self._switch_kind == "sign":
            return np.sign(surface)
        if self._switch_kind == "sat":
            return np.clip(surface / self.boundary, -1.0, 1.0)
        return np.tanh(surface / self.boundary)

    @abc.abstractmethod
    def surface(self, error: np.ndarray, error_rate: np.ndarray) -> np.ndarray:
        """Sliding variable S of every channel, shape (L, 4)."""

    @abc.abstractmethod
    def reaching(self, bracket: np.ndarray) -> np.ndarray:
        """The correction added to the desired acceleration: the bracket, or D^-beta of it."""

    def channel_inputs(self, error, error_rate, desired_acc, state, attitude_rates, cos_tilt):
        surface = self.surface(error, error_rate)
        bracket = self.lam * error_rate + self.eta * surface + self.k * self.switch(surface)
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
        for i, name in enumerate(("s_z", "s_phi", "s_theta", "s_psi")):
            self.diagnostics[name] = self.diagnostics_surface[:, i].copy()
        return inputs


class FractionalSlidingMode(_SlidingMode):
    """FOSMC with per-lane, per-channel fractional order beta (0 <= beta < 1)."""

    kind = "fosmc"

    def __init__(self, specs, design, dt, n_steps, fractional_method="direct", **options):
        super().__init__(specs, design, dt, n_steps)
        self.beta = self.per_channel(specs, "beta")
        shape = (self.n_lanes, 4)
        self._derivative = make_online_operator(
            fractional_method, self.beta, dt, shape, n_steps, **options
        )
        self._integral = make_online_operator(
            fractional_method, -self.beta, dt, shape, n_steps, **options
        )

    def reset(self, state):
        super().reset(state)
        self._derivative.reset()
        self._integral.reset()

    def surface(self, error, error_rate):
        return self._derivative.step(error_rate) + self.lam * error

    def reaching(self, bracket):
        return self._integral.step(bracket)


class SlidingMode(_SlidingMode):
    """Classical integer-order SMC: S = e_dot + lambda e."""

    kind = "smc"

    def surface(self, error, error_rate):
        return error_rate + self.lam * error

    def reaching(self, bracket):
        return bracket
