r"""The batched closed-loop simulation: many runs and controllers as one set of array lanes.

Every (run, controller) pair of the scenarios given to :func:`simulate` is one *lane*. Lanes of
the same controller type form one group with per-lane parameter rows, so a sweep of any size is
a single compiled time loop (:mod:`quadsim.simulation.loop`). At each control sample t_k = k dt the
controllers compute their inputs, which are held (zero-order hold) while the plant is
integrated by fixed-step RK4 to t_{k+1}. Wind and disturbances are sampled at t_k and held
likewise.

A lane whose state leaves the sanity envelope or becomes non-finite is *diverged*: its state
is frozen at the last good value, its inputs are zeroed, its recorded signals after that time
are NaN and its metrics are NaN; the other lanes are unaffected, because every lane runs its
own arithmetic.

Optional blocks sit in the loop only for the lanes whose scenarios ask for them: sensors
(:mod:`quadsim.plant.sensors`) between the plant state and the controllers, which then see a noisy,
biased, delayed measurement; rotors (:mod:`quadsim.plant.rotors`) between the controllers and the
plant, which then gets the thrust and torques of the clipped, lagged rotor speeds and their
residual speed Omega for the gyroscopic term; and a thrust limit ``thrust_limit``.

The numpy reference loop this compiled loop replaced lives on as the test suite's oracle
(``tests/oracle``): every controller, fractional method and hardware block is checked against
it to 1e-12 (``tests/simulation/test_compiled_equals_oracle.py``).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from ..controllers import registry
from ..controllers.base import N_CASCADE_STATE, cascade_params
from ..controllers.dry_run import ensure_checked
from ..foundation.allocator import POOL, owner, tune_allocator
from ..foundation.errors import FieldProblem, ScenarioError
from ..fractional import make_online_operator
from ..fractional.factory import bytes_per_sample
from ..plant.integrators import RK4
from ..plant.model import INPUT_NAMES, PHI, PSI, STATE_NAMES, THETA, VehicleParams
from ..plant.sensors import STATE_GROUPS, SensorNoise, sensor_seed_sequence
from ..plant.wind import scenario_wind_series
from ..schema import Scenario, VehicleSpec
from ..schema.scenario import SinusoidDisturbance, StepDisturbance
from . import loop
from . import metrics as metric_fns

if TYPE_CHECKING:
    import pandas as pd

ProgressCallback = Callable[[int, int], None]
AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
#: Per sample and lane, the doubles every lane holds: 12 states, 4 inputs, the cascade's
#: diagnostics (phi_d, theta_d, guard), and about 8 of the summary's temporaries (tilt, guard,
#: broadcast references, error signals of a block).
RECORD_DOUBLES = 12 + 4 + len(loop.STANDARD_DIAGNOSTICS) + 8
#: What one run may hold in memory at most, as a share of the memory available when it starts.
MEMORY_SHARE = 0.8
#: Samples x lanes of one block of :func:`summarize` (2**19 doubles, 4 MiB: an L2 cache).
_SUMMARY_BLOCK_VALUES = 2**19


_PARAM_FIELDS = ("mass", "inertia", "drag", "rot_drag", "rotor_inertia", "gravity")


def vehicle_params(
    specs: Sequence[VehicleSpec], updates: Sequence[dict[str, object]] | None = None
) -> VehicleParams:
    """Stack vehicle specs into batched :class:`VehicleParams`.

    ``updates`` (one mapping per spec, e.g. :meth:`PlantSpec.updates`) replace fields of the
    specs: the plant's parameters without a copy of each vehicle model.
    """
    if updates is None:
        columns = {f: [getattr(s, f) for s in specs] for f in _PARAM_FIELDS}
    else:
        columns = {f: [u.get(f, getattr(s, f)) for s, u in zip(specs, updates, strict=True)]
                   for f in _PARAM_FIELDS}  # fmt: skip
    return VehicleParams(**{f: np.array(v, dtype=float) for f, v in columns.items()})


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
    summary_columns, timeseries_columns : dict of str to array or list
        The same tables as columns (name to values, one per row). The frames are made from
        them at first use: a command that only writes them (``quadsim run``, through pyarrow)
        never imports pandas, a fifth of its start-up.
    """

    scenarios: list[Scenario]
    summary_columns: dict[str, np.ndarray | list]
    timeseries_columns: dict[str, np.ndarray | list]
    wall_time: float
    lanes: list[Lane] = field(default_factory=list)
    #: The implementation that ran the time loop (the compiled loop: ``numba``).
    backend: str = "numba"

    @cached_property
    def summary(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame(self.summary_columns)

    @cached_property
    def timeseries(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame(self.timeseries_columns)


class BatchSimulation:
    """Build the lanes of a batch of scenarios and run them in one compiled time loop.

    All scenarios of a batch must share ``duration``, ``dt``, ``substeps`` and the fractional
    method (they define the time grid and the operators); everything else may differ per run.

    Attributes
    ----------
    lanes : list of Lane
    controllers : list of (type of Controller, ndarray of lane ids)
        One group per controller type present.
    diagnostic_names : tuple of str
        Every per-sample diagnostic recorded: the cascade's, then the laws' (NaN on the lanes
        of a type that does not produce it).
    """

    def __init__(self, scenarios: Sequence[Scenario]):
        if not scenarios:
            raise ValueError("nothing to simulate: the batch is empty")
        first = scenarios[0]
        for s in scenarios[1:]:
            for key in ("duration", "dt", "substeps"):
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
        self.backend = "numba"
        _check_memory(self.scenarios)

        self.design = vehicle_params([self.scenarios[lane.run].vehicle for lane in self.lanes])
        plants = [s.plant.updates(s.vehicle) for s in self.scenarios]
        self.plant = vehicle_params(
            [self.scenarios[lane.run].vehicle for lane in self.lanes],
            [plants[lane.run] for lane in self.lanes],
        )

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

    def _build_exogenous(self, run_of_lane: np.ndarray) -> None:
        n_lanes = len(run_of_lane)
        self.wind = np.array([self.scenarios[r].wind.constant for r in run_of_lane], dtype=float)
        # Each distinct disturbance is evaluated once per sample and added to its lanes.
        self.disturbances: list[tuple[StepDisturbance | SinusoidDisturbance, np.ndarray]] = []
        index: dict[str, int] = {}
        for r, s in enumerate(self.scenarios):
            if not s.disturbances:
                continue
            lanes_of_run = np.flatnonzero(run_of_lane == r)
            for d in s.disturbances:
                key = d.model_dump_json()
                if key not in index:
                    index[key] = len(self.disturbances)
                    self.disturbances.append((d, np.zeros(n_lanes, dtype=bool)))
                self.disturbances[index[key]][1][lanes_of_run] = True
        # Turbulence and gusts: the whole wind history per run, (N+1, R, 3), or None (calm).
        altitudes = self.ref_pos[:, self.traj_of_run, 2].mean(axis=0)
        self.wind_series = scenario_wind_series(self.scenarios, self.t, altitudes)

    def _build_controllers(self) -> None:
        groups: dict[str, list[int]] = {}
        for i, lane in enumerate(self.lanes):
            spec = self.scenarios[lane.run].controllers[lane.controller]
            groups.setdefault(spec.type, []).append(i)
        fractional = self.scenarios[0].fractional
        self.controllers: list[tuple[type, np.ndarray]] = []
        self._groups = []
        names = list(loop.STANDARD_DIAGNOSTICS)
        for type_name, lane_ids in groups.items():
            cls = registry.get(type_name)
            ids = np.array(lane_ids)
            specs = [
                self.scenarios[self.lanes[i].run].controllers[self.lanes[i].controller]
                for i in lane_ids
            ]
            design = self.design.take(ids)
            params = np.ascontiguousarray(cls.params(specs, design, self.dt), dtype=float)
            ensure_checked(cls, params, design, self.dt)  # the law's first-use check
            orders = cls.fractional_orders(params)
            if len(orders) != cls.n_fractional:
                raise RuntimeError(
                    f"controller {type_name!r} declares {cls.n_fractional} fractional "
                    f"operator(s) but fractional_orders gave {len(orders)}"
                )
            operators = tuple(
                make_online_operator(
                    fractional.method, order, self.dt, (len(ids), 4), self.n_steps + 1,
                    **fractional.options,
                )
                for order in orders
            )  # fmt: skip
            for name in cls.diagnostics:
                if name not in names:
                    names.append(name)
            self.controllers.append((cls, ids))
            self._groups.append((cls, ids, specs, params, operators))
        self.diagnostic_names = tuple(names)

    def _build_hardware(self) -> None:
        """Per-lane arrays of the thrust limit, rotor and sensor models (inert where off)."""
        runs = [self.scenarios[lane.run] for lane in self.lanes]
        n_lanes = len(runs)
        thrust_max = np.array(
            [np.nan if s.thrust_limit is None else s.thrust_limit for s in runs], dtype=float
        )
        self.rotor_lanes = np.array([i for i, s in enumerate(runs) if s.rotors.enabled], dtype=int)
        rotor_on = np.zeros(n_lanes, dtype=np.bool_)
        rotor_on[self.rotor_lanes] = True
        coeffs = np.ones((3, n_lanes))
        max_sq = np.full(n_lanes, np.inf)
        rate = np.zeros(n_lanes)
        for i in self.rotor_lanes:
            # The allocation uses the plant's rotor coefficients (an ideal mixer); the plant
            # schema has no rotor-coefficient deviations, so they equal the design's.
            vehicle = runs[i].plant_vehicle
            coeffs[:, i] = (vehicle.thrust_coeff, vehicle.torque_coeff, vehicle.arm_length)
            if runs[i].rotors.max_speed is not None:
                max_sq[i] = runs[i].rotors.max_speed ** 2
            tau = runs[i].rotors.time_constant
            rate[i] = 1.0 / tau if tau > 0 else 0.0
        sensor_runs = [r for r, s in enumerate(self.scenarios) if s.sensors is not None]
        self.sensor_lanes = np.flatnonzero(np.isin(self.run_of_lane, sensor_runs))
        sensor_on = np.zeros(n_lanes, dtype=np.bool_)
        sensor_on[self.sensor_lanes] = True
        bias, std = np.zeros((n_lanes, 12)), np.zeros((n_lanes, 12))
        delay = np.zeros(n_lanes, dtype=np.int64)
        sensor_run = np.zeros(n_lanes, dtype=np.int64)
        position = {r: j for j, r in enumerate(sensor_runs)}
        for i in self.sensor_lanes:
            spec = runs[i].sensors
            bias[i], std[i] = _per_state(spec.bias), _per_state(spec.noise_std)
            delay[i] = round(spec.delay / self.dt)
            sensor_run[i] = position[self.run_of_lane[i]]
        ring = int(delay.max(initial=0)) + 1
        self._sensor_noise = (
            SensorNoise([sensor_seed_sequence(self.scenarios[r]) for r in sensor_runs])
            if sensor_runs
            else None
        )
        self.hardware = loop.Hardware(
            thrust_max=thrust_max,
            rotor_on=rotor_on,
            rotor_b=np.ascontiguousarray(coeffs[0]),
            rotor_d=np.ascontiguousarray(coeffs[1]),
            rotor_arm=np.ascontiguousarray(coeffs[2]),
            rotor_max_sq=max_sq,
            rotor_rate=rate,
            rotor_command=np.zeros((n_lanes, 4)),
            rotor_speed=np.zeros((n_lanes, 4)),
            sensor_on=sensor_on,
            sensor_bias=bias,
            sensor_std=std,
            sensor_delay=delay,
            sensor_run=sensor_run,
            sensor_ring=np.zeros((n_lanes if sensor_runs else 1, ring, 12)),
            sensor_normals=np.zeros((1, 1, 12)),
        )

    def _initial_state(self) -> np.ndarray:
        state = np.zeros((len(self.lanes), 12))
        idx = self.traj_of_lane
        for i, lane in enumerate(self.lanes):
            init = self.scenarios[lane.run].initial
            state[i, 0:3] = init.position if init.position is not None else self.ref_pos[0, idx[i]]
            state[i, 3:6] = init.velocity
            if init.attitude_deg is not None:
                state[i, 6:9] = np.deg2rad(init.attitude_deg)
            else:
                state[i, 8] = self.ref_yaw[0, idx[i]]
            state[i, 9:12] = init.rates
        return state

    # -- the loop -----------------------------------------------------------------------------

    def run(self, progress: ProgressCallback | None = None) -> dict[str, np.ndarray]:
        """Integrate every lane over the whole time grid; returns the full-rate records.

        Every record is indexed (sample, lane, ...): ``states`` (N+1, L, 12), ``inputs``
        (N+1, L, 4), one (N+1, L) array per diagnostic (:attr:`diagnostic_names`),
        ``diverged_at`` (L,), the first sample outside the envelope or -1, and with rotors
        ``rotor_speed`` (N+1, L, 4) and ``rotor_saturated``, with sensors ``measured``
        (N+1, L, 12). They are views of component-major arrays, so index them, don't rely on
        strides.
        """
        tune_allocator()  # mid-sized temporaries from reused memory, not fresh pages
        n_lanes, n_samples = len(self.lanes), self.n_steps + 1
        rotors, sensors = self.rotor_lanes.size > 0, self.sensor_lanes.size > 0
        names = self.diagnostic_names
        records = loop.Records(
            states=POOL.empty((12, n_lanes, n_samples)),
            inputs=POOL.empty((4, n_lanes, n_samples)),
            diag=POOL.empty((len(names), n_lanes, n_samples)),
            rotor_speed=POOL.full((4, n_lanes, n_samples), np.nan) if rotors else _EMPTY[4],
            rotor_saturated=POOL.full((1, n_lanes, n_samples), np.nan) if rotors else _EMPTY[1],
            measured=POOL.full((12, n_lanes, n_samples), np.nan) if sensors else _EMPTY[12],
        )
        status = loop.Status(
            state=np.ascontiguousarray(self.initial_state, dtype=float).copy(),
            alive=np.ones(n_lanes, dtype=np.bool_),
            diverged_at=np.full(n_lanes, -1, dtype=np.int64),
            envelope=np.ascontiguousarray(self.envelope, dtype=float),
        )
        runs = []
        for cls, ids, specs, params, operators in self._groups:
            slots = np.array([names.index(n) for n in cls.diagnostics], dtype=np.int64)
            missing = [i for i in range(len(loop.STANDARD_DIAGNOSTICS), len(names))
                       if i not in slots]  # fmt: skip
            if missing:
                records.diag[np.ix_(missing, ids)] = np.nan
            for op in operators:
                op.reset()
            start = status.state[ids]
            cascade_state = np.zeros((len(ids), N_CASCADE_STATE))
            # The command filter rests at the initial attitude, its rate zero.
            cascade_state[:, 0:2] = start[:, PHI : THETA + 1]
            cascade_state[:, 4:6] = start[:, PHI : THETA + 1]
            design = self.design.take(ids)
            group = loop.Group(
                lanes=np.ascontiguousarray(ids, dtype=np.int64),
                params=params,
                state=np.ascontiguousarray(cls.init(params), dtype=float).reshape(len(ids), -1),
                cascade_params=cascade_params(specs, self.dt),
                cascade_state=cascade_state,
                design=np.ascontiguousarray(
                    np.column_stack(
                        [design.mass, design.gravity, design.inertia, design.drag, design.rot_drag]
                    )  # fmt: skip
                ),
                diag_slot=slots,
            )
            banks = tuple(op.compiled_bank() for op in operators)
            runs.append(loop.GroupRun(loop.compiled_loop(cls), group, operators, banks, len(slots)))

        chunks = {op.chunk_length for _, _, _, _, ops in self._groups for op in ops}
        chunks.discard(None)
        chunk = min(chunks) if chunks else 256
        if any(c % chunk for c in chunks):
            raise RuntimeError("fractional operators of one batch must share near_field")
        rk = RK4()
        grid = loop.Grid(self.dt, self.dt / self.substeps, self.substeps, self.n_steps,
                         np.ascontiguousarray(rk.A, dtype=float),
                         np.ascontiguousarray(rk.b, dtype=float),
                         np.ascontiguousarray(rk.c, dtype=float))  # fmt: skip
        shared = (grid, self._refs(), self._plant(), self._exo(n_samples), self.hardware,
                  records, status)  # fmt: skip
        noise = self._sensor_noise

        def before_chunk(k0: int, k1: int) -> loop.Hardware:
            return self.hardware._replace(sensor_normals=noise.block(k1 - k0))

        loop.run_chunks(runs, n_samples, chunk, shared,
                        before_chunk if noise is not None else None, progress)  # fmt: skip

        diverged_at = status.diverged_at
        states = records.states.transpose(2, 1, 0)
        inputs = records.inputs.transpose(2, 1, 0)
        diag = records.diag.transpose(0, 2, 1)
        out = {"states": states, "inputs": inputs, "diverged_at": diverged_at}
        out.update({name: diag[i] for i, name in enumerate(names)})
        if rotors:
            out["rotor_speed"] = records.rotor_speed.transpose(2, 1, 0)
            out["rotor_saturated"] = records.rotor_saturated[0].T
        if sensors:
            out["measured"] = records.measured.transpose(2, 1, 0)
        for i in np.flatnonzero(diverged_at >= 0):
            for values in out.values():
                if values is not diverged_at:
                    values[diverged_at[i] :, i] = np.nan
        return out

    def release_buffers(self) -> list[np.ndarray]:
        """Detach the fractional operators' large buffers (see
        :meth:`~quadsim.fractional.OnlineFractionalOperator.release_buffers`); the simulation
        cannot run again afterwards."""
        out: list[np.ndarray] = []
        for *_, operators in self._groups:
            for op in operators:
                out += op.release_buffers()
        return out

    def _refs(self) -> loop.Refs:
        def c(a: np.ndarray) -> np.ndarray:
            return np.ascontiguousarray(a, dtype=float)

        return loop.Refs(
            np.ascontiguousarray(self.traj_of_lane, dtype=np.int64), c(self.ref_pos),
            c(self.ref_vel), c(self.ref_acc), c(self.ref_yaw), c(self.ref_yaw_rate),
            c(self.ref_yaw_acc),
        )  # fmt: skip

    def _plant(self) -> loop.Plant:
        p = self.plant
        return loop.Plant(*(np.ascontiguousarray(a, dtype=float) for a in (
            p.mass, p.inertia, p.drag, p.rot_drag, p.rotor_inertia, p.gravity)))  # fmt: skip

    def _exo(self, n_samples: int) -> loop.Exo:
        n_lanes, n_dist = len(self.lanes), len(self.disturbances)
        dist_values = np.zeros((n_dist, n_samples))
        dist_target = np.zeros(n_dist, dtype=np.int64)
        dist_axis = np.zeros(n_dist, dtype=np.int64)
        dist_mask = np.zeros((n_dist, n_lanes), dtype=np.bool_)
        for i, (d, mask) in enumerate(self.disturbances):
            dist_values[i] = [disturbance_value(d, k * self.dt) for k in range(n_samples)]
            dist_target[i] = 0 if d.target == "force" else 1
            dist_axis[i] = AXIS_INDEX[d.axis]
            dist_mask[i] = mask
        series = self.wind_series
        return loop.Exo(
            wind=np.ascontiguousarray(self.wind, dtype=float),
            wind_series=(
                np.zeros((1, 1, 3)) if series is None else np.ascontiguousarray(series, dtype=float)
            ),
            use_series=series is not None,
            run_of_lane=np.ascontiguousarray(self.run_of_lane, dtype=np.int64),
            dist_values=dist_values,
            dist_target=dist_target,
            dist_axis=dist_axis,
            dist_mask=dist_mask,
        )


#: Placeholder records of absent hardware (same rank and dtype, never written).
_EMPTY = {n: np.zeros((n, 1, 1)) for n in (1, 4, 12)}


def bytes_per_lane(scenario: Scenario, controller_type: str) -> int:
    """Estimated peak bytes of one lane: full-rate records plus fractional operator state.

    Derived from the controller's declaration: its diagnostics (recorded per sample) and its
    fractional operators (four channels each, at the scenario's method's cost).
    """
    cls = registry.get(controller_type)
    samples = scenario.n_steps + 1
    doubles = RECORD_DOUBLES + len(cls.diagnostics)
    if scenario.rotors.enabled:
        doubles += 5
    if scenario.sensors is not None:
        doubles += 12
    total = 8 * samples * doubles
    per_channel = bytes_per_sample(scenario.fractional.method, samples, scenario.fractional.options)
    return int(total + cls.n_fractional * 4 * per_channel * samples)


def _available_memory() -> int | None:
    """Bytes of memory available to a new allocation (MemAvailable), None if unknown."""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _check_memory(scenarios: Sequence[Scenario]) -> None:
    """Refuse, before allocating anything, a batch whose records cannot fit in memory."""
    need = sum(bytes_per_lane(s, c.type) for s in scenarios for c in s.controllers)
    available = _available_memory()
    if available is not None and need > MEMORY_SHARE * available and POOL.idle_bytes:
        POOL.clear()  # the idle arrays of earlier batches go back to the system first
        available = _available_memory()
    if available is None or need <= MEMORY_SHARE * available:
        return
    first = scenarios[0]
    raise ScenarioError(
        first.name,
        [
            FieldProblem(
                "duration",
                f"the run needs about {need / 2**30:.1f} GiB for its full-rate records "
                f"({first.n_steps + 1} samples of {len(scenarios)} run(s)), more than "
                f"{MEMORY_SHARE:.0%} of the {available / 2**30:.1f} GiB available",
                "a shorter duration, a larger dt, fewer controllers, or a sweep "
                "(quadsim sweep --max-memory) that runs the points in chunks",
            )
        ],
    )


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
    import pandas as pd

    return pd.DataFrame(summary_columns(sim, records))


def summary_columns(
    sim: BatchSimulation, records: dict[str, np.ndarray]
) -> dict[str, np.ndarray | list]:
    """The columns of :func:`summarize`'s table."""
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

    def tracking_block(
        item: tuple[int, np.ndarray, tuple[str, ...]],
    ) -> list[tuple[str, np.ndarray, np.ndarray]]:
        u_traj, lane_ids, axes = item
        rows = _lane_selector(lane_ids)  # a slice when consecutive: views, not gathers
        run0 = sim.scenarios[sim.lanes[lane_ids[0]].run]
        settings = metric_fns.MetricSettings(
            ss_window=run0.metrics.ss_window, settling_band=run0.metrics.settling_band
        )
        segments = sim.trajectories[u_traj].step_segments(run0.duration)
        out = []
        for axis in axes:
            if axis in ("x", "y", "z"):
                j = "xyz".index(axis)
                output, reference = states[:, rows, j], sim.ref_pos[:, u_traj, j][:, None]
            elif axis == "psi":
                output, reference = states[:, rows, PSI], sim.ref_yaw[:, u_traj][:, None]
            else:
                angle = PHI if axis == "phi" else THETA
                output, reference = states[:, rows, angle], records[f"{axis}_d"][:, rows]
            reference = np.broadcast_to(reference, output.shape)
            axis_segments = [s for s in segments if s.axis == AXIS_INDEX.get(axis, -1)]
            values = metric_fns.tracking_metrics(t, output, reference, axis_segments, settings)
            out += [(f"{axis}_{name}", lane_ids, v) for name, v in values.items()]
        return out

    max_tilt, guard_fraction = np.empty(n_lanes), np.empty(n_lanes)

    def lane_block(start: int) -> list[tuple[str, np.ndarray, np.ndarray]]:
        rows = slice(start, min(n_lanes, start + block))
        lane_ids = np.arange(rows.start, rows.stop)
        out = []
        for j, name in enumerate(INPUT_NAMES):
            values = metric_fns.input_metrics(t, inputs[:, rows, j])
            out += [(f"{name}_{metric}", lane_ids, v) for metric, v in values.items()]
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
        return out

    # The blocks are independent and their numpy work releases the GIL: they run on the
    # loop's threads (results merged here, in block order, so the table is the same).
    # With fewer blocks than threads (a handful of lanes is one block), one task per block
    # and tracked signal, so that the threads share its six signals; otherwise one per block
    # (its signals one after the other: fewer, larger tasks, measured 0.01 s faster at 4096).
    if len(blocks) < loop.threads():
        tasks = [(tracking_block, (u, ids, TRACKED[i:i + 1])) for u, ids in blocks
                 for i in range(len(TRACKED))]  # fmt: skip
    else:
        tasks = [(tracking_block, (u, ids, TRACKED)) for u, ids in blocks]
    tasks += [(lane_block, start) for start in range(0, n_lanes, block)]
    for result in loop.map_on_threads(lambda task: task[0](task[1]), tasks):
        for key, lane_ids, v in result:
            _put(metric_rows, key, lane_ids, v, n_lanes)
    # The paper's model has no actuator limit: a thrust below zero is what the law commands
    # and the plant receives unless ``thrust_limit`` (or the rotor model) clips it.
    u1 = inputs[:, :, 0]
    with np.errstate(invalid="ignore"):
        negative = (u1 < 0).mean(axis=0)
    metric_rows["thrust_negative_fraction"] = np.where(
        np.isfinite(u1).all(axis=0), negative, np.nan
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
    return columns


#: The signals whose tracking metrics the summary holds, in its column order.
TRACKED = ("x", "y", "z", "phi", "theta", "psi")


def _put(rows: dict[str, np.ndarray], key: str, ids: np.ndarray, v: np.ndarray, n: int) -> None:
    if key not in rows:
        rows[key] = np.full(n, np.nan)
    rows[key][ids] = v


def timeseries_frame(sim: BatchSimulation, records: dict[str, np.ndarray]) -> pd.DataFrame:
    """The long time-series table, decimated as each run's ``output`` asks."""
    import pandas as pd

    return pd.DataFrame(timeseries_columns(sim, records))


def timeseries_columns(
    sim: BatchSimulation, records: dict[str, np.ndarray]
) -> dict[str, np.ndarray | list]:
    """The columns of :func:`timeseries_frame`'s table: each lane's block of rows, one after
    the other; a column some lanes lack (sensors or rotors on some runs only) is NaN there."""
    states, inputs = records["states"], records["inputs"]
    lanes = [i for i, lane in enumerate(sim.lanes) if sim.scenarios[lane.run].output.timeseries]
    if not lanes:
        return {"run_id": [], "controller": [], "step": [], "t": []}
    # Once per run with a time series, in this thread (a fingerprint is Python work).
    runs = {sim.lanes[i].run for i in lanes}
    fingerprints = {r: sim.scenarios[r].fingerprint() for r in sorted(runs)}

    def lane_columns(i: int) -> dict[str, np.ndarray | str]:
        lane = sim.lanes[i]
        scenario = sim.scenarios[lane.run]
        out = scenario.output
        keep = np.arange(0, sim.n_steps + 1, out.decimation)
        u_traj = sim.traj_of_lane[i]
        cols: dict[str, np.ndarray | str] = {
            "run_id": fingerprints[lane.run],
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
            for name in sim.diagnostic_names:
                cols[name] = records[name][keep, i]
        return cols

    # Each lane's gathers and reductions release the GIL: a few lanes share the loop's threads.
    return _stack_blocks(loop.map_on_threads(lane_columns, lanes))


def _stack_blocks(blocks: list[dict[str, np.ndarray | str]]) -> dict[str, np.ndarray | list]:
    """One table of the blocks' rows, as ``pandas.concat`` of their frames would give: the
    columns in order of first appearance; a string value stands for its whole block; a
    column missing from a block is NaN there (every optional column holds floats)."""
    lengths = [len(block["step"]) for block in blocks]
    names = list(dict.fromkeys(name for block in blocks for name in block))
    out: dict[str, np.ndarray | list] = {}
    for name in names:
        if all(isinstance(block.get(name), str) for block in blocks):
            out[name] = [v for block, n in zip(blocks, lengths, strict=True)
                         for v in [block[name]] * n]  # fmt: skip
            continue
        parts = [np.full(n, np.nan) if name not in block else np.asarray(block[name])
                 for block, n in zip(blocks, lengths, strict=True)]  # fmt: skip
        out[name] = np.concatenate(parts)
    return out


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
    summary = summary_columns(sim, records)
    timeseries = timeseries_columns(sim, records)
    # The large arrays go back to the pool for the next batch (quadsim.foundation.allocator): the
    # records' own arrays once their views are dropped, and the operators' buffers.
    owners = list({id(owner(v)): owner(v) for v in records.values()}.values())
    del records
    owners += sim.release_buffers()
    POOL.give(owners)
    return SimulationResult(
        scenarios=batch,
        summary_columns=summary,
        timeseries_columns=timeseries,
        wall_time=time.perf_counter() - start,
        lanes=sim.lanes,
        backend=sim.backend,
    )
