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
"""

from __future__ import annotations

import numpy as np

from .cascade import CascadedController


class PID(CascadedController):
    kind = "pid"

    def __init__(self, specs, design, dt, n_steps, **options):
        super().__init__(specs, design, dt, n_steps, **options)
        self.kp = self.per_channel(specs, "kp")
        self.kd = self.per_channel(specs, "kd")
        self.ki = self.per_channel(specs, "ki")
        self.limit = self.per_channel(specs, "integral_limit")
        self._integral = np.zeros((self.n_lanes, 4))

    def reset(self, state):
        super().reset(state)
        self._integral[...] = 0.0

    def channel_inputs(self, error, error_rate, desired_acc, state, attitude_rates, cos_tilt):
        integral_term = np.clip(self.ki * self._integral, -self.limit, self.limit)
        virtual = self.kp * error + self.kd * error_rate + integral_term
        # Conditional integration: integrate only while the clamp is not active, or when the
        # error drives the integral back towards the inside.
        at_limit = np.abs(self.ki * self._integral) >= self.limit
        unwinding = np.sign(error) != np.sign(self._integral)
        self._integral += np.where(~at_limit | unwinding, error * self.dt, 0.0)
        design = self.design
        out = np.empty((self.n_lanes, 4))
        out[:, 0] = design.mass * (design.gravity + virtual[:, 0]) / cos_tilt
        out[:, 1:] = design.inertia * virtual[:, 1:]
        return out
