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

from dataclasses import replace

import numpy as np

from quadsim.fractional import make_online_operator
from quadsim.plant.model import VZ, P

from .cascade import rotational_drift
from .sliding_mode import FractionalSlidingMode

CHANNEL_SUFFIX = ("z", "phi", "theta", "psi")


class RobustFractionalSlidingMode(FractionalSlidingMode):
    """FOSMC with k derived per sample from the declared bounds (:class:`RobustFOSMCSpec`)."""

    kind = "robust_fosmc"

    def __init__(self, specs, design, dt, n_steps, fractional_method="direct", **options):
        super().__init__(specs, design, dt, n_steps, fractional_method, **options)
        self.eta0 = self.per_channel(specs, "eta0")
        bounds = [s.bounds for s in specs]
        m_lo, m_hi = (np.array([b.mass[i] for b in bounds]) for i in (0, 1))
        s_lo, s_hi = (np.array([b.inertia_scale[i] for b in bounds]) for i in (0, 1))
        self.mass_hat = np.sqrt(m_lo * m_hi)
        self.mass_min = m_lo
        inertia_factor = np.sqrt(s_lo * s_hi)
        self.inertia_hat = design.inertia * inertia_factor[:, None]
        self.inertia_min = design.inertia * s_lo[:, None]
        self.zeta = np.column_stack([np.sqrt(m_hi / m_lo), *[np.sqrt(s_hi / s_lo)] * 3])
        # The controller's own model: geometric-mean mass and inertia, design drag.
        self.model = replace(design, mass=self.mass_hat, inertia=self.inertia_hat)
        kt_hat = design.drag[:, 2]
        kt_lo = np.array([b.drag[0] if b.drag else k for b, k in zip(bounds, kt_hat, strict=True)])
        kt_hi = np.array([b.drag[1] if b.drag else k for b, k in zip(bounds, kt_hat, strict=True)])
        corners = [kt / m for kt in (kt_lo, kt_hi) for m in (m_lo, m_hi)]
        self.drag_spread = np.max([np.abs(c - kt_hat / self.mass_hat) for c in corners], axis=0)
        # |Kr w / I - Kr w / I_hat| <= |Kr w| / I_design * max |1/s - 1/sqrt(s_lo s_hi)|.
        self.rot_drag_spread = (
            np.maximum(
                np.abs(1 / s_lo - 1 / inertia_factor), np.abs(1 / s_hi - 1 / inertia_factor)
            )[:, None]
            / design.inertia
        )
        self.force_term = np.array([b.force for b in bounds]) / m_lo
        self.torque_term = np.array([b.torque for b in bounds])[:, None] / self.inertia_min
        self._equivalent = make_online_operator(
            fractional_method, -self.beta, dt, (self.n_lanes, 4), n_steps, **options
        )
        self.gain = np.zeros((self.n_lanes, 4))
        self.equivalent = np.zeros((self.n_lanes, 4))

    def reset(self, state):
        super().reset(state)
        self._equivalent.reset()

    def uncertainty_bound(self, state: np.ndarray) -> np.ndarray:
        """F_bar per channel for the current state, shape (L, 4)."""
        out = np.empty((self.n_lanes, 4))
        out[:, 0] = self.force_term + self.drag_spread * np.abs(state[:, VZ])
        rates = np.abs(state[:, P : P + 3])
        out[:, 1:] = self.torque_term + self.rot_drag_spread * self.design.rot_drag * rates
        return out

    def channel_inputs(self, error, error_rate, desired_acc, state, attitude_rates, cos_tilt):
        model = self.model
        surface = self.surface(error, error_rate)
        equivalent = self._equivalent.step(self.lam * error_rate)
        equivalent[:, 0] += (
            desired_acc[:, 0] + model.gravity + model.drag[:, 2] / model.mass * state[:, VZ]
        )
        equivalent[:, 1:] += desired_acc[:, 1:] - rotational_drift(state, model)
        gain = self.zeta * (self.uncertainty_bound(state) + self.eta0) + (self.zeta - 1) * np.abs(
            equivalent
        )
        correction = self.reaching(self.eta * surface + gain * self.switch(surface))
        out = np.empty((self.n_lanes, 4))
        out[:, 0] = model.mass * (equivalent[:, 0] + correction[:, 0]) / cos_tilt
        out[:, 1:] = model.inertia * (equivalent[:, 1:] + correction[:, 1:])
        self.diagnostics_surface = surface
        self.gain, self.equivalent = gain, equivalent
        return out

    def compute(self, state, ref):
        inputs = super().compute(state, ref)
        for i, name in enumerate(CHANNEL_SUFFIX):
            self.diagnostics[f"k_{name}"] = self.gain[:, i].copy()
            self.diagnostics[f"ueq_{name}"] = self.equivalent[:, i].copy()
        return inputs


class AdaptiveFractionalSlidingMode(FractionalSlidingMode):
    """FOSMC with k_dot = gamma |S| outside a dead zone, k in [0, k_max]."""

    kind = "adaptive_fosmc"

    def __init__(self, specs, design, dt, n_steps, fractional_method="direct", **options):
        super().__init__(specs, design, dt, n_steps, fractional_method, **options)
        self.k0 = self.k.copy()
        self.gamma = self.per_channel(specs, "gamma")
        self.dead_zone = self.per_channel(specs, "dead_zone")
        self.k_max = self.per_channel(specs, "k_max")

    def reset(self, state):
        super().reset(state)
        self.k = self.k0.copy()

    def surface(self, error, error_rate):
        surface = super().surface(error, error_rate)
        # Explicit Euler step of the adaptation law with this sample's |S|.
        magnitude = np.abs(surface)
        rate = np.where(magnitude > self.dead_zone, self.gamma * magnitude, 0.0)
        self.k = np.clip(self.k + self.dt * rate, 0.0, self.k_max)
        return surface

    def compute(self, state, ref):
        inputs = super().compute(state, ref)
        for i, name in enumerate(CHANNEL_SUFFIX):
            self.diagnostics[f"k_{name}"] = self.k[:, i].copy()
        return inputs
