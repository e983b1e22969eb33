r"""The batched closed-loop simulation: many runs and controllers as one set of array lanes.

Every (run, controller) pair of the scenarios given to :func:`simulate` is one *lane* of a
state array of shape (L, 12). Lanes of the same controller type share one controller object
whose gains are arrays over its lanes, so a sweep of any size is a single time loop. At each
control sample t_k = k dt the controllers compute their inputs, which are held (zero-order
hold) while the plant is integrated by fixed-step RK4 to t_{k+1}. Wind and disturbances are
sampled at t_k and held likewise.

A lane whose state leaves the sanity envelope or becomes non-finite is *diverged*: its state
is frozen at the last good value, its inputs are zeroed, its recorded signals after that time
are NaN and its metrics are NaN; the other lanes are unaffected, because every operation of
the loop is elementwise over lanes.

Two optional hardware models sit in the loop only when a scenario asks for them: sensors
(:mod:`quadsim.sensors`) between the plant state and the controllers, which then see a noisy,
biased, delayed measurement; and rotors (:mod:`quadsim.rotors`) between the controllers and the
plant, which then gets the thrust and torques of the clipped, lagged rotor speeds and their
residual speed Omega for the gyroscopic term.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from . import metrics as metric_fns
from .allocator import tune_allocator
from .controllers import CONTROLLER_TYPES, CascadedController, ReferenceSample
from .errors import FieldProblem, ScenarioError
from .integrators import RK4
from .model import (
    INPUT_NAMES,
    PHI,
    PSI,
    STATE_NAMES,
    THETA,
    Exogenous,
    VehicleParams,
    state_derivative,
)
from .rotors import RotorModel
from .schema import Scenario, VehicleSpec
from .schema.scenario import SinusoidDisturbance, StepDisturbance
from .sensors import STATE_GROUPS, SensorModel, sensor_seed_sequence
from .wind import scenario_wind_series

ProgressCallback = Callable[[int, int], None]
#: Controller types whose constructors take the scenario's fractional method.
FRACTIONAL_CONTROLLER_TYPES = ("fosmc", "robust_fosmc", "adaptive_fosmc")
AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
DIAGNOSTIC_NAMES = ("phi_d", "theta_d", "guard", "s_z", "s_phi", "s_theta", "s_psi")
#: Diagnostics recorded only when a controller of the batch produces them (switching gain k and
#: equivalent control u_eq of the robust/adaptive sliding-mode laws).
EXTRA_DIAGNOSTIC_PREFIXES = ("k_", "ueq_")
#: Samples x lanes of one block of :func:`summarize` (2**19 doubles, 4 MiB: an L2 cache).
_SUMMARY_BLOCK_VALUES = 2**19


def vehicle_params(specs: Sequence[VehicleSpec]) -> VehicleParams:
    """Stack vehicle specs into batched :class:`VehicleParams`."""
    return VehicleParams(
        mass=np.array([s.mass for s in specs], dtype=float),
        inertia=np.array([s.inertia for s in specs], dtype=float),
        drag=np.array([s.drag for s in specs], dtype=float),
        rot_drag=np.array([s.rot_drag for s in specs], dtype=float),
        rotor_inertia=np.array([s.rotor_inertia for s in specs], dtype=float),
        gravity=np.array([s.gravity for s in specs], dtype=float),
    )


@dataclass(frozen=True)
class Lane:
    """One simulated vehicle: run ``run`` of the batch flown by its controller ``controller``."""

    run: int
    controller: int


@dataclass
class SimulationResult:
    """What :func:`simulate` returns.

    Attributes
    ----------
    scenarios : list of Scenario
        The simulated scenarios, in run order.
    summary : pandas.DataFrame
        One row per run and controller: identifiers, parameters and the metric columns
        ``<signal>_<metric>``.
    timeseries : pandas.DataFrame
        Long table, one row per run, controller and kept sample (see ``output.decimation``).
    wall_time : float
        Seconds spent in the simulation loop and metrics.
    """

    scenarios: list[Scenario]
    summary: pd.DataFrame
    timeseries: pd.DataFrame
    wall_time: float
    lanes: list[Lane] = field(default_factory=list)
    #: The backend that ran the time loop, ``numpy`` or ``numba``.
    backend: str = "numpy"


class BatchSimulation:
    """Build the lanes of a batch of scenarios and run them in one time loop.

    All scenarios of a batch must share ``duration``, ``dt``, ``substeps`` and the fractional
    method (they define the time grid and the operators); everything else may differ per run.
    """

    def __init__(self, scenarios: Sequence[Scenario]):
        if not scenarios:
            raise ValueError("nothing to simulate: the batch is empty")
        first = scenarios[0]
        for s in scenarios[1:]:
            for key in ("duration", "dt", "substeps", "backend"):
                if getattr(s, key) != getattr(first, key):
                    raise ValueError(f"runs of one batch must share {key}")
            if s.fractional != first.fractional:
                raise ValueError("runs of one batch must share the fractional method")
        self.scenarios = list(scenarios)
        self.dt = first.dt
        self.n_steps = first.n_steps
        self.substeps = first.substeps
        self.t = np.arange(self.n_steps + 1) * self.dt
        self.lanes = [
            Lane(r, c) for r, s in enumerate(self.scenarios) for c in range(len(s.controllers))
        ]
        n_lanes = len(self.lanes)
        run_of_lane = np.array([lane.run for lane in self.lanes])
        self.run_of_lane = run_of_lane

        self.design = vehicle_params([self.scenarios[lane.run].vehicle for lane in self.lanes])
        plants = [s.plant_vehicle for s in self.scenarios]
        self.plant = vehicle_params([plants[lane.run] for lane in self.lanes])

        self._build_references(run_of_lane)
        self._build_exogenous(run_of_lane)
        self._build_controllers()
        self._build_hardware()
        self.initial_state = self._initial_state()
        env = [self.scenarios[lane.run].envelope for lane in self.lanes]
        bounds = np.empty((n_lanes, 12))
        bounds[:, 0:3] = np.array([e.position for e in env])[:, None]
        bounds[:, 3:6] = np.array([e.velocity for e in env])[:, None]
        bounds[:, 6:8] = np.deg2rad([e.tilt_deg for e in env])[:, None]
        bounds[:, 8] = np.inf  # yaw is not wrapped and may grow on a circle
        bounds[:, 9:12] = np.array([e.rate for e in env])[:, None]
        self.envelope = bounds
        self.backend = self._select_backend(first.backend)

    # -- construction -------------------------------------------------------------------------

    def _build_references(self, run_of_lane: np.ndarray) -> None:
        keys: dict[str, int] = {}
        traj_of_run = []
        self.trajectories = []
        for s in self.scenarios:
            key = s.trajectory.model_dump_json()
            if key not in keys:
                keys[key] = len(self.trajectories)
                self.trajectories.append(s.trajectory.build())
            traj_of_run.append(keys[key])
        self.traj_of_run = np.array(traj_of_run)
        self.traj_of_lane = self.traj_of_run[run_of_lane]
        refs = [tr.evaluate(self.t) for tr in self.trajectories]
        # Time-major layout (N+1, U, ...) so that one sample is a contiguous slice.
        self.ref_pos = np.stack([r.pos for r in refs], axis=1)
        self.ref_vel = np.stack([r.vel for r in refs], axis=1)
        self.ref_acc = np.stack([r.acc for r in refs], axis=1)
        self.ref_yaw = np.stack([r.yaw for r in refs], axis=1)
        self.ref_yaw_rate = np.stack([r.yaw_rate for r in refs], axis=1)
        self.ref_yaw_acc = np.stack([r.yaw_acc for r in refs], axis=1)

    def reference(self, k: int) -> ReferenceSample:
        idx = self.traj_of_lane
        return ReferenceSample(
            pos=self.ref_pos[k, idx],
            vel=self.ref_vel[k, idx],
            acc=self.ref_acc[k, idx],
            yaw=self.ref_yaw[k, idx],
            yaw_rate=self.ref_yaw_rate[k, idx],
            yaw_acc=self.ref_yaw_acc[k, idx],
        )

    def _reference_rows(self, k: int, rows: slice | np.ndarray) -> ReferenceSample:
        return ReferenceSample(
            self.ref_pos[k, rows],
            self.ref_vel[k, rows],
            self.ref_acc[k, rows],
            self.ref_yaw[k, rows],
            self.ref_yaw_rate[k, rows],
            self.ref_yaw_acc[k, rows],
        )

    def _build_exogenous(self, run_of_lane: np.ndarray) -> None:
        n_lanes = len(run_of_lane)
        self.wind = np.array([self.scenarios[r].wind.constant for r in run_of_lane], dtype=float)
        # Each distinct disturbance is evaluated once per sample and added to its lanes.
        self.disturbances: list[tuple[StepDisturbance | SinusoidDisturbance, np.ndarray]] = []
        index: dict[str, int] = {}
        for r, s in enumerate(self.scenarios):
            lanes_of_run = np.flatnonzero(run_of_lane == r)
            for d in s.disturbances:
                key = d.model_dump_json()
                if key not in index:
                    index[key] = len(self.disturbances)
                    self.disturbances.append((d, np.zeros(n_lanes, dtype=bool)))
                self.disturbances[index[key]][1][lanes_of_run] = True
        self._exo = Exogenous.zeros(n_lanes)
        self._exo.wind[...] = self.wind
        # Turbulence and gusts: the whole wind history per run, (N+1, R, 3), or None (calm).
        altitudes = self.ref_pos[:, self.traj_of_run, 2].mean(axis=0)
        self.wind_series = scenario_wind_series(self.scenarios, self.t, altitudes)

    def exogenous(self, t: float) -> Exogenous:
        exo = self._exo
        if self.wind_series is not None:
            exo.wind[...] = self.wind_series[round(t / self.dt), self.run_of_lane]
        if self.disturbances:
            exo.force[...] = 0.0
            exo.torque[...] = 0.0
            for d, mask in self.disturbances:
                value = disturbance_value(d, t)
                if value != 0.0:
                    target = exo.force if d.target == "force" else exo.torque
                    target[mask, AXIS_INDEX[d.axis]] += value
        return exo

    def _build_controllers(self) -> None:
        groups: dict[str, list[int]] = {}
        for i, lane in enumerate(self.lanes):
            spec = self.scenarios[lane.run].controllers[lane.controller]
            key = spec.type + (f":{spec.switching}" if hasattr(spec, "switching") else "")
            groups.setdefault(key, []).append(i)
        fractional = self.scenarios[0].fractional
        self.controllers: list[tuple[CascadedController, np.ndarray]] = []
        for lane_ids in groups.values():
            ids = np.array(lane_ids)
            specs = [
                self.scenarios[self.lanes[i].run].controllers[self.lanes[i].controller]
                for i in lane_ids
            ]
            cls = CONTROLLER_TYPES[specs[0].type]
            design = self.design.take(ids)
            options = {}
            if specs[0].type in FRACTIONAL_CONTROLLER_TYPES:
                options = {"fractional_method": fractional.method, **fractional.options}
            controller = cls(specs, design, self.dt, self.n_steps + 1, **options)
            self.controllers.append((controller, ids))

    def _build_hardware(self) -> None:
        """Rotor and sensor models of the lanes whose runs ask for them (None if none does)."""
        runs = [self.scenarios[lane.run] for lane in self.lanes]
        self.rotor_lanes = np.array([i for i, s in enumerate(runs) if s.rotors.enabled], dtype=int)
        self.rotors: RotorModel | None = None
        if self.rotor_lanes.size:
            # The allocation uses the plant's rotor coefficients (an ideal mixer); the plant
            # schema has no rotor-coefficient deviations, so they equal the design's.
            plants = [runs[i].plant_vehicle for i in self.rotor_lanes]
            self.rotors = RotorModel(
                [v.thrust_coeff for v in plants],
                [v.torque_coeff for v in plants],
                [v.arm_length for v in plants],
                [runs[i].rotors.max_speed or np.inf for i in self.rotor_lanes],
                [runs[i].rotors.time_constant for i in self.rotor_lanes],
            )
        sensor_runs = [r for r, s in enumerate(self.scenarios) if s.sensors is not None]
        self.sensor_lanes = np.flatnonzero(np.isin(self.run_of_lane, sensor_runs))
        self.sensors: SensorModel | None = None
        if self.sensor_lanes.size:
            specs = [runs[i].sensors for i in self.sensor_lanes]
            position = {r: j for j, r in enumerate(sensor_runs)}
            self.sensors = SensorModel(
                np.array([_per_state(s.noise_std) for s in specs]),
                np.array([_per_state(s.bias) for s in specs]),
                np.array([round(s.delay / self.dt) for s in specs]),
                np.array([position[self.run_of_lane[i]] for i in self.sensor_lanes]),
                [sensor_seed_sequence(self.scenarios[r]) for r in sensor_runs],
            )

    def _initial_state(self) -> np.ndarray:
        state = np.zeros((len(self.lanes), 12))
        ref0 = self.reference(0)
        for i, lane in enumerate(self.lanes):
            init = self.scenarios[lane.run].initial
            state[i, 0:3] = init.position if init.position is not None else ref0.pos[i]
            state[i, 3:6] = init.velocity
            if init.attitude_deg is not None:
                state[i, 6:9] = np.deg2rad(init.attitude_deg)
            else:
                state[i, 8] = ref0.yaw[i]
            state[i, 9:12] = init.rates
        return state

    # -- the loop -----------------------------------------------------------------------------

    def _select_backend(self, requested: str) -> str:
        """``numpy`` or ``numba``: the one that runs the loop (see ``Scenario.backend``)."""
        if requested == "numpy":
            return "numpy"
        from . import kernels

        reason = kernels.unsupported_reason(self)
        if reason is None:
            return "numba"
        if requested == "numba":
            raise ScenarioError(
                self.scenarios[0].name,
                [
                    FieldProblem(
                        "backend", f"numba cannot run this scenario: {reason}", "auto, numpy"
                    )
                ],
            )
        return "numpy"

    def run(self, progress: ProgressCallback | None = None) -> dict[str, np.ndarray]:
        """Integrate every lane over the whole time grid; returns the full-rate records.

        Every record is indexed (sample, lane, ...): ``states`` (N+1, L, 12), ``inputs``
        (N+1, L, 4), one (N+1, L) array per diagnostic, and ``diverged_at`` (L,), the first
        sample outside the envelope or -1. The memory layout is the backend's (the compiled
        one returns views of component-major arrays), so index them, don't rely on strides.
        """
        tune_allocator()  # mid-sized temporaries from reused memory, not fresh pages
        if self.backend == "numba":
            from .kernels import run_compiled

            return run_compiled(self, progress)
        n_lanes, n_samples = len(self.lanes), self.n_steps + 1
        states = np.empty((n_samples, n_lanes, 12))
        inputs = np.empty((n_samples, n_lanes, 4))
        diagnostics = {name: np.full((n_samples, n_lanes), np.nan) for name in DIAGNOSTIC_NAMES}
        diverged_at = np.full(n_lanes, -1, dtype=np.int64)
        alive = np.ones(n_lanes, dtype=bool)
        # Hardware records, full-lane so that divergence handling indexes them like the states.
        hardware: dict[str, np.ndarray] = {}
        rotors, rotor_lanes = self.rotors, self.rotor_lanes
        lagged = rotors is not None and rotors.has_lag
        if rotors is not None:
            hardware["rotor_speed"] = np.full((n_samples, n_lanes, 4), np.nan)
            hardware["rotor_saturated"] = np.full((n_samples, n_lanes), np.nan)
        if self.sensors is not None:
            hardware["measured"] = np.full((n_samples, n_lanes, 12), np.nan)

        state = self.initial_state.copy()
        for controller, ids in self.controllers:
            controller.reset(state[ids])
        rk4 = RK4()
        plant = self.plant
        h = self.dt / self.substeps
        u = np.zeros((n_lanes, 4))
        report_every = max(1, self.n_steps // 200)
        # Per controller: its lanes as a slice when contiguous (views, no gathers) and the
        # trajectory rows of its reference (a length-1 slice that broadcasts when all its lanes
        # fly one trajectory), so that a sample's reference is a few views, not copies.
        groups = [
            (controller, _lane_selector(ids), _lane_selector(self.traj_of_lane[ids], shared=True))
            for controller, ids in self.controllers
        ]

        for k in range(n_samples):
            seen = state  # what the controllers measure
            if self.sensors is not None:
                seen = state.copy()
                seen[self.sensor_lanes] = self.sensors.measure(state[self.sensor_lanes])
                hardware["measured"][k, self.sensor_lanes] = seen[self.sensor_lanes]
            for controller, ids, traj in groups:
                u[ids] = controller.compute(seen[ids], self._reference_rows(k, traj))
                for name, values in controller.diagnostics.items():
                    if name not in diagnostics:  # a controller's own diagnostic, e.g. robust k
                        diagnostics[name] = np.full((n_samples, n_lanes), np.nan)
                    diagnostics[name][k, ids] = values
            u[~alive] = 0.0
            if rotors is not None:
                # The commands become rotor speeds; the plant gets what those speeds produce.
                rotors.set_command(u[rotor_lanes])
                u[rotor_lanes], omega = rotors.inputs_at(0.0)
                u[~alive] = 0.0
                hardware["rotor_speed"][k, rotor_lanes] = rotors.speed_at(0.0)
                hardware["rotor_saturated"][k, rotor_lanes] = rotors.saturated
            states[k] = state
            inputs[k] = u
            if k == self.n_steps:
                break
            exo = self.exogenous(k * self.dt)
            if rotors is not None:
                exo.rotor_residual[rotor_lanes] = omega

            def derivative(
                _t: float, y: np.ndarray, _u=u, _exo=exo, _t0=k * self.dt, _alive=alive
            ) -> np.ndarray:
                if lagged:
                    # Lagged rotor speeds vary within the step: evaluate them at the stage time.
                    _u = _u.copy()
                    _u[rotor_lanes], _exo.rotor_residual[rotor_lanes] = rotors.inputs_at(_t - _t0)
                    _u[~_alive] = 0.0
                return state_derivative(y, _u, plant, _exo)

            new_state = state
            for sub in range(self.substeps):
                new_state = rk4.step(derivative, k * self.dt + sub * h, new_state, h)
            if rotors is not None:
                rotors.advance(self.dt)
            # NaN fails the comparison, so non-finite states count as outside the envelope.
            inside = np.all(np.abs(new_state) <= self.envelope, axis=1)
            newly = alive & ~inside
            if newly.any():
                diverged_at[newly] = k + 1
                alive &= inside
                new_state[newly] = state[newly]
            state = new_state
            if progress is not None and (k % report_every == 0):
                progress(k, self.n_steps)
        if progress is not None:
            progress(self.n_steps, self.n_steps)

        for i in np.flatnonzero(diverged_at >= 0):
            states[diverged_at[i] :, i] = np.nan
            inputs[diverged_at[i] :, i] = np.nan
            for values in (*diagnostics.values(), *hardware.values()):
                values[diverged_at[i] :, i] = np.nan
        return {
            "states": states,
            "inputs": inputs,
            "diverged_at": diverged_at,
            **diagnostics,
            **hardware,
        }


def _per_state(groups) -> np.ndarray:
    """A sensor noise/bias spec as one value per state component, shape (12,)."""
    out = np.empty(12)
    for name, columns in STATE_GROUPS.items():
        out[columns] = getattr(groups, name)
    return out


def _lane_selector(ids: np.ndarray, shared: bool = False) -> slice | np.ndarray:
    """``ids`` as a slice when they are consecutive (basic indexing gives views); with
    ``shared``, a length-1 slice when all ids are equal (its rows broadcast over the lanes)."""
    if shared and ids.size and np.all(ids == ids[0]):
        return slice(int(ids[0]), int(ids[0]) + 1)
    if ids.size and np.array_equal(ids, np.arange(ids[0], ids[0] + ids.size)):
        return slice(int(ids[0]), int(ids[0]) + ids.size)
    return ids


def disturbance_value(d: StepDisturbance | SinusoidDisturbance, t: float) -> float:
    """Value of a disturbance at time t [N or N m]; 0 outside [t_start, t_end)."""
    if t < d.t_start or (d.t_end is not None and t >= d.t_end):
        return 0.0
    if isinstance(d, StepDisturbance):
        return d.magnitude
    return d.offset + d.amplitude * np.sin(2 * np.pi * d.frequency * (t - d.t_start) + d.phase)


# -- results ---------------------------------------------------------------------------------


def summarize(sim: BatchSimulation, records: dict[str, np.ndarray]) -> pd.DataFrame:
    """The summary table: one row per lane with its metrics."""
    t = sim.t
    states, inputs = records["states"], records["inputs"]
    n_lanes = len(sim.lanes)
    columns: dict[str, np.ndarray | list] = {}
    # One fingerprint per run, not per lane: each is a JSON dump and a hash of the scenario.
    fingerprints = [s.fingerprint() for s in sim.scenarios]
    columns["run_id"] = [fingerprints[lane.run] for lane in sim.lanes]
    columns["scenario"] = [sim.scenarios[lane.run].name for lane in sim.lanes]
    columns["run_index"] = np.array([lane.run for lane in sim.lanes])
    specs = [sim.scenarios[lane.run].controllers[lane.controller] for lane in sim.lanes]
    columns["controller"] = [s.name for s in specs]
    columns["controller_type"] = [s.type for s in specs]
    columns["design_mass"] = sim.design.mass
    columns["plant_mass"] = sim.plant.mass

    metric_rows: dict[str, np.ndarray] = {}
    # Metrics are per lane, so they are computed a block of lanes at a time: each block's
    # temporaries (a few per metric, N x block doubles each) stay in cache and are recycled by
    # the allocator, where whole-batch temporaries of hundreds of MB are fresh pages at every
    # operation (at 4096 lanes x 2000 steps, blocks took summarize from 2.6 s to 1.7-1.9 s).
    block = max(8, _SUMMARY_BLOCK_VALUES // t.size)
    blocks = []
    for u_traj in range(len(sim.trajectories)):
        ids = np.flatnonzero(sim.traj_of_lane == u_traj)
        blocks += [(u_traj, ids[i : i + block]) for i in range(0, ids.size, block)]
    for u_traj, lane_ids in blocks:
        rows = _lane_selector(lane_ids)  # a slice when consecutive: views, not gathers
        run0 = sim.scenarios[sim.lanes[lane_ids[0]].run]
        settings = metric_fns.MetricSettings(
            ss_window=run0.metrics.ss_window, settling_band=run0.metrics.settling_band
        )
        segments = sim.trajectories[u_traj].step_segments(run0.duration)
        signals = {
            "x": (states[:, rows, 0], sim.ref_pos[:, u_traj, 0][:, None]),
            "y": (states[:, rows, 1], sim.ref_pos[:, u_traj, 1][:, None]),
            "z": (states[:, rows, 2], sim.ref_pos[:, u_traj, 2][:, None]),
            "phi": (states[:, rows, PHI], records["phi_d"][:, rows]),
            "theta": (states[:, rows, THETA], records["theta_d"][:, rows]),
            "psi": (states[:, rows, PSI], sim.ref_yaw[:, u_traj][:, None]),
        }
        for axis, (output, reference) in signals.items():
            reference = np.broadcast_to(reference, output.shape)
            axis_segments = [s for s in segments if s.axis == AXIS_INDEX.get(axis, -1)]
            values = metric_fns.tracking_metrics(t, output, reference, axis_segments, settings)
            for name, v in values.items():
                _put(metric_rows, f"{axis}_{name}", lane_ids, v, n_lanes)
    max_tilt, guard_fraction = np.empty(n_lanes), np.empty(n_lanes)
    for start in range(0, n_lanes, block):
        rows = slice(start, min(n_lanes, start + block))
        lane_ids = np.arange(rows.start, rows.stop)
        for j, name in enumerate(INPUT_NAMES):
            values = metric_fns.input_metrics(t, inputs[:, rows, j])
            for metric, v in values.items():
                _put(metric_rows, f"{name}_{metric}", lane_ids, v, n_lanes)
        with np.errstate(invalid="ignore"):
            cos_tilt = np.cos(states[:, rows, PHI])
            cos_tilt *= np.cos(states[:, rows, THETA])
            # The tilt arccos(cos_tilt) is non-finite exactly where cos_tilt is NaN (a
            # non-finite attitude), and arccos decreases, so the largest tilt is that of the
            # smallest cos_tilt: one arccos per lane instead of one per sample.
            finite = ~np.isnan(cos_tilt).any(axis=0)
            smallest = cos_tilt.min(axis=0)
            tilt = np.degrees(np.arccos(np.clip(smallest, -1.0, 1.0)))
        max_tilt[rows] = np.where(finite, tilt, np.nan)
        guard_fraction[rows] = np.where(
            finite, np.nan_to_num(records["guard"][:, rows]).mean(axis=0), np.nan
        )
    metric_rows["max_tilt_deg"] = max_tilt
    metric_rows["guard_fraction"] = guard_fraction
    if "rotor_saturated" in records:
        # Fraction of samples with any rotor clipped; NaN without rotors or after divergence.
        saturated = records["rotor_saturated"]
        metric_rows["rotor_saturation_fraction"] = np.where(
            np.isfinite(saturated).all(axis=0), np.nan_to_num(saturated).mean(axis=0), np.nan
        )
    diverged_at = records["diverged_at"]
    metric_rows["diverged"] = diverged_at >= 0
    metric_rows["t_diverged"] = np.where(diverged_at >= 0, diverged_at * sim.dt, np.nan)
    columns.update(metric_rows)
    return pd.DataFrame(columns)


def _put(rows: dict[str, np.ndarray], key: str, ids: np.ndarray, v: np.ndarray, n: int) -> None:
    if key not in rows:
        rows[key] = np.full(n, np.nan)
    rows[key][ids] = v


def timeseries_frame(sim: BatchSimulation, records: dict[str, np.ndarray]) -> pd.DataFrame:
    """The long time-series table, decimated as each run's ``output`` asks."""
    frames = []
    states, inputs = records["states"], records["inputs"]
    for i, lane in enumerate(sim.lanes):
        scenario = sim.scenarios[lane.run]
        out = scenario.output
        if not out.timeseries:
            continue
        keep = np.arange(0, sim.n_steps + 1, out.decimation)
        u_traj = sim.traj_of_lane[i]
        cols: dict[str, np.ndarray | str] = {
            "run_id": scenario.fingerprint(),
            "controller": scenario.controllers[lane.controller].name,
            "step": keep,
            "t": sim.t[keep],
        }
        groups = set(out.signals)
        ref_pos = sim.ref_pos[keep, u_traj]
        ref_att = np.column_stack(
            [records["phi_d"][keep, i], records["theta_d"][keep, i], sim.ref_yaw[keep, u_traj]]
        )
        if "state" in groups:
            for j, name in enumerate(STATE_NAMES):
                cols[name] = states[keep, i, j]
            if scenario.sensors is not None:  # what the controllers saw
                for j, name in enumerate(STATE_NAMES):
                    cols[f"{name}_meas"] = records["measured"][keep, i, j]
        if "reference" in groups:
            for j, name in enumerate(("x", "y", "z")):
                cols[f"{name}_ref"] = ref_pos[:, j]
            for j, name in enumerate(("phi", "theta", "psi")):
                cols[f"{name}_ref"] = ref_att[:, j]
        if "error" in groups:
            for j, name in enumerate(("x", "y", "z")):
                cols[f"e_{name}"] = ref_pos[:, j] - states[keep, i, j]
            for j, name in enumerate(("phi", "theta", "psi")):
                cols[f"e_{name}"] = ref_att[:, j] - states[keep, i, 6 + j]
        if "input" in groups:
            # Each kept sample k also carries the extremes of the inputs over the samples it
            # stands for, [k, k + decimation): a switching law chatters from sample to sample,
            # and the kept sample alone aliases that into a constant-looking offset.
            low = np.minimum.reduceat(inputs[:, i, :], keep, axis=0)
            high = np.maximum.reduceat(inputs[:, i, :], keep, axis=0)
            for j, name in enumerate(INPUT_NAMES):
                cols[name] = inputs[keep, i, j]
                cols[f"{name}_min"] = low[:, j]
                cols[f"{name}_max"] = high[:, j]
            if scenario.rotors.enabled:
                for j in range(4):
                    cols[f"w{j + 1}"] = records["rotor_speed"][keep, i, j]
                cols["rotor_saturated"] = records["rotor_saturated"][keep, i]
        if "wind" in groups:
            for j, name in enumerate(("x", "y", "z")):
                cols[f"wind_{name}"] = (
                    np.full(keep.size, sim.wind[i, j])
                    if sim.wind_series is None
                    else sim.wind_series[keep, lane.run, j]
                )
        if "diagnostics" in groups:
            extra = [n for n in records if n.startswith(EXTRA_DIAGNOSTIC_PREFIXES)]
            for name in (*DIAGNOSTIC_NAMES, *extra):
                cols[name] = records[name][keep, i]
        frames.append(pd.DataFrame(cols))
    if not frames:
        return pd.DataFrame({"run_id": [], "controller": [], "step": [], "t": []})
    return pd.concat(frames, ignore_index=True)


def simulate(
    scenarios: Scenario | Sequence[Scenario], progress: ProgressCallback | None = None
) -> SimulationResult:
    """Simulate one scenario, or a batch of compatible scenarios as one batched run.

    Parameters
    ----------
    scenarios : Scenario or sequence of Scenario
        Runs sharing ``duration``, ``dt``, ``substeps`` and ``fractional``.
    progress : callable, optional
        Called as ``progress(step, n_steps)`` about 200 times per run.

    Returns
    -------
    SimulationResult
    """
    batch = [scenarios] if isinstance(scenarios, Scenario) else list(scenarios)
    start = time.perf_counter()
    sim = BatchSimulation(batch)
    records = sim.run(progress)
    summary = summarize(sim, records)
    timeseries = timeseries_frame(sim, records)
    return SimulationResult(
        scenarios=batch,
        summary=summary,
        timeseries=timeseries,
        wall_time=time.perf_counter() - start,
        lanes=sim.lanes,
        backend=sim.backend,
    )
