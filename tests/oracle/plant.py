"""The plant and RK4 of the numpy reference loop, as they stood before the compiled core
(kept verbatim as an independent implementation for the oracle)."""

from __future__ import annotations

import numpy as np

from quadsim.plant.model import PHI, PSI, THETA, VX, VY, VZ, Exogenous, P, Q, R, VehicleParams, X, Z


def state_derivative(
    state: np.ndarray, inputs: np.ndarray, params: VehicleParams, exo: Exogenous
) -> np.ndarray:
    """Time derivative of the 12-state model.

    Parameters
    ----------
    state : ndarray, shape (B, 12)
        ``x, y, z`` [m], ``vx, vy, vz`` [m/s], ``phi, theta, psi`` [rad], ``p, q, r`` [rad/s].
    inputs : ndarray, shape (B, 4)
        Total thrust u1 [N] and body torques (u_phi, u_theta, u_psi) [N m].
    params : VehicleParams
        Plant parameters (batch B).
    exo : Exogenous
        Wind, disturbances and rotor residual speed of the current sample.

    Returns
    -------
    ndarray, shape (B, 12)
    """
    phi, theta, psi = state[:, PHI], state[:, THETA], state[:, PSI]
    p, q, r = state[:, P], state[:, Q], state[:, R]
    s_phi, c_phi = np.sin(phi), np.cos(phi)
    s_theta, c_theta = np.sin(theta), np.cos(theta)
    s_psi, c_psi = np.sin(psi), np.cos(psi)
    m = params.mass
    ix, iy, iz = params.inertia[:, 0], params.inertia[:, 1], params.inertia[:, 2]
    jr_omega = params.rotor_inertia * exo.rotor_residual
    u1 = inputs[:, 0]

    dx = np.empty_like(state)
    dx[:, X : Z + 1] = state[:, VX : VZ + 1]
    v_rel = state[:, VX : VZ + 1] - exo.wind
    thrust_over_m = u1 / m
    dx[:, VX] = thrust_over_m * (c_phi * s_theta * c_psi + s_phi * s_psi)
    dx[:, VY] = thrust_over_m * (c_phi * s_theta * s_psi - s_phi * c_psi)
    dx[:, VZ] = thrust_over_m * (c_phi * c_theta) - params.gravity
    dx[:, VX : VZ + 1] += (exo.force - params.drag * v_rel) / m[:, None]

    qs_rc = q * s_phi + r * c_phi
    dx[:, PHI] = p + qs_rc * s_theta / c_theta
    dx[:, THETA] = q * c_phi - r * s_phi
    dx[:, PSI] = qs_rc / c_theta

    kr = params.rot_drag
    dx[:, P] = (
        (iy - iz) * q * r - kr[:, 0] * p - jr_omega * q + inputs[:, 1] + exo.torque[:, 0]
    ) / ix
    dx[:, Q] = (
        (iz - ix) * p * r - kr[:, 1] * q + jr_omega * p + inputs[:, 2] + exo.torque[:, 1]
    ) / iy
    dx[:, R] = ((ix - iy) * p * q - kr[:, 2] * r + inputs[:, 3] + exo.torque[:, 2]) / iz
    return dx


class RK4:
    """The classical fourth-order Runge-Kutta method (numpy, any right-hand side)."""

    A = np.array(
        [[0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
    )
    b = np.array([1.0, 2.0, 2.0, 1.0]) / 6.0
    c = np.array([0.0, 0.5, 0.5, 1.0])

    def __init__(self) -> None:
        n = len(self.b)
        if self.A.shape != (n, n) or np.any(np.triu(self.A) != 0):
            raise ValueError("A must be strictly lower triangular with the size of b")
        # Zero coefficients are skipped: the classical RK4 tableau is mostly zeros and each
        # skipped term saves a full (B, 12) array operation per stage.
        self._stage_terms = [
            [(j, float(self.A[i, j])) for j in range(i) if self.A[i, j] != 0.0] for i in range(n)
        ]
        self._weights = [(i, float(w)) for i, w in enumerate(self.b) if w != 0.0]

    def step(self, fun, t: float, y: np.ndarray, h: float) -> np.ndarray:
        """Advance ``y`` from ``t`` to ``t + h``; ``fun(t, y)`` returns dy/dt of y's shape."""
        k: list[np.ndarray] = []
        for i, terms in enumerate(self._stage_terms):
            y_stage = y
            for j, a in terms:
                y_stage = y_stage + (h * a) * k[j]
            k.append(fun(t + float(self.c[i]) * h, y_stage))
        increment = sum((w * k[i] for i, w in self._weights), np.zeros_like(y))
        return y + h * increment
