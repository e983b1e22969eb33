"""The numpy reference loop: an independent implementation of the closed loop.

This is quadsim's time loop as it stood before the compiled core (numpy, vectorised over the
lanes, one class per controller), kept as the oracle the compiled loop is checked against
(``tests/simulation/test_compiled_equals_oracle.py``). It reuses only the *construction* of a
:class:`quadsim.simulation.batch.BatchSimulation` (references, plant and design parameters, wind,
disturbances, hardware settings) and computes everything per sample on its own: the control
laws (``tests/oracle/*.py``), the plant and RK4 (``plant.py``), rotors and sensors.
"""

from __future__ import annotations

import numpy as np

from quadsim.plant.model import Exogenous
from quadsim.plant.sensors import sensor_seed_sequence
from quadsim.simulation.batch import AXIS_INDEX, BatchSimulation, _per_state, disturbance_value

from .cascade import ReferenceSample
from .fbl import FeedbackLinearization
from .fixed_time import FixedTimeFOSMC
from .fopid import FOPID
from .pid import PID
from .plant import RK4, state_derivative
from .robust import AdaptiveFractionalSlidingMode, RobustFractionalSlidingMode
from .rotors import RotorModel
from .sensors import SensorModel
from .sliding_mode import FractionalSlidingMode, SlidingMode

#: The numpy implementation of each built-in controller type.
ORACLE_CONTROLLERS = {
    "fbl": FeedbackLinearization,
    "fosmc": FractionalSlidingMode,
    "smc": SlidingMode,
    "robust_fosmc": RobustFractionalSlidingMode,
    "adaptive_fosmc": AdaptiveFractionalSlidingMode,
    "pid": PID,
    "fopid": FOPID,
    "ft_fosmc": FixedTimeFOSMC,
}
FRACTIONAL = ("fosmc", "robust_fosmc", "adaptive_fosmc", "fopid", "ft_fosmc")


def _controllers(sim: BatchSimulation, oracles: dict) -> list:
    groups: dict[str, list[int]] = {}
    for i, lane in enumerate(sim.lanes):
        spec = sim.scenarios[lane.run].controllers[lane.controller]
        key = spec.type + (f":{spec.switching}" if hasattr(spec, "switching") else "")
        groups.setdefault(key, []).append(i)
    fractional = sim.scenarios[0].fractional
    out = []
    for lane_ids in groups.values():
        ids = np.array(lane_ids)
        specs = [sim.scenarios[sim.lanes[i].run].controllers[sim.lanes[i].controller]
                 for i in lane_ids]  # fmt: skip
        cls = oracles[specs[0].type]
        options = {}
        if specs[0].type in FRACTIONAL:
            options = {"fractional_method": fractional.method, **fractional.options}
        out.append((cls(specs, sim.design.take(ids), sim.dt, sim.n_steps + 1, **options), ids))
    return out


def _hardware(sim: BatchSimulation):
    runs = [sim.scenarios[lane.run] for lane in sim.lanes]
    rotors = None
    if sim.rotor_lanes.size:
        plants = [runs[i].plant_vehicle for i in sim.rotor_lanes]
        rotors = RotorModel(
            [v.thrust_coeff for v in plants],
            [v.torque_coeff for v in plants],
            [v.arm_length for v in plants],
            [runs[i].rotors.max_speed or np.inf for i in sim.rotor_lanes],
            [runs[i].rotors.time_constant for i in sim.rotor_lanes],
        )
    sensors = None
    sensor_runs = [r for r, s in enumerate(sim.scenarios) if s.sensors is not None]
    if sim.sensor_lanes.size:
        specs = [runs[i].sensors for i in sim.sensor_lanes]
        position = {r: j for j, r in enumerate(sensor_runs)}
        sensors = SensorModel(
            np.array([_per_state(s.noise_std) for s in specs]),
            np.array([_per_state(s.bias) for s in specs]),
            np.array([round(s.delay / sim.dt) for s in specs]),
            np.array([position[sim.run_of_lane[i]] for i in sim.sensor_lanes]),
            [sensor_seed_sequence(sim.scenarios[r]) for r in sensor_runs],
        )
    return rotors, sensors


def oracle_records(sim: BatchSimulation, oracles: dict | None = None) -> dict[str, np.ndarray]:
    """The records of :meth:`BatchSimulation.run`, computed by the numpy reference loop."""
    oracles = ORACLE_CONTROLLERS if oracles is None else oracles
    controllers = _controllers(sim, oracles)
    rotors, sensors = _hardware(sim)
    rotor_lanes, sensor_lanes = sim.rotor_lanes, sim.sensor_lanes
    n_lanes, n_samples = len(sim.lanes), sim.n_steps + 1
    states = np.empty((n_samples, n_lanes, 12))
    inputs = np.empty((n_samples, n_lanes, 4))
    diagnostics = {name: np.full((n_samples, n_lanes), np.nan) for name in sim.diagnostic_names}
    diverged_at = np.full(n_lanes, -1, dtype=np.int64)
    alive = np.ones(n_lanes, dtype=bool)
    hardware: dict[str, np.ndarray] = {}
    lagged = rotors is not None and rotors.has_lag
    if rotors is not None:
        hardware["rotor_speed"] = np.full((n_samples, n_lanes, 4), np.nan)
        hardware["rotor_saturated"] = np.full((n_samples, n_lanes), np.nan)
    if sensors is not None:
        hardware["measured"] = np.full((n_samples, n_lanes, 12), np.nan)
    thrust_max = np.array(
        [np.inf if sim.scenarios[lane.run].thrust_limit is None
         else sim.scenarios[lane.run].thrust_limit for lane in sim.lanes]
    )  # fmt: skip

    state = sim.initial_state.copy()
    for controller, ids in controllers:
        controller.reset(state[ids])
    rk4 = RK4()
    plant = sim.plant
    h = sim.dt / sim.substeps
    u = np.zeros((n_lanes, 4))
    exo = Exogenous.zeros(n_lanes)
    for k in range(n_samples):
        seen = state
        if sensors is not None:
            seen = state.copy()
            seen[sensor_lanes] = sensors.measure(state[sensor_lanes])
            hardware["measured"][k, sensor_lanes] = seen[sensor_lanes]
        for controller, ids in controllers:
            traj = sim.traj_of_lane[ids]
            ref = ReferenceSample(
                sim.ref_pos[k, traj], sim.ref_vel[k, traj], sim.ref_acc[k, traj],
                sim.ref_yaw[k, traj], sim.ref_yaw_rate[k, traj], sim.ref_yaw_acc[k, traj],
            )  # fmt: skip
            u[ids] = controller.compute(seen[ids], ref)
            for name, values in controller.diagnostics.items():
                diagnostics[name][k, ids] = values
        u[~alive] = 0.0
        u[:, 0] = np.where(np.isfinite(thrust_max), np.clip(u[:, 0], 0.0, thrust_max), u[:, 0])
        if rotors is not None:
            rotors.set_command(u[rotor_lanes])
            u[rotor_lanes], omega = rotors.inputs_at(0.0)
            u[~alive] = 0.0
            hardware["rotor_speed"][k, rotor_lanes] = rotors.speed_at(0.0)
            hardware["rotor_saturated"][k, rotor_lanes] = rotors.saturated
        states[k] = state
        inputs[k] = u
        if k == sim.n_steps:
            break
        t = k * sim.dt
        exo.wind[...] = sim.wind if sim.wind_series is None else sim.wind_series[k, sim.run_of_lane]
        exo.force[...] = 0.0
        exo.torque[...] = 0.0
        for d, mask in sim.disturbances:
            value = disturbance_value(d, t)
            if value != 0.0:
                target = exo.force if d.target == "force" else exo.torque
                target[mask, AXIS_INDEX[d.axis]] += value
        exo.rotor_residual[...] = 0.0
        if rotors is not None:
            exo.rotor_residual[rotor_lanes] = omega

        def derivative(_t, y, _u=u, _t0=t, _alive=alive):
            if lagged:
                _u = _u.copy()
                _u[rotor_lanes], exo.rotor_residual[rotor_lanes] = rotors.inputs_at(_t - _t0)
                _u[~_alive] = 0.0
            return state_derivative(y, _u, plant, exo)

        new_state = state
        for sub in range(sim.substeps):
            new_state = rk4.step(derivative, t + sub * h, new_state, h)
        if rotors is not None:
            rotors.advance(sim.dt)
        inside = np.all(np.abs(new_state) <= sim.envelope, axis=1)
        newly = alive & ~inside
        if newly.any():
            diverged_at[newly] = k + 1
            alive &= inside
            new_state[newly] = state[newly]
        state = new_state

    for i in np.flatnonzero(diverged_at >= 0):
        states[diverged_at[i] :, i] = np.nan
        inputs[diverged_at[i] :, i] = np.nan
        for values in (*diagnostics.values(), *hardware.values()):
            values[diverged_at[i] :, i] = np.nan
    guard = diagnostics["guard"]
    diagnostics["guard"] = np.where(np.isnan(guard), np.nan, guard.astype(float))
    return {"states": states, "inputs": inputs, "diverged_at": diverged_at, **diagnostics,
            **hardware}  # fmt: skip
