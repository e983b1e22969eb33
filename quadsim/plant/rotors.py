r"""Rotor model of a plus-configuration quadrotor: mixer, speed saturation and motor lag.

Mixer (``docs/model.md``)
-------------------------
With thrust coefficient :math:`b` [N s²], drag-torque coefficient :math:`d` [N m s²], arm
length :math:`l` [m] and rotor speeds :math:`\omega_i` [rad/s], rotors 1 and 3 on the x axis
(front, back) and 2 and 4 on the y axis:

.. math::

    \begin{pmatrix} u_1 \\ u_\phi \\ u_\theta \\ u_\psi \end{pmatrix}
    = \underbrace{\begin{pmatrix}
        b & b & b & b \\
        0 & -lb & 0 & lb \\
        -lb & 0 & lb & 0 \\
        d & -d & d & -d
      \end{pmatrix}}_{M}
      \begin{pmatrix} \omega_1^2 \\ \omega_2^2 \\ \omega_3^2 \\ \omega_4^2 \end{pmatrix},
    \qquad
    \begin{aligned}
    \omega_1^2 &= \tfrac{u_1}{4b} - \tfrac{u_\theta}{2lb} + \tfrac{u_\psi}{4d}, &
    \omega_2^2 &= \tfrac{u_1}{4b} - \tfrac{u_\phi}{2lb} - \tfrac{u_\psi}{4d}, \\
    \omega_3^2 &= \tfrac{u_1}{4b} + \tfrac{u_\theta}{2lb} + \tfrac{u_\psi}{4d}, &
    \omega_4^2 &= \tfrac{u_1}{4b} + \tfrac{u_\phi}{2lb} - \tfrac{u_\psi}{4d}.
    \end{aligned}

The residual speed of the gyroscopic term is :math:`\Omega = \omega_1 - \omega_2 + \omega_3 -
\omega_4`.

Saturation
----------
The inverse gives the squared speeds the commanded inputs need; each is clipped to
:math:`[0, \omega_{max}^2]` on its own (a rotor cannot reverse, nor exceed its top speed). This
is plain per-rotor clipping, not a prioritised allocation: when a rotor clips, thrust *and*
torques change. A sample is *saturated* when any rotor's command was clipped.

Motor lag
---------
Each rotor follows :math:`\tau_m \dot\omega = \omega_c - \omega` with the clipped command
:math:`\omega_c = \sqrt{\mathrm{clip}(\omega_c^2)}` held over the control step. Its solution
over the step,

.. math:: \omega(t_k + s) = \omega_c + (\omega(t_k) - \omega_c)\, e^{-s/\tau_m},
          \qquad 0 \le s \le \Delta t,

is evaluated in closed form at every RK4 stage time, so the rotor speed has no integration
error and the plant sees the continuously varying thrust (the plant integration keeps RK4's
fourth order because the input is smooth within the step). With :math:`\tau_m = 0` the rotors
follow their command instantly and the inputs are held over the step. The actual inputs are
:math:`M \omega^2` of the actual speeds. At the start of a run every rotor rests at its first
(clipped) command, i.e. trimmed, so that the lag adds no start-up transient.
"""

from __future__ import annotations

import math

import numpy as np

from ..foundation.jit import jit

__all__ = [
    "mix",
    "mix_one",
    "residual_speed",
    "rotor_command",
    "rotor_speed_at",
    "unmix",
    "unmix_one",
]


@jit(inline="always")
def unmix_one(u, b, d, arm, out):
    """Squared rotor speeds :math:`M^{-1} u` [rad^2/s^2] of one vehicle (unclipped)."""
    collective = u[0] / (4.0 * b)
    roll = u[1] / (2.0 * arm * b)
    pitch = u[2] / (2.0 * arm * b)
    yaw = u[3] / (4.0 * d)
    out[0] = collective - pitch + yaw
    out[1] = collective - roll - yaw
    out[2] = collective + pitch + yaw
    out[3] = collective + roll - yaw


@jit(inline="always")
def mix_one(speed_sq, b, d, arm, out):
    r"""Inputs :math:`M\omega^2` [N, N m] of one vehicle from its squared rotor speeds."""
    w1, w2, w3, w4 = speed_sq[0], speed_sq[1], speed_sq[2], speed_sq[3]
    lb = arm * b
    out[0] = b * (w1 + w2 + w3 + w4)
    out[1] = lb * (w4 - w2)
    out[2] = lb * (w3 - w1)
    out[3] = d * (w1 - w2 + w3 - w4)


@jit(inline="always")
def rotor_command(u, b, d, arm, max_sq, command, work):
    """Allocate, clip to [0, w_max^2] and take the root: the held speed command (into
    ``command``) of the commanded inputs ``u``. Returns whether any rotor was clipped."""
    unmix_one(u, b, d, arm, work)
    saturated = False
    for i in range(4):
        wanted = work[i]
        clipped = wanted
        if clipped != clipped:
            pass
        elif clipped < 0.0:
            clipped = 0.0
        elif clipped > max_sq:
            clipped = max_sq
        if clipped != wanted:
            saturated = True
        command[i] = math.sqrt(clipped)
    return saturated


@jit(inline="always")
def rotor_speed_at(command, speed, rate, s, out):
    r"""Rotor speeds :math:`\omega(t_k + s)` [rad/s] under a held command (closed form of the
    first-order lag; ``rate`` = 1/tau, 0 for no lag: the command itself)."""
    decay = math.exp(-rate * s) if rate > 0.0 else 0.0
    for i in range(4):
        out[i] = command[i] + (speed[i] - command[i]) * decay


@jit
def _mix_rows(values, b, d, arm, out):
    for i in range(values.shape[0]):
        mix_one(values[i], b[i], d[i], arm[i], out[i])


@jit
def _unmix_rows(values, b, d, arm, out):
    for i in range(values.shape[0]):
        unmix_one(values[i], b[i], d[i], arm[i], out[i])


def _batch(rows, values, thrust_coeff, torque_coeff, arm) -> np.ndarray:
    values = np.ascontiguousarray(values, dtype=float)
    out = np.empty_like(values)
    columns = [np.ascontiguousarray(np.broadcast_to(a, values.shape[:1]), dtype=float)
               for a in (thrust_coeff, torque_coeff, arm)]  # fmt: skip
    rows(values, *columns, out)
    return out


def mix(
    speed_sq: np.ndarray, thrust_coeff: np.ndarray, torque_coeff: np.ndarray, arm: np.ndarray
) -> np.ndarray:
    r"""Inputs :math:`M\omega^2` from squared rotor speeds, for a batch (:func:`mix_one`).

    Parameters
    ----------
    speed_sq : ndarray, shape (B, 4)
        Squared rotor speeds :math:`\omega_i^2` [rad²/s²].
    thrust_coeff, torque_coeff, arm : ndarray, shape (B,)
        b [N s²], d [N m s²], l [m].

    Returns
    -------
    ndarray, shape (B, 4)
        ``(u1, u_phi, u_theta, u_psi)`` [N, N m, N m, N m].
    """
    return _batch(_mix_rows, speed_sq, thrust_coeff, torque_coeff, arm)


def unmix(
    inputs: np.ndarray, thrust_coeff: np.ndarray, torque_coeff: np.ndarray, arm: np.ndarray
) -> np.ndarray:
    r"""Squared rotor speeds :math:`M^{-1} u` that produce the given inputs (unclipped), for a
    batch (:func:`unmix_one`).

    Parameters
    ----------
    inputs : ndarray, shape (B, 4)
        ``(u1, u_phi, u_theta, u_psi)`` [N, N m, N m, N m].
    thrust_coeff, torque_coeff, arm : ndarray, shape (B,)
        b [N s²], d [N m s²], l [m].

    Returns
    -------
    ndarray, shape (B, 4)
        :math:`\omega_i^2` [rad²/s²]; may be negative or above any limit.
    """
    return _batch(_unmix_rows, inputs, thrust_coeff, torque_coeff, arm)


def residual_speed(speed: np.ndarray) -> np.ndarray:
    r"""Residual rotor speed :math:`\Omega = \omega_1 - \omega_2 + \omega_3 - \omega_4` [rad/s].

    ``speed`` has shape (B, 4) [rad/s]; returns shape (B,).
    """
    return speed[:, 0] - speed[:, 1] + speed[:, 2] - speed[:, 3]
