r"""Fractional-order PID, PI^lambda D^mu, on the PID's cascade (numpy oracle).

v = Kp e + Kd D^(mu-1) e_dot + clip(Ki I^lambda(e~)(t_{n-1}), +-I_max): the integral of the
previous sample, fed e~ = 0 while the clamp holds and the error has the integral's sign
(conditional integration); u1 = m_hat (g + v_z) / cos_tilt, tau = I_hat v.
"""

from __future__ import annotations

import numpy as np

from quadsim.fractional import make_online_operator

from .cascade import CascadedController


class FOPID(CascadedController):
    kind = "fopid"

    def __init__(self, specs, design, dt, n_steps, fractional_method="direct", **options):
        super().__init__(specs, design, dt, n_steps)
        self.kp = self.per_channel(specs, "kp")
        self.kd = self.per_channel(specs, "kd")
        self.ki = self.per_channel(specs, "ki")
        self.limit = self.per_channel(specs, "integral_limit")
        lam = self.per_channel(specs, "i_order")
        mu = self.per_channel(specs, "d_order")
        shape = (self.n_lanes, 4)
        self._integral_op = make_online_operator(
            fractional_method, -lam, dt, shape, n_steps, **options
        )
        self._derivative_op = make_online_operator(
            fractional_method, mu - 1.0, dt, shape, n_steps, **options
        )
        self._previous = np.zeros(shape)

    def reset(self, state):
        super().reset(state)
        self._integral_op.reset()
        self._derivative_op.reset()
        self._previous[...] = 0.0

    def channel_inputs(self, error, error_rate, desired_acc, state, attitude_rates, cos_tilt):
        integral_term = np.clip(self.ki * self._previous, -self.limit, self.limit)
        at_limit = np.abs(self.ki * self._previous) >= self.limit
        unwinding = np.sign(error) != np.sign(self._previous)
        integrand = np.where(~at_limit | unwinding, error, 0.0)
        derivative = self._derivative_op.step(error_rate)
        self._previous = self._integral_op.step(integrand)
        virtual = self.kp * error + self.kd * derivative + integral_term
        design = self.design
        out = np.empty((self.n_lanes, 4))
        out[:, 0] = design.mass * (design.gravity + virtual[:, 0]) / cos_tilt
        out[:, 1:] = design.inertia * virtual[:, 1:]
        return out
