r"""Wind models: Dryden turbulence (MIL-F-8785C, low altitude) and ``1 - cos`` discrete gusts.

Wind acts on the vehicle through drag on the air-relative velocity :math:`v - v_{wind}`
(:func:`quadsim.plant.model.state_derivative`); this module only produces :math:`v_{wind}(t)`.

Dryden spectra and the :math:`\pi` convention
---------------------------------------------
MIL-F-8785C gives the turbulence velocity spectra as **one-sided** densities over the temporal
frequency :math:`\omega \in [0, \infty)` [rad/s], normalised so that
:math:`\sigma^2 = \int_0^\infty \Phi(\omega)\,d\omega`. With the frozen-turbulence (Taylor)
assumption a spatial frequency :math:`\Omega` [rad/m] is seen at :math:`\omega = V\Omega`:

.. math::

    \Phi_u(\omega) &= \sigma_u^2 \frac{2 L_u}{\pi V} \frac{1}{1 + (L_u \omega / V)^2} \\
    \Phi_{v,w}(\omega) &= \sigma^2 \frac{L}{\pi V}
        \frac{1 + 3 (L \omega / V)^2}{\left(1 + (L \omega / V)^2\right)^2}

We drive shaping filters with **unit-intensity** continuous white noise :math:`n(t)`,
:math:`E[n(t) n(t+\tau)] = \delta(\tau)` (two-sided density 1 over
:math:`\omega \in (-\infty, \infty)`). The output's two-sided density is then
:math:`|H(j\omega)|^2`, and the one-sided MIL density is
:math:`\Phi(\omega) = 2 |H|^2 / (2\pi) = |H(j\omega)|^2 / \pi`, which gives, with
:math:`T = L / V`,

.. math::

    H_u(s) = \sigma_u \sqrt{2 T} \frac{1}{1 + T s}, \qquad
    H_{v,w}(s) = \sigma \sqrt{T} \frac{1 + \sqrt 3\, T s}{(1 + T s)^2}.

(The frequently quoted :math:`\sigma\sqrt{2L/(\pi V)}` gains belong to noise of density
:math:`\pi`; mixing the two conventions is the classic factor-:math:`\sqrt\pi` error.) In Hz,
the one-sided density that :func:`scipy.signal.welch` estimates is
:math:`G(f) = 2 |H(j 2\pi f)|^2`.

Exact discretisation
--------------------
Each filter is written as a state space :math:`\dot x = A x + B n`, :math:`y = C x` (all three
are strictly proper). Over a sample time :math:`h` the sampled state obeys exactly
:math:`x_{k+1} = \Phi x_k + q_k` with :math:`\Phi = e^{A h}` and independent Gaussian
:math:`q_k \sim N(0, Q_d)`, :math:`Q_d = \int_0^h e^{A s} B B^T e^{A^T s} ds`, computed with Van
Loan's matrix exponential (Van Loan, *IEEE TAC* 23, 1978). This is the distribution of the
continuous process at the sample instants, with no discretisation error at any dt; as
:math:`h \to 0`, :math:`Q_d \to B B^T h`, i.e. the noise per step scales with :math:`\sqrt h`,
the same as a zero-order-held input noise of standard deviation :math:`1/\sqrt h`. The first
state is drawn from the stationary covariance (the Lyapunov solution), so the wind is
stationary from t = 0 instead of ramping up from rest.

Low-altitude parameters (MIL-F-8785C, h in ft, 10 ft <= h <= 1000 ft)
----------------------------------------------------------------------
:math:`L_w = h`, :math:`L_u = L_v = h / (0.177 + 0.000823 h)^{1.2}`,
:math:`\sigma_w = 0.1\,W_{20}`,
:math:`\sigma_u = \sigma_v = \sigma_w / (0.177 + 0.000823 h)^{0.4}`, with the wind speed at
20 ft :math:`W_{20}` = 15 kt (light), 30 kt (moderate), 45 kt (severe). MIL-HDBK-1797 writes
the same spectra with :math:`L_w = h/2`, :math:`L_v = L_u/2` and :math:`2L` in the formulas; it
is the same turbulence. The u axis is along the horizontal mean wind (the x axis if there is
none), v is horizontal and perpendicular to it, w is vertical (up).

Airspeed floor near hover
-------------------------
Taylor's hypothesis converts space to time with the airspeed V; a hovering vehicle in calm air
has :math:`V \to 0`, which would freeze the turbulence (correlation time
:math:`L/V \to \infty`). Real eddies of size L decay on their turnover time
:math:`L/\sigma`, so the speed used by the filters is floored at :math:`\sigma_u` by default:
the correlation time never exceeds the turnover time of the largest eddies. The floor is a
modelling choice, stated in every run's resolved scenario (``airspeed_floor``).

Random streams
--------------
The turbulence of a run is drawn from the stream named :data:`quadsim.foundation.streams.TURBULENCE`
under the scenario's ``seed`` (:func:`quadsim.foundation.streams.stream_seed_sequence`), and from
nothing else: runs with the same seed see the same white noise whatever their mass, gains,
controllers, batch or position in it (common random numbers), and the same turbulence wherever their
Dryden filters agree. Gusts are deterministic. See ``docs/random_streams.md``.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import numpy as np

from ..foundation.streams import TURBULENCE, RunNormals, stream_seed_sequence

__all__ = [
    "FT",
    "KNOT",
    "W20_KNOTS",
    "DrydenTurbulence",
    "dryden_autocorrelation",
    "dryden_low_altitude",
    "dryden_state_space",
    "dryden_transfer_squared",
    "one_minus_cosine_gust",
    "scenario_wind_series",
    "van_loan",
]

FT = 0.3048  #: metres per foot
KNOT = 1852.0 / 3600.0  #: metres per second per knot
#: Wind speed at 20 ft for the MIL-F-8785C intensity levels [kt].
W20_KNOTS = {"light": 15.0, "moderate": 30.0, "severe": 45.0}
#: Validity range of the low-altitude model [ft]; altitudes outside are clamped to it.
LOW_ALTITUDE_RANGE_FT = (10.0, 1000.0)
#: Name of the turbulence stream (:func:`quadsim.foundation.streams.stream_seed_sequence`).
STREAM_TURBULENCE = TURBULENCE


def dryden_low_altitude(altitude: float, w20: float) -> tuple[np.ndarray, np.ndarray]:
    """MIL-F-8785C low-altitude intensities and length scales.

    Parameters
    ----------
    altitude : float
        Height above ground h [m]; clamped to 10-1000 ft (3.05-304.8 m), the model's range.
    w20 : float
        Wind speed at 20 ft [m/s] (``W20_KNOTS[level] * KNOT``).

    Returns
    -------
    sigma : ndarray, shape (3,)
        RMS turbulence velocities (sigma_u, sigma_v, sigma_w) [m/s].
    length : ndarray, shape (3,)
        Length scales (L_u, L_v, L_w) [m].
    """
    h_ft = float(np.clip(altitude / FT, *LOW_ALTITUDE_RANGE_FT))
    denominator = 0.177 + 0.000823 * h_ft
    l_uv = h_ft / denominator**1.2 * FT
    sigma_w = 0.1 * w20
    sigma_uv = sigma_w / denominator**0.4
    return np.array([sigma_uv, sigma_uv, sigma_w]), np.array([l_uv, l_uv, h_ft * FT])


def dryden_state_space(
    sigma: float, length: float, airspeed: float, order: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""State space (A, B, C) of one Dryden shaping filter for unit-intensity white noise.

    ``order=1`` is :math:`H_u = \sigma\sqrt{2T}/(1+Ts)`; ``order=2`` is
    :math:`H_{v,w} = \sigma\sqrt{T}(1+\sqrt3 Ts)/(1+Ts)^2` in controllable canonical form,
    with :math:`T = L/V` [s].
    """
    a = airspeed / length  # 1/T [1/s]
    if order == 1:
        return (
            np.array([[-a]]),
            np.array([[1.0]]),
            np.array([[sigma * np.sqrt(2.0 * a)]]),
        )
    if order == 2:
        # (1 + sqrt3 T s)/(1 + T s)^2 = a^2 (1 + sqrt3 s/a)/(s + a)^2, scaled by sigma sqrt(T).
        gain = sigma * np.sqrt(1.0 / a) * a * a
        return (
            np.array([[0.0, 1.0], [-a * a, -2.0 * a]]),
            np.array([[0.0], [1.0]]),
            np.array([[gain, gain * np.sqrt(3.0) / a]]),
        )
    raise ValueError(f"order must be 1 or 2, got {order}")


def dryden_transfer_squared(
    omega: np.ndarray, sigma: float, length: float, airspeed: float, order: int
) -> np.ndarray:
    r""":math:`|H(j\omega)|^2` of a Dryden filter [(m/s)^2 per unit noise intensity].

    The one-sided MIL spectrum is this over :math:`\pi` [(m/s)^2/(rad/s)]; the one-sided
    density in Hz at :math:`f = \omega/2\pi` is twice it.
    """
    x2 = (np.asarray(omega) * length / airspeed) ** 2
    t = length / airspeed
    if order == 1:
        return sigma**2 * 2.0 * t / (1.0 + x2)
    return sigma**2 * t * (1.0 + 3.0 * x2) / (1.0 + x2) ** 2


def dryden_autocorrelation(
    lag: np.ndarray, sigma: float, length: float, airspeed: float, order: int
) -> np.ndarray:
    r"""Autocovariance :math:`R(\tau)` [(m/s)^2] of a Dryden component.

    :math:`\sigma^2 e^{-V\tau/L}` for u (order 1) and
    :math:`\sigma^2 (1 - V\tau/2L) e^{-V\tau/L}` for v, w (order 2).
    """
    x = np.abs(np.asarray(lag, dtype=float)) * airspeed / length
    if order == 1:
        return sigma**2 * np.exp(-x)
    return sigma**2 * (1.0 - 0.5 * x) * np.exp(-x)


def van_loan(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    r"""Exact sampling of :math:`\dot x = A x + B n` (n unit white noise) over ``dt``.

    Returns :math:`\Phi = e^{A h}` and :math:`Q_d = \int_0^h e^{As} B B^T e^{A^Ts} ds` from
    one exponential of :math:`\begin{pmatrix}-A & BB^T\\ 0 & A^T\end{pmatrix} h` (Van Loan 1978).
    """
    from scipy.linalg import expm  # only with turbulence: scipy.linalg costs 0.08 s to import

    n = a.shape[0]
    block = np.zeros((2 * n, 2 * n))
    block[:n, :n] = -a
    block[:n, n:] = b @ b.T
    block[n:, n:] = a.T
    e = expm(block * dt)
    phi = e[n:, n:].T
    q = phi @ e[:n, n:]
    return phi, 0.5 * (q + q.T)


class DrydenTurbulence:
    r"""Batched, exactly discretised Dryden turbulence for R independent runs.

    Parameters
    ----------
    sigma : array_like, shape (R, 3)
        RMS velocities (sigma_u, sigma_v, sigma_w) [m/s], >= 0.
    length : array_like, shape (R, 3)
        Length scales (L_u, L_v, L_w) [m], > 0.
    airspeed : array_like, shape (R,)
        Speed V of the frozen-turbulence conversion [m/s], > 0 (already floored).
    dt : float
        Sample time [s].
    seeds : sequence of numpy.random.SeedSequence, length R
        One stream per run (:func:`quadsim.foundation.streams.stream_seed_sequence`).
    heading : array_like, shape (R,), optional
        Direction of the u axis in the horizontal plane [rad from x]; default 0.
    chunk : int
        Normals drawn per run at a time (a run's draws are the same for any chunk size).

    Notes
    -----
    The filter state of a run is 5-dimensional: 1 (u) + 2 (v) + 2 (w); its transition matrix
    is block diagonal. :meth:`step` returns the wind of the current sample and advances.
    """

    _ORDERS = (1, 2, 2)

    def __init__(
        self,
        sigma: np.ndarray,
        length: np.ndarray,
        airspeed: np.ndarray,
        dt: float,
        seeds: Sequence[np.random.SeedSequence],
        heading: np.ndarray | None = None,
        chunk: int = 4096,
    ):
        sigma = np.atleast_2d(np.asarray(sigma, dtype=float))
        length = np.atleast_2d(np.asarray(length, dtype=float))
        airspeed = np.atleast_1d(np.asarray(airspeed, dtype=float))
        n_runs = sigma.shape[0]
        if length.shape != (n_runs, 3) or sigma.shape != (n_runs, 3):
            raise ValueError("sigma and length must have shape (R, 3)")
        if airspeed.shape != (n_runs,) or len(seeds) != n_runs:
            raise ValueError("airspeed and seeds need one entry per run")
        if np.any(sigma < 0) or np.any(length <= 0) or np.any(airspeed <= 0):
            raise ValueError("need sigma >= 0, length > 0 and airspeed > 0")
        self.n_runs = n_runs
        self.dt = dt
        self.sigma, self.length, self.airspeed = sigma, length, airspeed
        heading = np.zeros(n_runs) if heading is None else np.asarray(heading, dtype=float)
        self._cos_h, self._sin_h = np.cos(heading), np.sin(heading)
        self._phi = np.zeros((n_runs, 5, 5))
        self._noise_factor = np.zeros((n_runs, 5, 5))
        self._c = np.zeros((n_runs, 3, 5))
        stationary = np.zeros((n_runs, 5, 5))
        for r in range(n_runs):
            start = 0
            for axis, order in enumerate(self._ORDERS):
                phi, noise, stat, c = _sampled_filter(
                    float(sigma[r, axis]), float(length[r, axis]), float(airspeed[r]), order, dt
                )
                block = slice(start, start + order)
                self._phi[r, block, block] = phi
                self._noise_factor[r, block, block] = noise
                stationary[r, block, block] = stat
                self._c[r, axis, block] = c
                start += order
        self._normals = RunNormals(seeds, 5, chunk)
        self._state = np.einsum("rij,rj->ri", stationary, self._normals.next())

    def components(self) -> np.ndarray:
        """Turbulence (u, v, w) of the current sample in the wind axes [m/s], shape (R, 3)."""
        return np.einsum("rij,rj->ri", self._c, self._state)

    def step(self) -> np.ndarray:
        """Inertial-frame turbulence velocity of the current sample [m/s], (R, 3); advances."""
        uvw = self.components()
        noise = np.einsum("rij,rj->ri", self._noise_factor, self._normals.next())
        self._state = np.einsum("rij,rj->ri", self._phi, self._state) + noise
        out = np.empty_like(uvw)
        out[:, 0] = self._cos_h * uvw[:, 0] - self._sin_h * uvw[:, 1]
        out[:, 1] = self._sin_h * uvw[:, 0] + self._cos_h * uvw[:, 1]
        out[:, 2] = uvw[:, 2]
        return out

    def sample(self, n_samples: int) -> np.ndarray:
        """The next ``n_samples`` inertial wind samples, shape (n_samples, R, 3) [m/s]."""
        return np.stack([self.step() for _ in range(n_samples)])


@lru_cache(maxsize=256)
def _sampled_filter(
    sigma: float, length: float, airspeed: float, order: int, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Transition, noise and stationary square roots and output row of one sampled filter."""
    from scipy.linalg import solve_continuous_lyapunov

    a, b, c = dryden_state_space(sigma, length, airspeed, order)
    phi, q = van_loan(a, b, dt)
    stationary = solve_continuous_lyapunov(a, -b @ b.T)
    return phi, _psd_sqrt(q), _psd_sqrt(stationary), c[0]


def _psd_sqrt(matrix: np.ndarray) -> np.ndarray:
    """A square root S with S S^T = matrix for a symmetric positive semidefinite matrix."""
    values, vectors = np.linalg.eigh(matrix)
    return vectors * np.sqrt(np.clip(values, 0.0, None))


def one_minus_cosine_gust(
    t: float | np.ndarray, t_start: float, duration: float, amplitude: np.ndarray, hold: bool
) -> np.ndarray:
    r"""Discrete ``1 - cos`` gust velocity [m/s].

    With :math:`\tau = t - t_{start}` and amplitude :math:`A` (a 3-vector):

    * ``hold=False`` (a full gust that returns to calm):
      :math:`\tfrac{A}{2}(1 - \cos(2\pi\tau/T))` for :math:`0 \le \tau \le T`, else 0;
    * ``hold=True`` (the MIL-F-8785C shape, which stays at its peak):
      :math:`\tfrac{A}{2}(1 - \cos(\pi\tau/T))` for :math:`0 \le \tau \le T`, then A.

    Returns an array of shape ``np.shape(t) + (3,)``.
    """
    tau = np.asarray(t, dtype=float) - t_start
    amplitude = np.asarray(amplitude, dtype=float)
    if hold:
        shape = np.where(tau < 0, 0.0, np.where(tau > duration, 1.0, 0.0))
        ramp = 0.5 * (1.0 - np.cos(np.pi * np.clip(tau, 0.0, duration) / duration))
        shape = np.where((tau >= 0) & (tau <= duration), ramp, shape)
    else:
        inside = (tau >= 0) & (tau <= duration)
        shape = np.where(inside, 0.5 * (1.0 - np.cos(2.0 * np.pi * tau / duration)), 0.0)
    return shape[..., None] * amplitude


def scenario_wind_series(
    scenarios: Sequence, t: np.ndarray, altitudes: np.ndarray
) -> np.ndarray | None:
    """Wind velocity of every run on the time grid, or None when every run has constant wind.

    Parameters
    ----------
    scenarios : sequence of quadsim.schema.Scenario
        The runs (R) of a batch.
    t : ndarray, shape (N,)
        Uniform sample times [s], ``t[k] = k dt``.
    altitudes : ndarray, shape (R,)
        Default height of each run for the length scales [m] (its mean reference altitude).

    Returns
    -------
    ndarray, shape (N, R, 3) or None
        Constant wind + Dryden turbulence + gusts [m/s], inertial frame.
    """
    if not any(s.wind.turbulence is not None or s.wind.gusts for s in scenarios):
        return None
    series = np.empty((t.size, len(scenarios), 3))
    series[...] = np.array([s.wind.constant for s in scenarios], dtype=float)
    for r, scenario in enumerate(scenarios):
        for gust in scenario.wind.gusts:
            series[:, r] += one_minus_cosine_gust(
                t, gust.t_start, gust.duration, np.array(gust.amplitude), gust.hold
            )
    turbulent = [r for r, s in enumerate(scenarios) if s.wind.turbulence is not None]
    if turbulent:
        dt = float(t[1] - t[0])
        params = [turbulence_parameters(scenarios[r], altitudes[r]) for r in turbulent]
        generator = DrydenTurbulence(
            np.array([p[0] for p in params]),
            np.array([p[1] for p in params]),
            np.array([p[2] for p in params]),
            dt,
            # Keyed by the seed alone (common random numbers): never by the scenario's hash.
            [stream_seed_sequence(scenarios[r].seed, STREAM_TURBULENCE) for r in turbulent],
            heading=np.array([p[3] for p in params]),
        )
        series[:, turbulent] += generator.sample(t.size)
    return series


def turbulence_parameters(scenario, altitude: float) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(sigma, length, floored airspeed, heading) of a scenario's turbulence spec.

    The airspeed defaults to the horizontal speed of the constant wind, the frame's u axis
    points along it (along x in calm air), and the floor defaults to sigma_u.
    """
    spec = scenario.wind.turbulence
    w20 = spec.w20 if spec.w20 is not None else W20_KNOTS[spec.intensity] * KNOT
    sigma, length = dryden_low_altitude(spec.altitude or altitude, w20)
    if spec.sigma is not None:
        sigma = np.array(spec.sigma, dtype=float)
    if spec.length_scale is not None:
        length = np.array(spec.length_scale, dtype=float)
    mean_x, mean_y = scenario.wind.constant[0], scenario.wind.constant[1]
    horizontal = float(np.hypot(mean_x, mean_y))
    airspeed = spec.airspeed if spec.airspeed is not None else horizontal
    floor = spec.airspeed_floor if spec.airspeed_floor is not None else float(sigma[0])
    # A zero sigma_u with no explicit floor still needs a positive speed for the filters.
    airspeed = max(airspeed, floor, 1e-6)
    heading = float(np.arctan2(mean_y, mean_x)) if horizontal > 0 else 0.0
    return sigma, length, airspeed, heading
