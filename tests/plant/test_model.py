"""Open-loop physics of the 12-state model against closed forms and conservation laws."""

from __future__ import annotations

import numpy as np
import pytest

from quadsim.plant.integrators import RK4, integrate_fixed_step
from quadsim.plant.model import (
    PHI,
    PSI,
    THETA,
    VX,
    VZ,
    Exogenous,
    P,
    R,
    VehicleParams,
    X,
    Y,
    Z,
    hover_thrust,
    state_derivative,
)
from quadsim.schema import scenario_from_dict
from quadsim.simulation.batch import simulate

EPS = np.finfo(float).eps


def rotation_body_to_inertial(phi: np.ndarray, theta: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Z-Y-X Euler rotation R = Rz(psi) Ry(theta) Rx(phi), shape (..., 3, 3)."""
    cf, sf, ct, st, cp, sp = (np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta),
                              np.cos(psi), np.sin(psi))  # fmt: skip
    return np.stack(
        [
            np.stack([cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf], axis=-1),
            np.stack([sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf], axis=-1),
            np.stack([-st, ct * sf, ct * cf], axis=-1),
        ],
        axis=-2,
    )


def open_loop(params: VehicleParams, inputs: np.ndarray, exo: Exogenous | None = None):
    exo = Exogenous.zeros(params.batch_size) if exo is None else exo
    return lambda _t, y: state_derivative(y, inputs, params, exo)


# -- equilibrium ------------------------------------------------------------------------------


def test_hover_is_an_equilibrium(paper_params, rng):
    """Level, at rest, u1 = m g and no torque: every derivative vanishes (any position, yaw)."""
    n = 8
    params = VehicleParams.stack([paper_params] * n)
    state = np.zeros((n, 12))
    state[:, X : Z + 1] = rng.uniform(-50, 50, (n, 3))
    state[:, PSI] = rng.uniform(-np.pi, np.pi, n)  # yaw does not tilt the thrust
    inputs = np.zeros((n, 4))
    inputs[:, 0] = hover_thrust(params)
    dx = state_derivative(state, inputs, params, Exogenous.zeros(n))
    # m g / m - g is the only non-trivially-zero term: a few ulps of g.
    assert np.abs(dx).max() <= 4 * EPS * 9.8


def test_hover_thrust_mismatch_accelerates_vertically(paper_params):
    """The equilibrium test above can fail: 1 % too much thrust gives 0.01 g upward."""
    inputs = np.array([[1.01 * 2.0 * 9.8, 0.0, 0.0, 0.0]])
    dx = state_derivative(np.zeros((1, 12)), inputs, paper_params, Exogenous.zeros(1))
    assert dx[0, VZ] == pytest.approx(0.01 * 9.8, rel=1e-12)
    assert np.all(np.delete(dx[0], VZ) == 0.0)


@pytest.mark.parametrize("controller", ["fbl_paper", "fosmc_paper", "smc_classical"])
def test_closed_loop_hover_at_design_mass_stays_put(controller):
    """Started at the setpoint with the plant equal to the design model, nothing moves.

    Every channel error is zero at t = 0, so every law returns exactly m g and zero torques
    (sgn(0) = 0 for the sliding modes); only round-off of m g / m - g can drive the state.
    """
    scenario = scenario_from_dict(
        {
            "name": "still",
            "duration": 2.0,
            "dt": 0.002,
            "vehicle": "paper_2kg",
            "trajectory": {"type": "hover", "position": [1.0, -2.0, 3.0], "yaw": 0.3},
            "controllers": [controller],
        }
    )
    ts = simulate(scenario).timeseries
    # 1000 steps of a residual acceleration of ~1e-15 m/s^2 move the vehicle < 1e-14 m.
    assert np.abs(ts[["x", "y", "z"]].to_numpy() - [1.0, -2.0, 3.0]).max() < 1e-12
    assert np.abs(ts[["phi", "theta", "p", "q", "r", "vx", "vy", "vz"]].to_numpy()).max() < 1e-12
    assert np.abs(ts["psi"] - 0.3).max() < 1e-12
    assert np.allclose(ts["u1"], 2.0 * 9.8, rtol=1e-14, atol=0)


# -- translational closed forms ---------------------------------------------------------------


def test_free_fall_is_exact_parabola():
    """u1 = 0, no drag: z(t) = z0 + v0 t - g t^2/2. RK4 integrates a quadratic exactly."""
    params = VehicleParams.single(mass=1.0, inertia=(0.1, 0.1, 0.2), gravity=9.81)
    y0 = np.zeros((1, 12))
    y0[0, Z], y0[0, VZ], y0[0, VX] = 100.0, 3.0, 1.5
    h, n = 0.01, 300
    traj = integrate_fixed_step(RK4(), open_loop(params, np.zeros((1, 4))), 0.0, y0, h, n)
    t = np.arange(n + 1) * h
    z_exact = 100.0 + 3.0 * t - 0.5 * 9.81 * t**2
    # Only round-off accumulates: n steps of a few ulps of |z| ~ 100.
    np.testing.assert_allclose(traj[:, 0, Z], z_exact, rtol=0, atol=n * 10 * EPS * 100)
    np.testing.assert_allclose(traj[:, 0, VZ], 3.0 - 9.81 * t, rtol=0, atol=n * 10 * EPS * 30)
    np.testing.assert_allclose(traj[:, 0, X], 1.5 * t, rtol=0, atol=n * 10 * EPS * 5)


def rk4_exponential_tolerance(rate: float, h: float, t_end: float, scale: float) -> float:
    """Bound on RK4's global error for y' = -a y over [0, T], times the signal scale.

    One RK4 step multiplies by the degree-4 Taylor polynomial of e^{-ah}, whose error is
    below (ah)^5/120; over T/h steps that is T a (ah)^4 / 120 relative. A factor 2 covers
    the neglected higher-order terms, and round-off is added.
    """
    return scale * (2.0 * t_end * rate * (rate * h) ** 4 / 120.0 + 1e3 * EPS)


def test_linear_drag_terminal_velocity():
    """u1 = 0 with drag Kt: vz(t) = v_t (1 - e^{-Kt t/m}), v_t = -m g / Kt, and z its integral."""
    m, kt, g = 1.2, 0.8, 9.81
    params = VehicleParams.single(mass=m, inertia=(0.1, 0.1, 0.2), drag=(kt, kt, kt), gravity=g)
    h, n = 0.02, 1000  # 20 s, 13 time constants m/Kt = 1.5 s
    traj = integrate_fixed_step(
        RK4(), open_loop(params, np.zeros((1, 4))), 0.0, np.zeros((1, 12)), h, n
    )
    t = np.arange(n + 1) * h
    a = kt / m
    v_t = -m * g / kt
    vz_exact = v_t * (1.0 - np.exp(-a * t))
    z_exact = v_t * (t - (1.0 - np.exp(-a * t)) / a)
    tol_v = rk4_exponential_tolerance(a, h, t[-1], abs(v_t))
    np.testing.assert_allclose(traj[:, 0, VZ], vz_exact, rtol=0, atol=tol_v)
    # z is the integral of vz: its error is at most T times the velocity bound.
    np.testing.assert_allclose(traj[:, 0, Z], z_exact, rtol=0, atol=t[-1] * tol_v + 1e-12)
    assert traj[-1, 0, VZ] == pytest.approx(v_t, rel=1e-5)  # terminal velocity reached


def test_wind_drives_a_hovering_vehicle_downwind():
    """Level hover thrust, wind w: v(t) = w (1 - e^{-Kt t/m}) on each axis (drag on v - w)."""
    m, kt = 2.0, np.array([0.5, 0.3, 0.4])
    params = VehicleParams.single(mass=m, inertia=(1.2, 1.2, 2.4), drag=tuple(kt), gravity=9.8)
    wind = np.array([[3.0, -2.0, 0.5]])
    exo = Exogenous(wind, np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1))
    inputs = np.array([[m * 9.8, 0.0, 0.0, 0.0]])
    h, n = 0.02, 500
    traj = integrate_fixed_step(RK4(), open_loop(params, inputs, exo), 0.0, np.zeros((1, 12)), h, n)
    t = np.arange(n + 1)[:, None] * h
    v_exact = wind * (1.0 - np.exp(-(kt / m) * t))
    tol = rk4_exponential_tolerance(kt.max() / m, h, t[-1, 0], np.abs(wind).max())
    np.testing.assert_allclose(traj[:, 0, VX : VZ + 1], v_exact, rtol=0, atol=tol)


# -- rotational conservation laws -------------------------------------------------------------

# NASA TM-2015-218675 (6-DOF check cases), case 2 "tumbling brick": principal moments in the
# ratio of a brick; the units are irrelevant to the conservation laws checked here. Rates are
# larger than the check case's so that the test exercises the gyroscopic coupling.
BRICK_INERTIA = (0.001894, 0.006211, 0.007880)
BRICK_RATES = (0.6, 0.4, 3.0)  # rad/s; mostly about the major axis (z), a stable spin


def tumble(h: float, t_end: float) -> tuple[np.ndarray, np.ndarray]:
    params = VehicleParams.single(mass=1.0, inertia=BRICK_INERTIA, gravity=0.0)
    y0 = np.zeros((1, 12))
    y0[0, PHI], y0[0, THETA], y0[0, PSI] = 0.2, -0.3, 0.5
    y0[0, P : R + 1] = BRICK_RATES
    n = round(t_end / h)
    traj = integrate_fixed_step(RK4(), open_loop(params, np.zeros((1, 4))), 0.0, y0, h, n)
    return traj[:, 0], np.asarray(BRICK_INERTIA)


def invariants(traj: np.ndarray, inertia: np.ndarray):
    omega = traj[:, P : R + 1]
    energy = 0.5 * np.sum(inertia * omega**2, axis=1)
    h_body = inertia * omega
    rot = rotation_body_to_inertial(traj[:, PHI], traj[:, THETA], traj[:, PSI])
    h_inertial = np.einsum("nij,nj->ni", rot, h_body)
    return energy, np.linalg.norm(h_body, axis=1), h_inertial


def test_torque_free_brick_conserves_energy_and_momentum():
    """T = w.Iw/2, |Iw| and the inertial vector R I w are constant; drift shrinks as h^4.

    The inertial angular momentum vector also checks the Euler kinematics: it is constant
    only if the attitude is propagated consistently with the body rates.
    """
    t_end = 4.0
    drifts = []
    for h in (0.01, 0.005):
        traj, inertia = tumble(h, t_end)
        assert np.abs(traj[:, THETA]).max() < np.deg2rad(60)  # far from gimbal lock
        assert np.ptp(traj[:, P]) > 0.5  # the brick really tumbles (rates exchange)
        energy, h_norm, h_inertial = invariants(traj, inertia)
        drifts.append(
            np.array(
                [
                    np.abs(energy / energy[0] - 1).max(),
                    np.abs(h_norm / h_norm[0] - 1).max(),
                    np.abs(h_inertial - h_inertial[0]).max() / h_norm[0],
                ]
            )
        )
    coarse, fine = drifts
    # At h = 10 ms the per-step (r h)^5 ~ 2e-8 truncation gives ~1e-6 over 400 steps at most.
    assert np.all(coarse < 1e-6)
    # Halving h divides an O(h^4) drift by ~16; allow 10..22 for higher-order terms, unless
    # the drift is already at round-off.
    ratio = coarse / np.maximum(fine, 1e-300)
    at_roundoff = coarse < 1e-12
    assert np.all(at_roundoff | ((ratio > 10) & (ratio < 22))), ratio


def test_rotational_drag_dissipates_energy():
    """With Kr > 0 the energy must decay (the conservation test is not vacuous)."""
    params = VehicleParams.single(mass=1.0, inertia=BRICK_INERTIA, rot_drag=(1e-4,) * 3)
    y0 = np.zeros((1, 12))
    y0[0, P : R + 1] = BRICK_RATES
    traj = integrate_fixed_step(RK4(), open_loop(params, np.zeros((1, 4))), 0.0, y0, 0.005, 800)
    energy = 0.5 * np.sum(np.asarray(BRICK_INERTIA) * traj[:, 0, P : R + 1] ** 2, axis=1)
    assert np.all(np.diff(energy) < 0)
    # dT/dt = -Kr |w|^2 exactly; at t = 0 compare with a one-sided difference quotient.
    rate0 = -1e-4 * np.sum(np.square(BRICK_RATES))
    assert (energy[1] - energy[0]) / 0.005 == pytest.approx(rate0, rel=0.05)


def test_gyroscopic_term_couples_roll_and_pitch():
    """Jr Omega: p_dot = -Jr q Omega / Ix and q_dot = +Jr p Omega / Iy (model.md signs)."""
    params = VehicleParams.single(mass=1.0, inertia=(0.01, 0.02, 0.03), rotor_inertia=1e-4)
    state = np.zeros((1, 12))
    state[0, P : R + 1] = (0.3, -0.7, 0.0)
    exo = Exogenous.zeros(1)
    exo.rotor_residual[:] = 50.0
    dx = state_derivative(state, np.zeros((1, 4)), params, exo)
    assert dx[0, P] == pytest.approx(-1e-4 * -0.7 * 50.0 / 0.01, rel=1e-13)
    assert dx[0, P + 1] == pytest.approx(1e-4 * 0.3 * 50.0 / 0.02, rel=1e-13)
    # r_dot has no rotor term, only the Euler coupling (Ix - Iy) p q / Iz.
    assert dx[0, R] == pytest.approx((0.01 - 0.02) * 0.3 * -0.7 / 0.03, rel=1e-13)


def test_tilted_thrust_direction(rng):
    """Thrust acceleration equals R(phi, theta, psi) e_z u1/m for random attitudes."""
    n = 16
    params = VehicleParams.stack([VehicleParams.single(1.7, (0.1, 0.1, 0.2))] * n)
    state = np.zeros((n, 12))
    state[:, PHI : PSI + 1] = rng.uniform(-1.2, 1.2, (n, 3))
    inputs = np.zeros((n, 4))
    inputs[:, 0] = rng.uniform(1, 30, n)
    dx = state_derivative(state, inputs, params, Exogenous.zeros(n))
    rot = rotation_body_to_inertial(state[:, PHI], state[:, THETA], state[:, PSI])
    expected = rot[:, :, 2] * (inputs[:, 0] / 1.7)[:, None] - [0, 0, 9.81]
    np.testing.assert_allclose(dx[:, VX : VZ + 1], expected, rtol=0, atol=1e-13)
    assert np.all(dx[:, [X, Y]] == 0.0)
