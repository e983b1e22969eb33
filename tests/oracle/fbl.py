r"""Feedback linearization (FBL), the paper's baseline.

Altitude: :math:`v_z = \ddot z_d + K_d \dot e_z + K_p e_z + K_i \int e_z`, inverted through the
design model, :math:`u_1 = \hat m (v_z + g + (\hat K_t/\hat m)\dot z) / (c\phi c\theta)`.

Attitude: with :math:`\eta = (\phi,\theta,\psi)`, :math:`\dot\eta = W\omega` and
:math:`\ddot\eta = W\dot\omega + \dot W\omega`, choose
:math:`v_\eta = \ddot\eta_d + K_d\dot e_\eta + K_p e_\eta (+ K_i\int e_\eta)` and solve
:math:`\tau = \hat I\,(W^{-1}(v_\eta - \dot W\omega) - \hat f(\omega))`: the paper's
:math:`U = (F h)^{-1}(-F f + \ddot Y_d - \lambda_d \dot e - \lambda_p e)` without its garbled
matrices. With a PD law (:math:`K_i = 0`) and a plant mass m against a design mass
:math:`\hat m`, the altitude settles with the error :math:`g (m/\hat m - 1)/K_p`.
"""

from __future__ import annotations

import numpy as np

from quadsim.plant.model import PHI, THETA, VZ, Q, R

from .cascade import CascadedController, rotational_drift


class FeedbackLinearization(CascadedController):
    kind = "fbl"

    def __init__(self, specs, design, dt, n_steps, **options):
        super().__init__(specs, design, dt, n_steps, **options)
        self.kp = self.per_channel(specs, "kp")
        self.kd = self.per_channel(specs, "kd")
        self.ki = self.per_channel(specs, "ki")
        self._integral = np.zeros((self.n_lanes, 4))

    def reset(self, state):
        super().reset(state)
        self._integral[...] = 0.0

    def channel_inputs(self, error, error_rate, desired_acc, state, attitude_rates, cos_tilt):
        design = self.design
        virtual = desired_acc + self.kd * error_rate + self.kp * error + self.ki * self._integral
        self._integral += error * self.dt

        out = np.empty((self.n_lanes, 4))
        out[:, 0] = (
            design.mass * (virtual[:, 0] + design.gravity) + design.drag[:, 2] * state[:, VZ]
        ) / cos_tilt

        phi, theta = state[:, PHI], state[:, THETA]
        s_phi, c_phi = np.sin(phi), np.cos(phi)
        s_theta, c_theta = np.sin(theta), np.cos(theta)
        q, r = state[:, Q], state[:, R]
        phi_dot, theta_dot = attitude_rates[:, 0], attitude_rates[:, 1]
        a = q * c_phi - r * s_phi
        b = q * s_phi + r * c_phi
        # W_dot(eta, eta_dot) omega: the part of eta_ddot that does not depend on omega_dot.
        wdot_omega_0 = a * phi_dot * s_theta / c_theta + b * theta_dot / c_theta**2
        wdot_omega_1 = -b * phi_dot
        wdot_omega_2 = a * phi_dot / c_theta + b * s_theta * theta_dot / c_theta**2
        v0 = virtual[:, 1] - wdot_omega_0
        v1 = virtual[:, 2] - wdot_omega_1
        v2 = virtual[:, 3] - wdot_omega_2
        # omega_dot = W^{-1} v
        omega_dot = np.empty((self.n_lanes, 3))
        omega_dot[:, 0] = v0 - s_theta * v2
        omega_dot[:, 1] = c_phi * v1 + s_phi * c_theta * v2
        omega_dot[:, 2] = -s_phi * v1 + c_phi * c_theta * v2
        out[:, 1:] = design.inertia * (omega_dot - rotational_drift(state, design))
        return out
