"""Rotor model: mixer algebra, hover speeds, saturation, exact motor lag and Omega feedback."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracle.rotors import RotorModel
from support import make_scenario

from quadsim.foundation.errors import ScenarioError
from quadsim.plant.integrators import RK4
from quadsim.plant.model import Exogenous, VehicleParams, state_derivative
from quadsim.plant.rotors import mix, residual_speed, unmix
from quadsim.schema import load_scenario
from quadsim.simulation.batch import simulate

# OS4 (configs/vehicles/os4.yaml)
B, D, L, M, G = 3.13e-5, 7.5e-7, 0.23, 0.65, 9.81
HOVER_SPEED = np.sqrt(M * G / (4 * B))  # ~225.7 rad/s

PID = {"type": "pid", "name": "pid", "kp": 100.0, "kd": 20.0, "ki": 50.0, "integral_limit": 40.0}
OS4_HOVER = {
    "name": "os4_hover",
    "duration": 3.0,
    "dt": 0.002,
    "vehicle": "os4",
    "trajectory": {"type": "hover", "position": [0.0, 0.0, 2.0]},
    "controllers": ["fbl_paper"],
    "output": {"decimation": 1},
}


def _arrays(n: int = 1):
    return np.full(n, B), np.full(n, D), np.full(n, L)


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.floats(0.0, 1e6), min_size=4, max_size=4),
    st.floats(1e-6, 1e-3),
    st.floats(1e-8, 1e-5),
    st.floats(0.05, 1.0),
)
def test_mixer_and_inverse_are_inverse_maps(speed_sq, b, d, arm):
    w2 = np.array([speed_sq])
    coeffs = (np.array([b]), np.array([d]), np.array([arm]))
    u = mix(w2, *coeffs)
    # Round-off is relative to the terms that are summed, not to the (possibly cancelling)
    # result: eps times the largest term, times a few operations.
    scale = w2.sum() + 1e-300
    np.testing.assert_allclose(unmix(u, *coeffs), w2, rtol=0, atol=1e-14 * scale)
    term = np.array([b, arm * b, arm * b, d]) * scale
    assert np.all(np.abs(mix(unmix(u, *coeffs), *coeffs) - u) <= 1e-14 * term)


def test_mixer_matches_model_md_equations():
    w = np.array([[100.0, 200.0, 300.0, 400.0]])
    u = mix(w**2, *_arrays())
    w1, w2, w3, w4 = w[0] ** 2
    expected = [
        B * (w1 + w2 + w3 + w4),
        L * B * (w4 - w2),
        L * B * (w3 - w1),
        D * (w1 - w2 + w3 - w4),
    ]
    np.testing.assert_allclose(u[0], expected, rtol=1e-14)
    assert residual_speed(w)[0] == 100.0 - 200.0 + 300.0 - 400.0


def test_clipping_to_the_speed_range_and_saturation_flag():
    rotors = RotorModel(*_arrays(2), max_speed=[300.0, 300.0], time_constant=[0.0, 0.0])
    # Lane 0: hover (inside); lane 1: a yaw torque needing negative speeds on rotors 2 and 4.
    u = np.array([[M * G, 0.0, 0.0, 0.0], [M * G, 0.0, 0.0, 4 * D * HOVER_SPEED**2 * 1.5]])
    rotors.set_command(u)
    assert rotors.saturated.tolist() == [False, True]
    speed = rotors.speed_at(0.0)
    np.testing.assert_allclose(speed[0], HOVER_SPEED, rtol=1e-14)
    assert speed[1, 1] == 0.0 and speed[1, 3] == 0.0
    np.testing.assert_array_less(speed, 300.0 + 1e-12)


def test_motor_lag_step_response_is_exactly_first_order():
    tau, dt = 0.03, 0.001
    rotors = RotorModel(*_arrays(), max_speed=[np.inf], time_constant=[tau])
    rotors.set_command(np.zeros((1, 4)))  # rest: trimmed at zero speed
    hover = np.array([[M * G, 0.0, 0.0, 0.0]])
    t = np.arange(200) * dt
    speeds = []
    for _ in t:
        rotors.set_command(hover)
        speeds.append(rotors.speed_at(0.0)[0, 0])
        # Inside the step too: omega(t_k + s) on the same exponential.
        s = 0.37 * dt
        expected_mid = HOVER_SPEED * (1 - np.exp(-(len(speeds) - 1 + 0.37) * dt / tau))
        assert rotors.speed_at(s)[0, 0] == pytest.approx(expected_mid, rel=1e-12)
        rotors.advance(dt)
    np.testing.assert_allclose(speeds, HOVER_SPEED * (1 - np.exp(-t / tau)), rtol=1e-12, atol=1e-9)


def test_closed_loop_hover_rotor_speeds_equal_sqrt_mg_over_4b():
    # Start 0.2 m low and 3 deg off in yaw so every channel has worked before it settles.
    scenario = make_scenario(
        OS4_HOVER,
        initial={"position": [0.0, 0.0, 1.8], "attitude_deg": [0.0, 0.0, 3.0]},
        rotors={"enabled": True, "time_constant": 0.02},
    )
    result = simulate(scenario)
    last = result.timeseries.iloc[-1]
    speeds = last[["w1", "w2", "w3", "w4"]].to_numpy(float)
    # At rest u1 = m g and all torques vanish, so omega_i^2 = m g / 4b exactly; the FBL error
    # decays like (1 + 10 t) e^{-10 t} ~ 3e-12 at 3 s, far below the tolerance.
    np.testing.assert_allclose(speeds, HOVER_SPEED, rtol=1e-8)
    assert result.summary["rotor_saturation_fraction"].iloc[0] == 0.0


def test_gentle_hover_never_saturates():
    scenario = make_scenario(
        OS4_HOVER,
        duration=2.0,
        controllers=["fbl_paper", "fosmc_paper"],
        rotors={"enabled": True, "max_speed": 400.0, "time_constant": 0.02},
    )
    summary = simulate(scenario).summary
    np.testing.assert_array_equal(summary["rotor_saturation_fraction"], 0.0)


def test_saturation_scenario_saturates_and_thrust_never_exceeds_the_limit():
    scenario = load_scenario("scenarios/rotor_saturation.yaml")
    # The 1 m climb at 1 s is the saturating part; 2.5 s of it keep the test short.
    short = scenario.model_copy(update={"duration": 2.5})
    result = simulate(short)
    summary, ts = result.summary, result.timeseries
    assert not summary["diverged"].any()
    assert (summary["rotor_saturation_fraction"] > 0.05).all()
    w_max = scenario.rotors.max_speed
    speeds = ts[["w1", "w2", "w3", "w4"]].to_numpy()
    assert speeds.min() >= 0.0 and speeds.max() <= w_max * (1 + 1e-12)
    assert ts["u1"].max() <= 4 * B * w_max**2 * (1 + 1e-12)


def test_rotors_without_limits_lag_or_rotor_inertia_are_transparent():
    # Allocation followed by mixing is the identity, so the plant sees the commands.
    base = make_scenario(
        OS4_HOVER,
        duration=1.0,
        plant={"rotor_inertia": 0.0},
        initial={"position": [0.2, -0.1, 1.9], "attitude_deg": [2.0, -1.0, 3.0]},
        # Continuous laws only: a sign switch would amplify the round-off of the mixer.
        controllers=["fbl_paper", PID],
    )
    with_rotors = base.model_copy(
        update={"rotors": base.rotors.model_copy(update={"enabled": True})}
    )
    a, b = simulate(base).timeseries, simulate(with_rotors).timeseries
    for name in ("x", "y", "z", "phi", "theta", "psi", "u1", "u_phi", "u_theta", "u_psi"):
        np.testing.assert_allclose(b[name], a[name], rtol=1e-9, atol=1e-12, err_msg=name)


def test_gyroscopic_residual_speed_reaches_the_dynamics():
    # Re-integrate the recorded inputs with Omega from the recorded rotor speeds: it must
    # reproduce the run, and dropping Omega must not (so the check can fail).
    scenario = make_scenario(
        OS4_HOVER,
        duration=1.0,
        plant={"rotor_inertia": 6e-3},  # 100x OS4's, so the gyroscopic term is well visible
        initial={"position": [0.0, 0.0, 2.0], "attitude_deg": [8.0, -6.0, 10.0]},
        rotors={"enabled": True},
    )
    ts = simulate(scenario).timeseries
    spec = scenario.plant_vehicle
    params = VehicleParams.single(
        spec.mass, spec.inertia, spec.drag, spec.rot_drag, spec.rotor_inertia, spec.gravity
    )
    states = ts[["x", "y", "z", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r"]]
    inputs = ts[["u1", "u_phi", "u_theta", "u_psi"]].to_numpy()
    omega = residual_speed(ts[["w1", "w2", "w3", "w4"]].to_numpy())
    assert np.abs(omega).max() > 10.0  # the yaw correction unbalances the rotors

    def replay(with_omega: bool) -> np.ndarray:
        y = states.to_numpy()[:1].copy()
        out = [y[0]]
        for k in range(len(ts) - 1):
            exo = Exogenous.zeros(1)
            exo.rotor_residual[0] = omega[k] if with_omega else 0.0
            y = RK4().step(
                lambda _t, s, _k=k, _e=exo: state_derivative(s, inputs[_k : _k + 1], params, _e),
                0.0,
                y,
                scenario.dt,
            )
            out.append(y[0])
        return np.array(out)

    truth = states.to_numpy()
    np.testing.assert_allclose(replay(True), truth, rtol=0, atol=1e-10)
    assert np.abs(replay(False) - truth).max() > 1e-6


def test_rotors_need_rotor_coefficients():
    with pytest.raises(ScenarioError) as info:
        make_scenario(rotors={"enabled": True, "max_speed": 500.0})  # paper_2kg: no b, d
    text = str(info.value)
    assert "rotors.enabled" in text and "thrust_coeff" in text and "torque_coeff" in text


def test_disabled_rotors_leave_the_fingerprint_unchanged():
    plain = make_scenario(OS4_HOVER)
    off = make_scenario(OS4_HOVER, rotors={"enabled": False, "max_speed": 300.0})
    on = make_scenario(OS4_HOVER, rotors={"enabled": True, "max_speed": 300.0})
    assert "rotors" not in plain.resolved()
    assert off.fingerprint() == plain.fingerprint() != on.fingerprint()


def test_lagged_thrust_inside_rk4_keeps_fourth_order():
    # Vertical spin-up from rest: z'' = (4 b w_c^2/m)(1 - e^{-t/tau})^2 - g, integrated twice in
    # closed form. The speed is evaluated exactly at each stage time (as the simulation does),
    # so RK4 stays fourth order: the error ratio is 16 when dt halves.
    tau, wc, t_end = 0.05, 300.0, 0.5
    params = VehicleParams.single(M, (7.5e-3, 7.5e-3, 1.3e-2), gravity=G)
    a = 4 * B * wc**2 / M
    e1, e2 = np.exp(-t_end / tau), np.exp(-2 * t_end / tau)
    exact = (
        a
        * (
            t_end**2 / 2
            - 2 * (tau * t_end - tau**2 * (1 - e1))
            + (tau * t_end / 2 - tau**2 / 4 * (1 - e2))
        )
        - G * t_end**2 / 2
    )

    def z_error(dt: float) -> float:
        rotors = RotorModel(*_arrays(), max_speed=[np.inf], time_constant=[tau])
        rotors.set_command(np.zeros((1, 4)))
        command = np.array([[4 * B * wc**2, 0.0, 0.0, 0.0]])
        y, exo = np.zeros((1, 12)), Exogenous.zeros(1)
        for k in range(round(t_end / dt)):
            rotors.set_command(command)

            def f(t, s, _t0=k * dt):
                u, exo.rotor_residual[:] = rotors.inputs_at(t - _t0)
                return state_derivative(s, u, params, exo)

            y = RK4().step(f, k * dt, y, dt)
            rotors.advance(dt)
        return float(y[0, 2] - exact)

    errors = [z_error(dt) for dt in (0.01, 0.005, 0.0025)]
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    # Measured 15.92 and 15.98; a held (ZOH) thrust would be first order (ratio ~2).
    np.testing.assert_allclose(ratios, 16.0, rtol=0.05)


def test_a_batch_mixing_rotor_and_ideal_runs_equals_its_single_runs():
    rotor_run = make_scenario(
        OS4_HOVER,
        name="rotor_run",
        duration=1.0,
        initial={"position": [0.0, 0.0, 1.8]},
        rotors={"enabled": True, "max_speed": 300.0, "time_constant": 0.02},
    )
    ideal_run = make_scenario(OS4_HOVER, name="ideal_run", duration=1.0)
    batch = simulate([ideal_run, rotor_run])
    for run in (rotor_run, ideal_run):
        single = simulate(run)
        rows = batch.timeseries[batch.timeseries["run_id"] == run.fingerprint()]
        cols = single.timeseries.columns
        np.testing.assert_allclose(
            rows[cols].select_dtypes("number").to_numpy(),
            single.timeseries.select_dtypes("number").to_numpy(),
            rtol=1e-12,
            atol=1e-12,
        )
    fractions = batch.summary.set_index("scenario")["rotor_saturation_fraction"]
    assert np.isnan(fractions["ideal_run"]) and fractions["rotor_run"] > 0.0
