r"""Rigid-body quadrotor model, vectorised over a leading batch axis.

The 12-state model of ``docs/model.md`` (z up, Z-Y-X Euler angles):

.. math::

    \ddot x &= \tfrac{u_1}{m}(c\phi\, s\theta\, c\psi + s\phi\, s\psi)
              - \tfrac{K_{t,x}}{m} v_{rel,x} + \tfrac{F_x}{m} \\
    \ddot y &= \tfrac{u_1}{m}(c\phi\, s\theta\, s\psi - s\phi\, c\psi)
              - \tfrac{K_{t,y}}{m} v_{rel,y} + \tfrac{F_y}{m} \\
    \ddot z &= \tfrac{u_1}{m}\, c\phi\, c\theta - \tfrac{K_{t,z}}{m} v_{rel,z} - g
              + \tfrac{F_z}{m} \\
    \dot p &= [(I_y - I_z) q r - K_r p - J_r q \Omega + u_\phi + M_x] / I_x \\
    \dot q &= [(I_z - I_x) p r - K_r q + J_r p \Omega + u_\theta + M_y] / I_y \\
    \dot r &= [(I_x - I_y) p q - K_r r + u_\psi + M_z] / I_z

with :math:`v_{rel} = v - v_{wind}`, exact Euler kinematics
:math:`\dot\eta = W(\phi, \theta)\,\omega`, an additive inertial-frame force disturbance
:math:`F` [N] and a body-frame torque disturbance :math:`M` [N m].

A state array has shape ``(B, 12)`` with columns :data:`STATE_NAMES`; inputs ``(B, 4)`` are
``(u1, u_phi, u_theta, u_psi)`` in N and N m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ..foundation.jit import jit

STATE_NAMES: tuple[str, ...] = (
    "x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r",
)  # fmt: skip
INPUT_NAMES: tuple[str, ...] = ("u1", "u_phi", "u_theta", "u_psi")

# Column indices, named once so that the control laws read like the equations.
X, Y, Z, VX, VY, VZ, PHI, THETA, PSI, P, Q, R = range(12)


@dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of a batch of vehicles; every field has a leading batch axis.

    Used twice per simulation: as the **plant** that is integrated and as the **design** model
    the controllers are built from (the hats of the control laws). The two may differ.

    Attributes
    ----------
    mass : ndarray, shape (B,)
        Mass m [kg].
    inertia : ndarray, shape (B, 3)
        Principal moments of inertia (Ix, Iy, Iz) [kg m^2].
    drag : ndarray, shape (B, 3)
        Linear translational drag coefficients Kt per inertial axis [N s/m].
    rot_drag : ndarray, shape (B, 3)
        Rotational drag coefficients Kr per body axis [N m s/rad].
    rotor_inertia : ndarray, shape (B,)
        Rotor inertia Jr [kg m^2] of the gyroscopic term.
    gravity : ndarray, shape (B,)
        Gravitational acceleration g [m/s^2].
    """

    mass: np.ndarray
    inertia: np.ndarray
    drag: np.ndarray
    rot_drag: np.ndarray
    rotor_inertia: np.ndarray
    gravity: np.ndarray

    @property
    def batch_size(self) -> int:
        return int(self.mass.shape[0])

    @classmethod
    def stack(cls, items: list[VehicleParams]) -> VehicleParams:
        """Concatenate parameter sets along the batch axis."""
        return cls(
            **{f.name: np.concatenate([getattr(i, f.name) for i in items]) for f in fields(cls)}
        )

    def take(self, lanes: np.ndarray | slice) -> VehicleParams:
        """The parameters of a subset of the batch (rows ``lanes`` of every field)."""
        return VehicleParams(**{f.name: getattr(self, f.name)[lanes] for f in fields(self)})

    @classmethod
    def single(
        cls,
        mass: float,
        inertia: tuple[float, float, float],
        drag: tuple[float, float, float] = (0.0, 0.0, 0.0),
        rot_drag: tuple[float, float, float] = (0.0, 0.0, 0.0),
        rotor_inertia: float = 0.0,
        gravity: float = 9.81,
    ) -> VehicleParams:
        """Parameters of one vehicle as a batch of size 1."""
        return cls(
            mass=np.array([mass], dtype=float),
            inertia=np.array([inertia], dtype=float),
            drag=np.array([drag], dtype=float),
            rot_drag=np.array([rot_drag], dtype=float),
            rotor_inertia=np.array([rotor_inertia], dtype=float),
            gravity=np.array([gravity], dtype=float),
        )


@dataclass(frozen=True)
class Exogenous:
    """Exogenous inputs of one sample, held constant over a control step (zero-order hold).

    Attributes
    ----------
    wind : ndarray, shape (B, 3)
        Wind velocity in the inertial frame [m/s]; drag acts on ``v - wind``.
    force : ndarray, shape (B, 3)
        Additive force disturbance in the inertial frame [N].
    torque : ndarray, shape (B, 3)
        Additive torque disturbance in the body frame [N m].
    rotor_residual : ndarray, shape (B,)
        Residual rotor speed Omega = w1 - w2 + w3 - w4 [rad/s] of the gyroscopic term
        (0 when no rotor model is used).
    """

    wind: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    rotor_residual: np.ndarray

    @classmethod
    def zeros(cls, batch_size: int) -> Exogenous:
        return cls(
            wind=np.zeros((batch_size, 3)),
            force=np.zeros((batch_size, 3)),
            torque=np.zeros((batch_size, 3)),
            rotor_residual=np.zeros(batch_size),
        )


@jit(inline="always")
def attitude_trig(y, out):
    """Sines and cosines of the Euler angles of the 12-state ``y``, into ``out`` (6,):
    sin phi, cos phi, sin theta, cos theta, sin psi, cos psi."""
    # The angles are read before anything is written (``out`` could alias ``y``), so that the
    # compiler sees one angle per sine-cosine pair and computes the two in one call (sincos).
    phi, theta, psi = y[6], y[7], y[8]
    s_phi, c_phi = math.sin(phi), math.cos(phi)
    s_theta, c_theta = math.sin(theta), math.cos(theta)
    s_psi, c_psi = math.sin(psi), math.cos(psi)
    out[0], out[1], out[2], out[3], out[4], out[5] = s_phi, c_phi, s_theta, c_theta, s_psi, c_psi


@jit(inline="always")
def plant_derivative(y, u, m, inertia, drag, rot_drag, g, jr_omega, wind, force, torque, dx):
    """Time derivative of one vehicle's 12-state (the equations of this module's docstring).

    Parameters
    ----------
    y : ndarray, shape (12,)
        ``x, y, z`` [m], ``vx, vy, vz`` [m/s], ``phi, theta, psi`` [rad], ``p, q, r`` [rad/s].
    u : ndarray, shape (4,)
        Total thrust u1 [N] and body torques (u_phi, u_theta, u_psi) [N m].
    m : float
        Mass [kg].
    inertia, drag, rot_drag : ndarray, shape (3,)
        (Ix, Iy, Iz) [kg m^2], Kt [N s/m], Kr [N m s/rad].
    g : float
        Gravitational acceleration [m/s^2].
    jr_omega : float
        Rotor inertia times residual rotor speed, Jr Omega [kg m^2/s] (0 without rotors).
    wind, force, torque : ndarray, shape (3,)
        Wind velocity [m/s] (inertial), force disturbance [N] (inertial), torque disturbance
        [N m] (body).
    dx : ndarray, shape (12,)
        Written with dy/dt.
    """
    phi, theta, psi = y[6], y[7], y[8]
    plant_derivative_trig(
        y, math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta), math.sin(psi),
        math.cos(psi), u, m, inertia, drag, rot_drag, g, jr_omega, wind, force, torque, dx,
    )  # fmt: skip


@jit(inline="always")
def plant_derivative_trig(y, s_phi, c_phi, s_theta, c_theta, s_psi, c_psi, u, m, inertia, drag,
                          rot_drag, g, jr_omega, wind, force, torque, dx):  # fmt: skip
    """:func:`plant_derivative` given the sines and cosines of ``y``'s Euler angles, for a
    caller that has them already (:func:`attitude_trig`): the closed loop's first RK stage
    starts from the state its cascade has just read."""
    p, q, r = y[9], y[10], y[11]
    ix, iy, iz = inertia[0], inertia[1], inertia[2]
    dx[0] = y[3]
    dx[1] = y[4]
    dx[2] = y[5]
    thrust_over_m = u[0] / m
    dx[3] = thrust_over_m * (c_phi * s_theta * c_psi + s_phi * s_psi)
    dx[4] = thrust_over_m * (c_phi * s_theta * s_psi - s_phi * c_psi)
    dx[5] = thrust_over_m * (c_phi * c_theta) - g
    for i in range(3):
        v_rel = y[3 + i] - wind[i]
        dx[3 + i] += (force[i] - drag[i] * v_rel) / m
    qs_rc = q * s_phi + r * c_phi
    dx[6] = p + qs_rc * s_theta / c_theta
    dx[7] = q * c_phi - r * s_phi
    dx[8] = qs_rc / c_theta
    dx[9] = ((iy - iz) * q * r - rot_drag[0] * p - jr_omega * q + u[1] + torque[0]) / ix
    dx[10] = ((iz - ix) * p * r - rot_drag[1] * q + jr_omega * p + u[2] + torque[1]) / iy
    dx[11] = ((ix - iy) * p * q - rot_drag[2] * r + u[3] + torque[2]) / iz


@jit(inline="always")
def ground_contact(y, height):
    r"""The opt-in ground: keep the state ``y`` (12,) on or above the plane z = ``height`` [m].

    A unilateral constraint enforced after each RK4 step by projection: a state below the
    plane is put on it, and its downward velocity removed,

    .. math::

        z < z_g \;\Rightarrow\; z \leftarrow z_g,\quad \dot z \leftarrow \max(\dot z, 0),

    a perfectly inelastic, frictionless contact (no bounce, no penetration; horizontal motion,
    attitude and rates are left to the equations of motion). A vehicle resting on the ground
    with less thrust than weight stays there; one with more lifts off in the next step.
    """
    if y[2] < height:
        y[2] = height
        if y[5] < 0.0:
            y[5] = 0.0


@jit
def _derivative_batch(state, inputs, mass, inertia, drag, rot_drag, gravity, jr_omega, exo, out):
    wind, force, torque = exo
    for i in range(state.shape[0]):
        plant_derivative(
            state[i], inputs[i], mass[i], inertia[i], drag[i], rot_drag[i], gravity[i],
            jr_omega[i], wind[i], force[i], torque[i], out[i],
        )  # fmt: skip


def state_derivative(
    state: np.ndarray, inputs: np.ndarray, params: VehicleParams, exo: Exogenous
) -> np.ndarray:
    """Time derivative of the 12-state model for a batch: :func:`plant_derivative` per row.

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

    def c(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a, dtype=float)

    out = np.empty((state.shape[0], 12))
    _derivative_batch(
        c(state), c(inputs), c(params.mass), c(params.inertia), c(params.drag),
        c(params.rot_drag), c(params.gravity), c(params.rotor_inertia * exo.rotor_residual),
        (c(exo.wind), c(exo.force), c(exo.torque)), out,
    )  # fmt: skip
    return out


def hover_thrust(params: VehicleParams) -> np.ndarray:
    """Thrust that balances gravity at level attitude, m g [N], shape (B,)."""
    return params.mass * params.gravity
