r"""Tests of quadsim.plant.wind: Dryden statistics against the closed-form spectra and covariances.

Statistical tolerances come from the estimators' own variances, pooled over R independent runs
of n samples (total time :math:`T_{tot} = R\,n\,h`):

* sample variance of a process with correlation time T (exponential autocovariance):
  relative standard deviation :math:`\sqrt{2T/T_{tot}}`; we allow 4 of them, and check it is
  below the 5 % the issue asks for;
* autocovariance at a lag: absolute standard deviation :math:`\lesssim \sigma^2\sqrt{2T/T_{tot}}`
  (Bartlett's formula for an exponential autocovariance); 4 of them;
* Welch: each (Hann, non-overlapping-equivalent) segment gives a :math:`\chi^2_2` estimate, so K
  averaged segments have relative standard deviation :math:`1/\sqrt K`; 4 of them per bin, plus
  2 % for the window's smoothing and aliasing bias in the chosen band (both below 0.5 % there).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import welch

from quadsim.foundation.streams import TURBULENCE, stream_seed_sequence
from quadsim.plant.wind import (
    FT,
    KNOT,
    W20_KNOTS,
    DrydenTurbulence,
    dryden_autocorrelation,
    dryden_low_altitude,
    dryden_state_space,
    dryden_transfer_squared,
    one_minus_cosine_gust,
    van_loan,
)

SIGMA = np.array([1.5, 1.2, 0.8])
LENGTH = np.array([20.0, 20.0, 5.0])


def make(n_runs: int, airspeed: float, dt: float, seed: int = 7) -> DrydenTurbulence:
    seeds = np.random.SeedSequence(seed).spawn(n_runs)  # independent streams
    return DrydenTurbulence(
        np.tile(SIGMA, (n_runs, 1)),
        np.tile(LENGTH, (n_runs, 1)),
        np.full(n_runs, airspeed),
        dt,
        seeds,
    )


@pytest.fixture(scope="module")
def long_record() -> tuple[np.ndarray, float, float]:
    # T_u = L_u / V = 1 s, T_w = 0.25 s; 400 runs x 64 s = 25 600 T_u in total.
    airspeed, dt = 20.0, 0.02
    turbulence = make(400, airspeed, dt)
    return turbulence.sample(3200), airspeed, dt


def test_low_altitude_parameters_closed_form():
    # At h = 1000 ft the denominator 0.177 + 0.000823 h is exactly 1: L_u = L_v = L_w = h and
    # sigma_u = sigma_v = sigma_w = 0.1 W20.
    w20 = W20_KNOTS["moderate"] * KNOT
    sigma, length = dryden_low_altitude(1000 * FT, w20)
    np.testing.assert_allclose(length, 1000 * FT, rtol=1e-12)
    np.testing.assert_allclose(sigma, 0.1 * w20, rtol=1e-12)
    # At 50 ft: the formula by hand.
    sigma, length = dryden_low_altitude(50 * FT, w20)
    d = 0.177 + 0.000823 * 50
    np.testing.assert_allclose(length, np.array([50 / d**1.2, 50 / d**1.2, 50]) * FT, rtol=1e-12)
    np.testing.assert_allclose(sigma[2], 0.1 * w20, rtol=1e-12)
    np.testing.assert_allclose(sigma[:2], 0.1 * w20 / d**0.4, rtol=1e-12)
    # Below 10 ft the model is clamped to 10 ft.
    np.testing.assert_allclose(
        dryden_low_altitude(0.5, w20)[1], dryden_low_altitude(10 * FT, w20)[1]
    )


@pytest.mark.parametrize("order", [1, 2])
def test_filter_variance_is_sigma_squared(order):
    # Integral of |H|^2 d omega / (2 pi) over the whole line equals sigma^2 (unit noise), i.e.
    # the one-sided MIL spectrum |H|^2 / pi integrates to sigma^2 over [0, inf).
    from scipy.integrate import quad

    sigma, length, v = 1.3, 40.0, 7.0
    half, _ = quad(lambda w: dryden_transfer_squared(w, sigma, length, v, order), 0, np.inf)
    assert half / np.pi == pytest.approx(sigma**2, rel=1e-8)
    # And the state space realises that |H|^2.
    a, b, c = dryden_state_space(sigma, length, v, order)
    omega = np.array([0.0, 0.05, 0.3, 2.0, 10.0])
    h = [(c @ np.linalg.solve(1j * w * np.eye(a.shape[0]) - a, b))[0, 0] for w in omega]
    np.testing.assert_allclose(
        np.abs(h) ** 2, dryden_transfer_squared(omega, sigma, length, v, order), rtol=1e-12
    )


def test_van_loan_matches_first_order_closed_form():
    a, dt = 0.7, 0.013
    phi, q = van_loan(np.array([[-a]]), np.array([[1.0]]), dt)
    assert phi[0, 0] == pytest.approx(np.exp(-a * dt), rel=1e-13)
    assert q[0, 0] == pytest.approx((1 - np.exp(-2 * a * dt)) / (2 * a), rel=1e-12)


def test_discretisation_preserves_stationary_covariance():
    # P = Phi P Phi^T + Q_d for the exact discretisation (any dt, here a coarse one).
    from scipy.linalg import solve_continuous_lyapunov

    a, b, _ = dryden_state_space(1.0, 10.0, 3.0, 2)
    p = solve_continuous_lyapunov(a, -b @ b.T)
    phi, q = van_loan(a, b, 0.5)
    np.testing.assert_allclose(phi @ p @ phi.T + q, p, rtol=1e-12, atol=1e-14)


def test_variance_within_five_percent(long_record):
    wind, airspeed, dt = long_record
    total_time = wind.shape[0] * wind.shape[1] * dt
    t_corr = LENGTH / airspeed
    rel_sd = np.sqrt(2 * t_corr / total_time)
    tolerance = 4 * rel_sd
    assert np.all(tolerance < 0.05)
    variance = np.mean(wind**2, axis=(0, 1))  # the process has zero mean
    np.testing.assert_allclose(variance, SIGMA**2, rtol=tolerance.max())
    assert np.all(np.abs(variance / SIGMA**2 - 1) < 0.05)


def test_autocorrelation_matches_closed_form(long_record):
    wind, airspeed, dt = long_record
    total_time = wind.shape[0] * wind.shape[1] * dt
    lags = np.arange(0, 151, 10)  # 0 .. 3 s: 3 correlation times of u
    for axis, order in enumerate((1, 2, 2)):
        y = wind[:, :, axis]
        estimate = np.array([np.mean(y[: y.shape[0] - k] * y[k:]) for k in lags])
        expected = dryden_autocorrelation(lags * dt, SIGMA[axis], LENGTH[axis], airspeed, order)
        sd = SIGMA[axis] ** 2 * np.sqrt(2 * LENGTH[axis] / airspeed / total_time)
        np.testing.assert_allclose(estimate, expected, atol=4 * sd)
    # The first-order axis is the exponential e^(-V tau / L) itself.
    u = wind[:, :, 0]
    rho = np.array([np.mean(u[: u.shape[0] - k] * u[k:]) for k in lags]) / SIGMA[0] ** 2
    np.testing.assert_allclose(rho, np.exp(-airspeed * lags * dt / LENGTH[0]), atol=0.03)


def test_welch_spectrum_matches_transfer_function():
    # T_u = 0.2 s (corner 0.8 Hz), fs = 50 Hz. Band 0.3-3 Hz: resolution 0.1 Hz, aliasing of the
    # f^-2 tail below (3/47)^2 = 0.4 %.
    airspeed, dt, nperseg = 100.0, 0.02, 512
    n_runs, n_samples = 64, 8192
    wind = make(n_runs, airspeed, dt, seed=11).sample(n_samples)
    f, density = welch(wind, fs=1 / dt, nperseg=nperseg, axis=0)
    density = density.mean(axis=1)  # average over runs: shape (F, 3)
    band = (f >= 0.3) & (f <= 3.0)
    k_segments = n_runs * (n_samples // nperseg)
    tolerance = 4 / np.sqrt(k_segments) + 0.02
    for axis, order in enumerate((1, 2, 2)):
        # One-sided density in Hz: G(f) = 2 |H(j 2 pi f)|^2 for unit-intensity noise.
        model = 2 * dryden_transfer_squared(
            2 * np.pi * f[band], SIGMA[axis], LENGTH[axis], airspeed, order
        )
        np.testing.assert_allclose(density[band, axis], model, rtol=tolerance)


def test_same_seed_same_wind_and_batch_order_independence():
    seeds = [stream_seed_sequence(seed, TURBULENCE) for seed in (3, 5)]
    args = (np.tile(SIGMA, (2, 1)), np.tile(LENGTH, (2, 1)), np.array([5.0, 5.0]), 0.01)
    first = DrydenTurbulence(*args, seeds).sample(500)
    again = DrydenTurbulence(*args, seeds).sample(500)
    np.testing.assert_array_equal(first, again)
    swapped = DrydenTurbulence(*args, seeds[::-1]).sample(500)
    np.testing.assert_array_equal(first[:, 0], swapped[:, 1])
    alone = DrydenTurbulence(*(x[:1] for x in args[:3]), 0.01, seeds[1:], chunk=77).sample(500)
    np.testing.assert_array_equal(first[:, 1], alone[:, 0])
    other_seed = [stream_seed_sequence(4, TURBULENCE)]
    different = DrydenTurbulence(*(x[:1] for x in args[:3]), 0.01, other_seed).sample(500)
    assert not np.allclose(first[:, 0], different[:, 0])


def test_different_runs_are_uncorrelated(long_record):
    wind, airspeed, dt = long_record
    u = wind[:, :, 0]
    # Cross-correlation of two independent runs: standard deviation sqrt(2 T / T_run).
    sd = np.sqrt(2 * LENGTH[0] / airspeed / (u.shape[0] * dt))
    corr = np.corrcoef(u.T)
    off_diagonal = corr[~np.eye(corr.shape[0], dtype=bool)]
    assert np.abs(off_diagonal.mean()) < 4 * sd / np.sqrt(off_diagonal.size / 2)
    assert np.std(off_diagonal) < 1.3 * sd


def test_one_minus_cosine_gust_shape():
    amplitude = np.array([2.0, 0.0, -1.0])
    t = np.array([0.5, 1.0, 2.0, 3.0, 3.5])
    full = one_minus_cosine_gust(t, 1.0, 2.0, amplitude, hold=False)
    np.testing.assert_allclose(full[:, 0], [0.0, 0.0, 2.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(full[:, 2], -0.5 * full[:, 0])
    held = one_minus_cosine_gust(t, 1.0, 2.0, amplitude, hold=True)
    np.testing.assert_allclose(held[:, 0], [0.0, 0.0, 1.0, 2.0, 2.0], atol=1e-12)
    # Continuous at the ends of the rise: value just before and after t_start + T.
    eps = 1e-7
    near = one_minus_cosine_gust(np.array([3 - eps, 3 + eps]), 1.0, 2.0, amplitude, hold=True)
    assert abs(near[0, 0] - near[1, 0]) < 1e-6


def _windy(seed: int):
    from support import make_scenario

    return make_scenario(
        seed=seed,
        duration=1.0,
        controllers=["fbl_paper"],
        wind={
            "constant": [1.0, 0.0, 0.0],
            "turbulence": {"intensity": "moderate"},
            "gusts": [{"t_start": 0.2, "duration": 0.4, "amplitude": [0.0, 3.0, 0.0]}],
        },
        output={"decimation": 1, "signals": ["state", "wind"]},
    )


def test_simulated_wind_is_each_runs_own_stream_independent_of_batch_order():
    from quadsim.simulation.batch import simulate

    a, b = _windy(1), _windy(2)
    ab = simulate([a, b]).timeseries
    ba = simulate([b, a]).timeseries
    alone = simulate(a).timeseries
    cols = ["wind_x", "wind_y", "wind_z", "x", "y", "z"]
    pick = lambda frame, s: frame[frame.run_id == s.fingerprint()][cols].to_numpy()  # noqa: E731
    np.testing.assert_array_equal(pick(ab, a), pick(ba, a))
    np.testing.assert_array_equal(pick(ab, a), pick(alone, a))
    assert not np.allclose(pick(ab, a)[:, 2], pick(ab, b)[:, 2])

    # The recorded wind is constant + the closed-form gust + the run's Dryden stream, rebuilt
    # here from the MIL-F-8785C formulas at the mean reference altitude.
    t = np.arange(a.n_steps + 1) * a.dt
    altitude = np.mean(a.trajectory.build().evaluate(t).pos[:, 2])
    sigma, length = dryden_low_altitude(altitude, W20_KNOTS["moderate"] * KNOT)
    airspeed = max(1.0, sigma[0])  # the constant wind speed, floored at sigma_u
    turbulence = DrydenTurbulence(
        sigma[None], length[None], [airspeed], a.dt, [stream_seed_sequence(1, TURBULENCE)]
    ).sample(t.size)[:, 0]
    expected = turbulence + [1.0, 0.0, 0.0]
    expected += one_minus_cosine_gust(t, 0.2, 0.4, np.array([0.0, 3.0, 0.0]), hold=False)
    np.testing.assert_allclose(pick(ab, a)[:, :3], expected, rtol=1e-12, atol=1e-12)
