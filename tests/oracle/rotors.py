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

import numpy as np

__all__ = ["RotorModel", "mix", "residual_speed", "unmix"]


def mix(
    speed_sq: np.ndarray, thrust_coeff: np.ndarray, torque_coeff: np.ndarray, arm: np.ndarray
) -> np.ndarray:
    r"""Inputs :math:`M\omega^2` from squared rotor speeds.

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
    w1, w2, w3, w4 = (speed_sq[:, i] for i in range(4))
    lb = arm * thrust_coeff
    out = np.empty_like(speed_sq, dtype=float)
    out[:, 0] = thrust_coeff * (w1 + w2 + w3 + w4)
    out[:, 1] = lb * (w4 - w2)
    out[:, 2] = lb * (w3 - w1)
    out[:, 3] = torque_coeff * (w1 - w2 + w3 - w4)
    return out


def unmix(
    inputs: np.ndarray, thrust_coeff: np.ndarray, torque_coeff: np.ndarray, arm: np.ndarray
) -> np.ndarray:
    r"""Squared rotor speeds :math:`M^{-1} u` that produce the given inputs (unclipped).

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
    collective = inputs[:, 0] / (4.0 * thrust_coeff)
    roll = inputs[:, 1] / (2.0 * arm * thrust_coeff)
    pitch = inputs[:, 2] / (2.0 * arm * thrust_coeff)
    yaw = inputs[:, 3] / (4.0 * torque_coeff)
    out = np.empty_like(inputs, dtype=float)
    out[:, 0] = collective - pitch + yaw
    out[:, 1] = collective - roll - yaw
    out[:, 2] = collective + pitch + yaw
    out[:, 3] = collective + roll - yaw
    return out


def residual_speed(speed: np.ndarray) -> np.ndarray:
    r"""Residual rotor speed :math:`\Omega = \omega_1 - \omega_2 + \omega_3 - \omega_4` [rad/s].

    ``speed`` has shape (B, 4) [rad/s]; returns shape (B,).
    """
    return speed[:, 0] - speed[:, 1] + speed[:, 2] - speed[:, 3]


class RotorModel:
    r"""Rotors of a batch of B vehicles: allocation, clipping and first-order lag.

    Parameters
    ----------
    thrust_coeff, torque_coeff, arm_length : array_like, shape (B,)
        b [N s²], d [N m s²], l [m], all > 0.
    max_speed : array_like, shape (B,)
        Top rotor speed :math:`\omega_{max}` [rad/s]; ``inf`` for no upper limit.
    time_constant : array_like, shape (B,)
        Motor time constant :math:`\tau_m` [s], >= 0 (0: no lag).

    Attributes
    ----------
    speed : ndarray, shape (B, 4)
        Rotor speeds at the start of the current step, :math:`\omega(t_k)` [rad/s].
    command : ndarray, shape (B, 4)
        Clipped speed command :math:`\omega_c` held over the current step [rad/s].
    saturated : ndarray of bool, shape (B,)
        Whether any rotor's command was clipped at the last :meth:`set_command`.
    """

    def __init__(
        self,
        thrust_coeff: np.ndarray,
        torque_coeff: np.ndarray,
        arm_length: np.ndarray,
        max_speed: np.ndarray,
        time_constant: np.ndarray,
    ):
        self.b = np.atleast_1d(np.asarray(thrust_coeff, dtype=float))
        self.d = np.atleast_1d(np.asarray(torque_coeff, dtype=float))
        self.l = np.atleast_1d(np.asarray(arm_length, dtype=float))
        self.max_speed = np.atleast_1d(np.asarray(max_speed, dtype=float))
        self.tau = np.atleast_1d(np.asarray(time_constant, dtype=float))
        n = self.b.shape[0]
        for name in ("d", "l", "max_speed", "tau"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"{name} needs one entry per vehicle ({n})")
        if np.any(self.b <= 0) or np.any(self.d <= 0) or np.any(self.l <= 0):
            raise ValueError("thrust_coeff, torque_coeff and arm_length must be positive")
        if np.any(self.max_speed <= 0) or np.any(self.tau < 0):
            raise ValueError("need max_speed > 0 and time_constant >= 0")
        self._max_sq = self.max_speed**2
        self._lagged = self.tau > 0.0
        # 1/tau with a harmless placeholder where there is no lag (those lanes never use it).
        self._rate = np.where(self._lagged, 1.0 / np.where(self._lagged, self.tau, 1.0), 0.0)
        self.speed = np.zeros((n, 4))
        self.command = np.zeros((n, 4))
        self.saturated = np.zeros(n, dtype=bool)
        self._started = False

    @property
    def has_lag(self) -> bool:
        """Whether any vehicle has a motor lag (inputs then vary within a step)."""
        return bool(self._lagged.any())

    def set_command(self, inputs: np.ndarray) -> None:
        """Take the commanded inputs (B, 4) of this sample: allocate, clip and hold.

        The first call of a run also sets the rotor speeds to the command (trimmed start).
        """
        wanted = unmix(inputs, self.b, self.d, self.l)
        clipped = np.clip(wanted, 0.0, self._max_sq[:, None])
        self.saturated = np.any(clipped != wanted, axis=1)
        self.command = np.sqrt(clipped)
        if not self._started:
            self.speed = self.command.copy()
            self._started = True

    def speed_at(self, s: float) -> np.ndarray:
        r"""Rotor speeds :math:`\omega(t_k + s)` within the current step [rad/s], (B, 4).

        Without lag this is the command for every :math:`s \ge 0`.
        """
        decay = np.where(self._lagged, np.exp(-self._rate * s), 0.0)[:, None]
        return self.command + (self.speed - self.command) * decay

    def inputs_at(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        """Actual inputs (B, 4) and residual speed Omega (B,) at ``t_k + s``."""
        speed = self.speed_at(s)
        return mix(speed * speed, self.b, self.d, self.l), residual_speed(speed)

    def advance(self, dt: float) -> None:
        """End the step: the speeds become :math:`\\omega(t_k + \\Delta t)`."""
        self.speed = self.speed_at(dt)
