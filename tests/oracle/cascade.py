r"""The cascaded structure shared by every attitude-based controller.

A controller sees a batch of L *lanes* (one simulated vehicle each) and returns the four inputs
``(u1, u_phi, u_theta, u_psi)`` for every lane at every control sample. The cascade is

1. the desired roll/pitch of this sample are the *state* of a critically damped command filter
   (zero-order hold: the raw command of sample k affects the filter from sample k+1 on), so all
   four channel errors are known before any channel law runs;
2. the channel law (FBL, SMC, FOSMC, ...) of :meth:`CascadedController.channel_inputs` turns
   the errors of z, phi, theta, psi into thrust and torques;
3. the position loop turns x/y errors and this sample's thrust into the raw roll/pitch command
   (the paper's small-angle inversion), clamped to the tilt limit, which feeds the filter.

Step 1 is a deliberate ordering: it lets a channel law evaluate its fractional operators for all
four channels in one call per sample, and it is exactly the exact (ZOH) discretisation of the
filter, not an approximation.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np

from quadsim.plant.model import PHI, PSI, THETA, VX, VY, VZ, P, Q, R, VehicleParams, X, Z

#: Channel order of every (L, 4) array: altitude, roll, pitch, yaw.
CHANNEL_NAMES = ("z", "phi", "theta", "psi")


@dataclass(frozen=True)
class ReferenceSample:
    """The reference of one sample for every lane (shapes (L, 3) and (L,))."""

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    yaw: np.ndarray
    yaw_rate: np.ndarray
    yaw_acc: np.ndarray


def euler_rates(state: np.ndarray) -> np.ndarray:
    r"""Euler angle rates :math:`\dot\eta = W(\phi,\theta)\,\omega`, shape (B, 3) [rad/s]."""
    phi, theta = state[:, PHI], state[:, THETA]
    p, q, r = state[:, P], state[:, Q], state[:, R]
    s_phi, c_phi = np.sin(phi), np.cos(phi)
    c_theta = np.cos(theta)
    qs_rc = q * s_phi + r * c_phi
    out = np.empty((state.shape[0], 3))
    out[:, 0] = p + qs_rc * np.tan(theta)
    out[:, 1] = q * c_phi - r * s_phi
    out[:, 2] = qs_rc / c_theta
    return out


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap to (-pi, pi]: a yaw error of 2 pi is no error."""
    return np.pi - np.mod(np.pi - angle, 2.0 * np.pi)


class CommandFilter:
    r"""Critically damped second-order filter, discretised exactly for a held input.

    .. math:: \ddot x_f = \omega^2 (r - x_f) - 2\omega\,\dot x_f

    gives the desired angle and its first two derivatives without differencing. With
    :math:`a = \omega h`, the ZOH transition over one step h is
    :math:`\Phi = e^{-a}\begin{pmatrix}1+a & h\\ -\omega a & 1-a\end{pmatrix}`,
    :math:`\Gamma = (1 - e^{-a}(1+a),\; \omega a e^{-a})^T`.

    Parameters
    ----------
    bandwidth : ndarray, shape (L,)
        Natural frequency omega [rad/s].
    dt : float
        Sample time h [s].
    n_signals : int
        Number of filtered signals per lane (2: roll and pitch).
    """

    def __init__(self, bandwidth: np.ndarray, dt: float, n_signals: int):
        w = np.asarray(bandwidth, dtype=float)[:, None]
        a = w * dt
        decay = np.exp(-a)
        self._w2 = w * w
        self._w2x = 2.0 * w
        self._phi = (decay * (1 + a), decay * dt, -decay * w * a, decay * (1 - a))
        self._gamma = (1.0 - decay * (1 + a), w * a * decay)
        self.value = np.zeros((w.shape[0], n_signals))
        self.rate = np.zeros_like(self.value)

    def reset(self, value: np.ndarray) -> None:
        self.value[...] = value
        self.rate[...] = 0.0

    def acceleration(self, command: np.ndarray) -> np.ndarray:
        """Second derivative of the filter output while ``command`` is held."""
        return self._w2 * (command - self.value) - self._w2x * self.rate

    def update(self, command: np.ndarray) -> None:
        """Advance one step with ``command`` held over it."""
        p11, p12, p21, p22 = self._phi
        g1, g2 = self._gamma
        value = p11 * self.value + p12 * self.rate + g1 * command
        self.rate = p21 * self.value + p22 * self.rate + g2 * command
        self.value = value


class CascadedController(abc.ABC):
    """Outer position loop + command filter + a channel law for z, roll, pitch, yaw.

    Subclasses implement :meth:`channel_inputs`; this class does the bookkeeping.

    Parameters
    ----------
    specs : list of controller specs
        One spec per lane (all of this controller's type).
    design : VehicleParams
        Design model per lane (the hats of the control laws).
    dt : float
        Sample time [s].
    n_steps : int
        Number of samples of the run (fractional operators preallocate for it).
    """

    kind: str = ""

    def __init__(self, specs: list, design: VehicleParams, dt: float, n_steps: int, **options):
        self.n_lanes = len(specs)
        self.design = design
        self.dt = dt
        self.n_steps = n_steps
        outer = [s.outer for s in specs]
        self.kp_xy = np.array([o.kp for o in outer])
        self.kd_xy = np.array([o.kd for o in outer])
        self.tilt_limit = np.deg2rad([o.tilt_limit_deg for o in outer])
        self.cos_guard = np.cos(np.deg2rad([s.singularity_limit_deg for s in specs]))
        self.filter = CommandFilter(np.array([o.filter_bandwidth for o in outer]), dt, 2)
        self._command = np.zeros((self.n_lanes, 2))
        #: Per-sample diagnostics of the last :meth:`compute`, each shape (L,).
        self.diagnostics: dict[str, np.ndarray] = {}

    @staticmethod
    def per_channel(specs: list, field: str) -> np.ndarray:
        """Gains of one per-channel field as an (L, 4) array."""
        return np.array([getattr(s, field).as_tuple() for s in specs], dtype=float)

    def reset(self, state: np.ndarray) -> None:
        """Start a run: the filter rests at the initial attitude."""
        self._command[...] = state[:, PHI : THETA + 1]
        self.filter.reset(self._command)

    @abc.abstractmethod
    def channel_inputs(
        self,
        error: np.ndarray,
        error_rate: np.ndarray,
        desired_acc: np.ndarray,
        state: np.ndarray,
        attitude_rates: np.ndarray,
        cos_tilt: np.ndarray,
    ) -> np.ndarray:
        """Thrust and torques, shape (L, 4), from the channel errors.

        Parameters
        ----------
        error, error_rate, desired_acc : ndarray, shape (L, 4)
            e = reference - measured, its rate and the reference's second derivative for the
            channels (z, phi, theta, psi) [m, m/s, m/s^2; rad, rad/s, rad/s^2].
        state : ndarray, shape (L, 12)
        attitude_rates : ndarray, shape (L, 3)
            Euler angle rates of the measured state [rad/s].
        cos_tilt : ndarray, shape (L,)
            cos(phi) cos(theta), already floored by the singularity guard.
        """

    def compute(self, state: np.ndarray, ref: ReferenceSample) -> np.ndarray:
        """Inputs (L, 4) for this sample; advances the controller's internal state."""
        filt = self.filter
        desired_att_acc = filt.acceleration(self._command)
        eta_rates = euler_rates(state)

        error = np.empty((self.n_lanes, 4))
        error_rate = np.empty_like(error)
        desired_acc = np.empty_like(error)
        error[:, 0] = ref.pos[:, 2] - state[:, Z]
        error_rate[:, 0] = ref.vel[:, 2] - state[:, VZ]
        desired_acc[:, 0] = ref.acc[:, 2]
        error[:, 1:3] = filt.value - state[:, PHI : THETA + 1]
        error_rate[:, 1:3] = filt.rate - eta_rates[:, 0:2]
        desired_acc[:, 1:3] = desired_att_acc
        error[:, 3] = wrap_angle(ref.yaw - state[:, PSI])
        error_rate[:, 3] = ref.yaw_rate - eta_rates[:, 2]
        desired_acc[:, 3] = ref.yaw_acc

        cos_tilt_raw = np.cos(state[:, PHI]) * np.cos(state[:, THETA])
        guard = cos_tilt_raw < self.cos_guard
        cos_tilt = np.where(guard, self.cos_guard, cos_tilt_raw)

        inputs = self.channel_inputs(error, error_rate, desired_acc, state, eta_rates, cos_tilt)

        # Position loop: desired horizontal acceleration -> roll/pitch for this thrust.
        m_hat = self.design.mass
        drag_over_m = self.design.drag[:, :2] / m_hat[:, None]
        pos_err = ref.pos[:, :2] - state[:, X : X + 2]
        vel_err = ref.vel[:, :2] - state[:, VX : VY + 1]
        accel = (
            ref.acc[:, :2]
            + drag_over_m * state[:, VX : VY + 1]
            + self.kp_xy[:, None] * pos_err
            + self.kd_xy[:, None] * vel_err
        )
        # A vanishing or negative thrust cannot tilt the vehicle usefully; floor it so the
        # inversion stays finite (the tilt clamp then bounds the command).
        thrust = np.maximum(inputs[:, 0], 1e-3 * m_hat * self.design.gravity)
        c_psi, s_psi = np.cos(state[:, PSI]), np.sin(state[:, PSI])
        scale = m_hat / thrust
        theta_cmd = scale * (accel[:, 0] * c_psi + accel[:, 1] * s_psi)
        phi_cmd = scale * (accel[:, 0] * s_psi - accel[:, 1] * c_psi)
        limit = self.tilt_limit
        self._command[:, 0] = np.clip(phi_cmd, -limit, limit)
        self._command[:, 1] = np.clip(theta_cmd, -limit, limit)

        self.diagnostics = {
            "phi_d": filt.value[:, 0].copy(),
            "theta_d": filt.value[:, 1].copy(),
            "guard": guard,
        }
        filt.update(self._command)
        return inputs


def rotational_drift(state: np.ndarray, design: VehicleParams) -> np.ndarray:
    r"""Design-model body angular acceleration without torques, :math:`\hat f(\omega)`, (L, 3).

    ``(I_y - I_z) q r - K_r p`` over ``I_x`` and its cyclic counterparts (no rotor term: the
    design model has no rotor speed measurement).
    """
    p, q, r = state[:, P], state[:, Q], state[:, R]
    ix, iy, iz = design.inertia[:, 0], design.inertia[:, 1], design.inertia[:, 2]
    kr = design.rot_drag
    out = np.empty((state.shape[0], 3))
    out[:, 0] = ((iy - iz) * q * r - kr[:, 0] * p) / ix
    out[:, 1] = ((iz - ix) * p * r - kr[:, 1] * q) / iy
    out[:, 2] = ((ix - iy) * p * q - kr[:, 2] * r) / iz
    return out
