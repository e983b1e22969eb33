r"""Reference trajectories for quadrotor tracking experiments.

A trajectory maps sample times ``t`` (s) to a desired position :math:`p_d(t) \in \mathbb{R}^3`
(m, world frame, z up), its velocity and acceleration, and a desired yaw :math:`\psi_d(t)`
(rad) with its rate and acceleration. Every derivative is evaluated in closed form, so
``vel`` and ``acc`` are the exact derivatives of ``pos`` (and ``yaw_rate``, ``yaw_acc`` of
``yaw``) wherever the reference is smooth; nothing is differentiated numerically.

Conventions
-----------
* Step-like references are right-continuous: at the switch instant the reference already has
  its new value, matching the half-open hold intervals ``[t_start, t_end)`` of
  :class:`StepSegment`.
* An ideal step has zero velocity and acceleration everywhere (its derivative is a Dirac
  impulse, which a tracking controller cannot use); this is how the source paper's figures
  show the square reference.
* Yaw is continuous (never wrapped to :math:`(-\pi, \pi]`), so a tangent-following yaw on a
  circle grows without bound; controllers are expected to wrap the yaw *error*.
* Times before a trajectory's start and after its end hold the first and last value with zero
  derivatives.

The classes here are plain numerics; their validated, serialisable configurations live in
:mod:`quadsim.schema.trajectory`.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "Reference",
    "StepSegment",
    "Trajectory",
    "SetpointSequence",
    "Hover",
    "Square",
    "Circle",
    "FigureEight",
    "Waypoints",
    "minimum_jerk",
]


@dataclass(frozen=True)
class Reference:
    """Reference samples at times t (shape (T,)). Units: m, m/s, m/s^2, rad, rad/s, rad/s^2.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Sample times [s].
    pos, vel, acc : ndarray, shape (T, 3)
        Desired position [m], velocity [m/s] and acceleration [m/s^2]; columns x, y, z (z up).
    yaw, yaw_rate, yaw_acc : ndarray, shape (T,)
        Desired yaw [rad] (continuous, not wrapped), its rate [rad/s] and acceleration
        [rad/s^2].
    """

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    yaw: np.ndarray
    yaw_rate: np.ndarray
    yaw_acc: np.ndarray


@dataclass(frozen=True)
class StepSegment:
    """A hold segment of a step-like reference: over [t_start, t_end) the reference of `axis`
    holds `final`, having jumped/moved from `initial` (used for overshoot/settling metrics).

    Attributes
    ----------
    axis : int
        0 = x, 1 = y, 2 = z.
    t_start : float
        When the step (or the smoothed transition) begins [s].
    t_end : float
        When the next change of this axis begins, or the run duration [s].
    initial, final : float
        Reference value of `axis` before and after the step [m].
    """

    axis: int
    t_start: float
    t_end: float
    initial: float
    final: float


class Trajectory(abc.ABC):
    """A reference trajectory, evaluated in closed form and vectorised over time."""

    @abc.abstractmethod
    def evaluate(self, t: ArrayLike) -> Reference:
        """Sample the reference.

        Parameters
        ----------
        t : array_like, shape (T,) or scalar
            Sample times [s].

        Returns
        -------
        Reference
            Position, yaw and their first two time derivatives at `t`.
        """

    def step_segments(self, duration: float) -> list[StepSegment]:
        """Hold segments of a step-like reference within ``[0, duration)``.

        Parameters
        ----------
        duration : float
            Run duration [s]; segments starting at or after it are dropped and the last
            segment of each axis ends at it.

        Returns
        -------
        list of StepSegment
            Sorted by start time then axis; empty for references that are not step-like.
        """
        return []


def minimum_jerk(u: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Minimum-jerk (quintic) rest-to-rest blend and its derivatives.

    .. math::
        \sigma(u) = 10 u^3 - 15 u^4 + 6 u^5, \qquad u \in [0, 1],

    the unique quintic with :math:`\sigma(0) = 0`, :math:`\sigma(1) = 1` and zero first and
    second derivatives at both ends (Flash & Hogan, 1985). `u` is clipped to ``[0, 1]``, so the
    blend holds 0 before and 1 after with zero derivatives, and the result is C2 everywhere.

    Parameters
    ----------
    u : array_like
        Normalised time :math:`u = (t - t_0) / T`.

    Returns
    -------
    sigma, dsigma, d2sigma : ndarray
        :math:`\sigma`, :math:`d\sigma/du` and :math:`d^2\sigma/du^2` at the clipped `u`
        (derivatives with respect to `u`; divide by `T` and `T**2` for time derivatives).
    """
    x = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    sigma = x**3 * (10.0 + x * (-15.0 + 6.0 * x))
    dsigma = 30.0 * x**2 * (1.0 - x) ** 2
    d2sigma = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)
    return sigma, dsigma, d2sigma


def _times(t: ArrayLike) -> np.ndarray:
    t = np.atleast_1d(np.asarray(t, dtype=float))
    if t.ndim != 1:
        raise ValueError(f"t must be a scalar or 1-D array, got shape {t.shape}")
    return t


def _constant_yaw(t: np.ndarray, yaw: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.full_like(t, yaw), np.zeros_like(t), np.zeros_like(t)


def _ramped_clock(t: np.ndarray, ramp_time: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Warped time s(t) whose rate rises from 0 to 1 along a minimum-jerk blend.

    With :math:`\dot s = \sigma(t / T_r)`, a periodic path traversed as :math:`f(s(t))` starts
    at rest and reaches its nominal speed at :math:`T_r` with continuous acceleration;
    afterwards :math:`s = t - T_r / 2`. Integrating :math:`\sigma` gives
    :math:`s = T_r (5u^4/2 - 3u^5 + u^6)` during the ramp. ``ramp_time == 0`` gives s = t.
    For t < 0 the clock stays at s = 0.
    """
    if ramp_time == 0.0:
        return t.copy(), np.ones_like(t), np.zeros_like(t)
    u = np.clip(t / ramp_time, 0.0, 1.0)
    s = ramp_time * u**4 * (2.5 + u * (-3.0 + u)) + np.maximum(t - ramp_time, 0.0)
    sigma, dsigma, _ = minimum_jerk(u)
    return s, sigma, dsigma / ramp_time


class SetpointSequence(Trajectory):
    r"""Piecewise-constant setpoints joined by ideal steps or minimum-jerk transitions.

    The position is `initial` for :math:`t < t_1` and ``setpoints[i]`` from
    ``switch_times[i]`` on. With a transition time :math:`T > 0` each change is spread over
    :math:`[t_i, t_i + T]`:

    .. math::
        p(t) = p_0 + \sum_i (p_i - p_{i-1})\, \sigma\!\left(\frac{t - t_i}{T}\right),

    with :math:`\sigma` from :func:`minimum_jerk`, so pos, vel and acc are continuous and exact
    derivatives of each other. With :math:`T = 0` the steps are ideal (vel = acc = 0).

    Parameters
    ----------
    initial : array_like, shape (3,)
        Position before the first switch [m].
    switch_times : array_like, shape (N,)
        Strictly increasing switch times [s].
    setpoints : array_like, shape (N, 3)
        Position held from each switch time on [m].
    yaw : float, optional
        Constant desired yaw [rad].
    transition_time : float, optional
        Duration of each smoothed transition [s]; 0 for ideal steps. When it exceeds the gap
        between two switches the transitions overlap and still sum exactly, but the hold
        segments then no longer reach their final value.
    """

    def __init__(
        self,
        initial: ArrayLike,
        switch_times: ArrayLike,
        setpoints: ArrayLike,
        yaw: float = 0.0,
        transition_time: float = 0.0,
    ) -> None:
        self.initial = np.asarray(initial, dtype=float).reshape(3)
        self.switch_times = np.atleast_1d(np.asarray(switch_times, dtype=float))
        self.setpoints = np.asarray(setpoints, dtype=float).reshape(-1, 3)
        if self.switch_times.shape != (self.setpoints.shape[0],):
            raise ValueError("switch_times and setpoints must have the same length")
        if np.any(np.diff(self.switch_times) <= 0.0):
            raise ValueError("switch_times must be strictly increasing")
        if transition_time < 0.0:
            raise ValueError("transition_time must be >= 0")
        self.yaw = float(yaw)
        self.transition_time = float(transition_time)

    def _values(self) -> np.ndarray:
        """Positions before and after every switch, shape (N + 1, 3)."""
        return np.vstack([self.initial, self.setpoints])

    def evaluate(self, t: ArrayLike) -> Reference:
        t = _times(t)
        jumps = np.diff(self._values(), axis=0)  # (N, 3)
        elapsed = t[:, None] - self.switch_times[None, :]  # (T, N)
        if self.transition_time == 0.0:
            pos = self.initial + (elapsed >= 0.0).astype(float) @ jumps
            vel = np.zeros_like(pos)
            acc = np.zeros_like(pos)
        else:
            duration = self.transition_time
            sigma, dsigma, d2sigma = minimum_jerk(elapsed / duration)
            pos = self.initial + sigma @ jumps
            vel = (dsigma / duration) @ jumps
            # Divided twice, not by duration**2, which overflows (T > 1e154 s) or underflows
            # to zero (T < 1e-154 s) where the quotient itself is representable.
            acc = (d2sigma / duration / duration) @ jumps
        return Reference(t, pos, vel, acc, *_constant_yaw(t, self.yaw))

    def step_segments(self, duration: float) -> list[StepSegment]:
        values = self._values()
        segments = []
        for axis in range(3):
            # A switch that leaves this axis unchanged is not a step of this axis; skipping it
            # both merges holds and avoids a zero step size in overshoot percentages.
            changes = [
                i for i in range(len(self.switch_times)) if values[i + 1, axis] != values[i, axis]
            ]
            ends = [float(self.switch_times[i]) for i in changes[1:]] + [np.inf]
            for i, t_next in zip(changes, ends[: len(changes)], strict=True):
                t_start = float(self.switch_times[i])
                if t_start >= duration:
                    break
                segments.append(
                    StepSegment(
                        axis=axis,
                        t_start=t_start,
                        t_end=min(t_next, float(duration)),
                        initial=float(values[i, axis]),
                        final=float(values[i + 1, axis]),
                    )
                )
        return sorted(segments, key=lambda s: (s.t_start, s.axis))


class Hover(SetpointSequence):
    """Hold a position and yaw, optionally stepping to a second position (step response).

    Parameters
    ----------
    position : array_like, shape (3,)
        Hover position [m].
    yaw : float, optional
        Constant desired yaw [rad].
    step_position : array_like, shape (3,), optional
        Position commanded from `step_time` on [m]; None for a pure hover.
    step_time : float, optional
        Time of the step [s].
    transition_time : float, optional
        0 for an ideal step, else the duration of a minimum-jerk transition [s].
    """

    def __init__(
        self,
        position: ArrayLike,
        yaw: float = 0.0,
        step_position: ArrayLike | None = None,
        step_time: float = 0.0,
        transition_time: float = 0.0,
    ) -> None:
        if step_position is None:
            super().__init__(position, [], np.empty((0, 3)), yaw, transition_time)
        else:
            steps = np.asarray(step_position, dtype=float).reshape(1, 3)
            super().__init__(position, [step_time], steps, yaw, transition_time)


class Square(SetpointSequence):
    """The source paper's square reference: climb, then the four corners of a square.

    Starting at ``start = (x0, y0, z0)``, the reference climbs to `altitude` at `t_climb`, then
    every `hold` seconds moves to the next corner ``(x0, y0) + side * c`` with
    ``c = (1, 0), (1, 1), (0, 1), (0, 0)``, and holds the last one. Each move changes exactly
    one axis, so every hold segment is a single-axis step response.

    Parameters
    ----------
    start : array_like, shape (3,), optional
        Initial position [m].
    altitude : float, optional
        Altitude of the square [m].
    t_climb : float, optional
        Time of the climb [s].
    side : float, optional
        Side length of the square [m]; negative mirrors it.
    hold : float, optional
        Time between consecutive changes [s].
    yaw : float, optional
        Constant desired yaw [rad].
    transition_time : float, optional
        0 for ideal steps (the paper's figures), else the duration of each minimum-jerk
        transition [s].
    """

    corners = np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]])

    def __init__(
        self,
        start: ArrayLike = (0.0, 0.0, 0.0),
        altitude: float = 7.0,
        t_climb: float = 1.0,
        side: float = 2.0,
        hold: float = 10.0,
        yaw: float = 0.0,
        transition_time: float = 0.0,
    ) -> None:
        start = np.asarray(start, dtype=float).reshape(3)
        if hold <= 0.0:
            raise ValueError("hold must be > 0")
        setpoints = np.empty((5, 3))
        setpoints[:, 2] = altitude
        setpoints[0, :2] = start[:2]
        setpoints[1:, :2] = start[:2] + side * self.corners
        switch_times = t_climb + hold * np.arange(5)
        super().__init__(start, switch_times, setpoints, yaw, transition_time)


class Circle(Trajectory):
    r"""Circle (helix when ``climb_rate != 0``) in the horizontal plane.

    .. math::
        \theta(t) = \theta_0 \pm \omega s(t), \quad
        p(t) = \begin{pmatrix} c_x + R\cos\theta \\ c_y + R\sin\theta \\
        z_0 + \dot z\, s(t) \end{pmatrix}, \quad \omega = 2\pi / P,

    where s(t) = t, or with ``ramp_time > 0`` a warped clock whose rate rises from 0 to 1 along
    a minimum-jerk blend over the ramp (the reference then starts at rest with continuous
    acceleration, and afterwards lags the unramped one by half the ramp time). After the ramp
    the speed is :math:`\sqrt{(R\omega)^2 + \dot z^2}` and the horizontal acceleration is
    centripetal, :math:`R\omega^2`.

    Parameters
    ----------
    radius : float
        R [m], > 0.
    period : float
        P, time per revolution [s], > 0.
    center : array_like, shape (2,), optional
        (c_x, c_y) [m].
    altitude : float, optional
        z_0, altitude at the start [m].
    climb_rate : float, optional
        :math:`\dot z` [m/s]; nonzero gives a helix.
    phase : float, optional
        :math:`\theta_0`, polar angle of the start point about the center [rad].
    clockwise : bool, optional
        Direction seen from above (z up); counter-clockwise by default.
    yaw_mode : {"fixed", "tangent"}, optional
        "fixed" holds `yaw`; "tangent" points the nose along the horizontal velocity,
        :math:`\psi = \theta \pm \pi/2` (continuous, unwrapped), plus `yaw` as an offset.
    yaw : float, optional
        Fixed yaw, or offset from the tangent heading [rad].
    ramp_time : float, optional
        Duration of the smooth start [s]; 0 starts at full speed.
    """

    def __init__(
        self,
        radius: float,
        period: float,
        center: ArrayLike = (0.0, 0.0),
        altitude: float = 7.0,
        climb_rate: float = 0.0,
        phase: float = 0.0,
        clockwise: bool = False,
        yaw_mode: Literal["fixed", "tangent"] = "fixed",
        yaw: float = 0.0,
        ramp_time: float = 0.0,
    ) -> None:
        if radius <= 0.0 or period <= 0.0 or ramp_time < 0.0:
            raise ValueError("need radius > 0, period > 0 and ramp_time >= 0")
        if yaw_mode not in ("fixed", "tangent"):
            raise ValueError(f"yaw_mode must be 'fixed' or 'tangent', got {yaw_mode!r}")
        self.radius = float(radius)
        self.period = float(period)
        self.center = np.asarray(center, dtype=float).reshape(2)
        self.altitude = float(altitude)
        self.climb_rate = float(climb_rate)
        self.phase = float(phase)
        self.clockwise = bool(clockwise)
        self.yaw_mode = yaw_mode
        self.yaw = float(yaw)
        self.ramp_time = float(ramp_time)

    @property
    def angular_speed(self) -> float:
        r"""Signed angular speed :math:`\pm 2\pi / P` [rad/s] (negative when clockwise)."""
        return (-1.0 if self.clockwise else 1.0) * 2.0 * np.pi / self.period

    def evaluate(self, t: ArrayLike) -> Reference:
        t = _times(t)
        s, ds, d2s = _ramped_clock(t, self.ramp_time)
        omega = self.angular_speed
        theta, dtheta, d2theta = self.phase + omega * s, omega * ds, omega * d2s
        radial = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        tangential = np.stack([-np.sin(theta), np.cos(theta)], axis=-1)
        r = self.radius
        pos = np.column_stack([self.center + r * radial, self.altitude + self.climb_rate * s])
        vel = np.column_stack([r * dtheta[:, None] * tangential, self.climb_rate * ds])
        acc = np.column_stack(
            [
                r * d2theta[:, None] * tangential - r * dtheta[:, None] ** 2 * radial,
                self.climb_rate * d2s,
            ]
        )
        if self.yaw_mode == "tangent":
            # The tangential unit vector (-sin θ, cos θ) has heading θ + π/2; clockwise
            # motion runs against it.
            heading_offset = -np.pi / 2 if self.clockwise else np.pi / 2
            yaw = (theta + heading_offset + self.yaw, dtheta, d2theta)
        else:
            yaw = _constant_yaw(t, self.yaw)
        return Reference(t, pos, vel, acc, *yaw)


class FigureEight(Trajectory):
    r"""Figure-eight: a 1:2 Lissajous curve in the horizontal plane at constant altitude.

    .. math::
        \theta = 2\pi s(t) / P, \quad x = c_x + a \sin\theta, \quad
        y = c_y + b \sin 2\theta, \quad z = z_0,

    so the curve satisfies :math:`((y - c_y)/b)^2 = 4u^2(1 - u^2)` with
    :math:`u = (x - c_x)/a`, and crosses itself at the center. s(t) is the clock of
    :class:`Circle` (optionally ramped for a start at rest). Yaw is fixed: a tangent heading
    would sweep through more than a full turn per lobe and need wrapping.

    Parameters
    ----------
    amplitude_x, amplitude_y : float
        a and b, half-widths of the eight along x and y [m], > 0.
    period : float
        P, time for one full eight [s], > 0.
    center : array_like, shape (2,), optional
        (c_x, c_y) [m].
    altitude : float, optional
        z_0 [m].
    yaw : float, optional
        Constant desired yaw [rad].
    ramp_time : float, optional
        Duration of the smooth start [s]; 0 starts at full speed.
    """

    def __init__(
        self,
        amplitude_x: float,
        amplitude_y: float,
        period: float,
        center: ArrayLike = (0.0, 0.0),
        altitude: float = 7.0,
        yaw: float = 0.0,
        ramp_time: float = 0.0,
    ) -> None:
        if min(amplitude_x, amplitude_y, period) <= 0.0 or ramp_time < 0.0:
            raise ValueError("need amplitudes > 0, period > 0 and ramp_time >= 0")
        self.amplitude_x = float(amplitude_x)
        self.amplitude_y = float(amplitude_y)
        self.period = float(period)
        self.center = np.asarray(center, dtype=float).reshape(2)
        self.altitude = float(altitude)
        self.yaw = float(yaw)
        self.ramp_time = float(ramp_time)

    def evaluate(self, t: ArrayLike) -> Reference:
        t = _times(t)
        s, ds, d2s = _ramped_clock(t, self.ramp_time)
        omega = 2.0 * np.pi / self.period
        theta, dtheta, d2theta = omega * s, omega * ds, omega * d2s
        # Harmonic k of amplitude A: d/dt A sin kθ = A k cos kθ θ',
        # d²/dt² = A k (cos kθ θ'' - k sin kθ θ'²).
        a, b = self.amplitude_x, self.amplitude_y
        zeros = np.zeros_like(t)
        pos = np.column_stack(
            [
                self.center[0] + a * np.sin(theta),
                self.center[1] + b * np.sin(2 * theta),
                np.full_like(t, self.altitude),
            ]
        )
        vel = np.column_stack(
            [a * np.cos(theta) * dtheta, 2 * b * np.cos(2 * theta) * dtheta, zeros]
        )
        acc = np.column_stack(
            [
                a * (np.cos(theta) * d2theta - np.sin(theta) * dtheta**2),
                2 * b * (np.cos(2 * theta) * d2theta - 2 * np.sin(2 * theta) * dtheta**2),
                zeros,
            ]
        )
        return Reference(t, pos, vel, acc, *_constant_yaw(t, self.yaw))


class Waypoints(Trajectory):
    """Interpolation through timed waypoints, holding the first/last one outside their span.

    Interpolation methods (applied to x, y, z and yaw alike):

    ``"linear"``
        Piecewise linear: the velocity is piecewise constant (the slope of the current
        interval, right-continuous at knots) and the acceleration is zero, although the true
        derivative of the velocity is a train of impulses at the knots.
    ``"cubic"``
        C2 cubic spline with clamped (zero) velocity at the first and last knot
        (:class:`scipy.interpolate.CubicSpline`, ``bc_type="clamped"``). The acceleration
        generally jumps to zero at the last knot when the hold begins.
    ``"quintic"``
        C4 quintic spline with zero velocity *and* acceleration at both ends
        (:func:`scipy.interpolate.make_interp_spline`, k = 5), so the reference including the
        holds is C2. With two knots it is exactly the minimum-jerk blend.

    Parameters
    ----------
    times : array_like, shape (N,)
        Strictly increasing knot times [s], N >= 2.
    positions : array_like, shape (N, 3)
        Knot positions [m].
    yaw : float or array_like of shape (N,), optional
        Constant yaw, or yaw at each knot [rad] (interpolated as given, i.e. unwrapped).
    interpolation : {"linear", "cubic", "quintic"}, optional
    """

    def __init__(
        self,
        times: ArrayLike,
        positions: ArrayLike,
        yaw: float | Sequence[float] | np.ndarray = 0.0,
        interpolation: Literal["linear", "cubic", "quintic"] = "cubic",
    ) -> None:
        self.times = np.asarray(times, dtype=float).reshape(-1)
        self.positions = np.asarray(positions, dtype=float).reshape(-1, 3)
        n = self.times.size
        if n < 2 or self.positions.shape[0] != n:
            raise ValueError("need at least two knots and one position per knot time")
        if np.any(np.diff(self.times) <= 0.0):
            raise ValueError("knot times must be strictly increasing")
        self.yaw = np.broadcast_to(np.asarray(yaw, dtype=float), (n,)).copy()
        self.interpolation = interpolation
        knots = np.column_stack([self.positions, self.yaw])  # (N, 4): x, y, z, yaw
        if interpolation == "linear":
            self._slopes = np.diff(knots, axis=0) / np.diff(self.times)[:, None]
        elif interpolation == "cubic":
            # Imported here: scipy.interpolate is a quarter of a second of every command's
            # start-up, and only waypoint trajectories need it.
            from scipy.interpolate import CubicSpline

            self._spline = CubicSpline(self.times, knots, axis=0, bc_type="clamped")
        elif interpolation == "quintic":
            from scipy.interpolate import make_interp_spline

            at_rest = [(1, np.zeros(4)), (2, np.zeros(4))]
            self._spline = make_interp_spline(self.times, knots, k=5, bc_type=(at_rest, at_rest))
        else:
            raise ValueError(f"unknown interpolation {interpolation!r}")
        self._knots = knots

    def evaluate(self, t: ArrayLike) -> Reference:
        t = _times(t)
        t0, t_last = self.times[0], self.times[-1]
        # Right-continuous holds: derivatives are zero outside [t0, t_last).
        moving = ((t >= t0) & (t < t_last))[:, None]
        if self.interpolation == "linear":
            value = np.column_stack([np.interp(t, self.times, k) for k in self._knots.T])
            last_interval = self.times.size - 2
            interval = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, last_interval)
            rate = np.where(moving, self._slopes[interval], 0.0)
            rate2 = np.zeros_like(rate)
        else:
            tc = np.clip(t, t0, t_last)
            value = self._spline(tc)
            rate = np.where(moving, self._spline(tc, 1), 0.0)
            rate2 = np.where(moving, self._spline(tc, 2), 0.0)
        return Reference(
            t, value[:, :3], rate[:, :3], rate2[:, :3], value[:, 3], rate[:, 3], rate2[:, 3]
        )
