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

The loop computes every metric online (:mod:`quadsim.simulation.online_metrics`) and keeps a
lane's samples only when they are asked for (:mod:`quadsim.simulation.records`): for a time
series to write, at its decimation, or as the full-rate records of :meth:`BatchSimulation.run`.
The summary (:mod:`quadsim.simulation.summary`) and time-series (:mod:`.timeseries`) tables are
made from them; :mod:`.memory` says what a batch needs.

Optional blocks sit in the loop only for the lanes whose scenarios ask for them: sensors
(:mod:`quadsim.plant.sensors`) between the plant state and the controllers, which then see a noisy,
biased, delayed measurement; rotors (:mod:`quadsim.plant.rotors`) between the controllers and the
plant, which then gets the thrust and torques of the clipped, lagged rotor speeds and their
residual speed Omega for the gyroscopic term; and a thrust limit ``thrust_limit``.

A numpy reference loop of the same model is the test suite's oracle (``tests/oracle``):
every controller, fractional method and hardware block is checked against it to 1e-12
(``tests/simulation/test_compiled_equals_oracle.py``).
"""

from __future__ import annotations

import operator
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property, partial
from itertools import chain, repeat
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..controllers import registry
from ..controllers.base import N_CASCADE_STATE, cascade_params
from ..controllers.dry_run import ensure_checked
from ..foundation.allocator import POOL, owner, paused_collector, tune_allocator
from ..fractional import make_online_operator
from ..plant.model import PHI, THETA, VehicleParams
from ..plant.sensors import STATE_GROUPS, SensorNoise, sensor_seed_sequence
from ..plant.trajectories import Trajectory
from ..plant.wind import scenario_wind_series
from ..schema import PlantSpec, Scenario, VehicleSpec
from ..schema.scenario import SinusoidDisturbance, StepDisturbance
from . import driver, loop
from . import online_metrics as online
from . import records as kept
from .memory import (
    MEMORY_SHARE,
    SeriesRequest,
    batch_runs_bytes,
    bytes_per_lane,
    check_memory,
    output_decimation,
    series_of,
    trajectory_json,
)
from .metrics import MetricSettings
from .records import RunOutput
from .summary import summarize, summary_columns
from .timeseries import timeseries_columns, timeseries_frame

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "MEMORY_SHARE",
    "BatchSimulation",
    "Lane",
    "RunOutput",
    "SimulationResult",
    "bytes_per_lane",
    "simulate",
    "summarize",
    "summary_columns",
    "timeseries_columns",
    "timeseries_frame",
]

ProgressCallback = Callable[[int, int], None]
AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


_PARAM_FIELDS = ("mass", "inertia", "drag", "rot_drag", "rotor_inertia", "gravity")
_PARAMETERS = operator.attrgetter(*_PARAM_FIELDS)
#: The initial state's fields, and their defaults (at rest where the reference starts).
_INITIAL = operator.attrgetter("position", "velocity", "attitude_deg", "rates")
_AT_REST = (None, (0.0, 0.0, 0.0), None, (0.0, 0.0, 0.0))
#: The envelope's bounds: position [m], velocity [m/s], tilt [deg], rate [rad/s].
_ENVELOPE = operator.attrgetter("position", "velocity", "tilt_deg", "rate")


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


def _per_lane(values: list, run_of_lane: np.ndarray) -> np.ndarray:
    """Per-run values (numbers or tuples of them) as a per-lane float array; runs that share
    their values (the usual case) make one row, broadcast to every lane."""
    first = values[0]
    if values.count(first) == len(values):
        row = np.array([first], dtype=float)
        return np.broadcast_to(row, (run_of_lane.size, *row.shape[1:])).copy()
    return np.array(values, dtype=float)[run_of_lane]


def _run_parameters(vehicles: list, plants: list) -> tuple[VehicleParams, VehicleParams]:
    """The design and plant parameters of each run: the distinct design models read once (the
    runs of a sweep often share one), the plant's deviations applied column by column."""
    read = list(map(_PARAMETERS, vehicles))
    index = {row: i for i, row in enumerate(dict.fromkeys(read))}
    rows = np.array([(m, *i, *d, *k, j, g) for m, i, d, k, j, g in index], dtype=float)
    design = rows[list(map(index.__getitem__, read))]
    plant = design.copy()
    changed: dict[str, tuple[list, list]] = {}
    deviating = [r for r, row in enumerate(map(_DEVIATIONS, plants)) if row != _NO_DEVIATION]
    for run in deviating:
        for name, value in plants[run].updates(vehicles[run]).items():
            runs, values = changed.setdefault(name, ([], []))
            runs.append(run)
            values.append(value)
    for name, (runs, values) in changed.items():
        plant[runs, _PARAM_COLUMNS[name]] = values
    return _parameters(design), _parameters(plant)


#: Every field of a plant spec that may change the design model, and their values when none
#: does (:meth:`quadsim.schema.PlantSpec.updates`).
_DEVIATIONS = operator.attrgetter(*PlantSpec.model_fields)
_NO_DEVIATION = (None,) * len(PlantSpec.model_fields)


#: Columns of each vehicle parameter in a flat row (mass, inertia, drag, rot_drag, Jr, g).
_PARAM_COLUMNS: dict[str, int | slice] = {
    "mass": 0, "inertia": slice(1, 4), "drag": slice(4, 7),
    "rot_drag": slice(7, 10), "rotor_inertia": 10, "gravity": 11,
}  # fmt: skip


def _parameters(flat: np.ndarray) -> VehicleParams:
    return VehicleParams(**{f: np.ascontiguousarray(flat[:, _PARAM_COLUMNS[f]])
                            for f in _PARAM_FIELDS})  # fmt: skip


_HEIGHT = operator.attrgetter("height")
_ENABLED = operator.attrgetter("enabled")
_TURBULENCE = operator.attrgetter("turbulence")
_GUSTS = operator.attrgetter("gusts")
_CONSTANT = operator.attrgetter("constant")
_SS_WINDOW = operator.attrgetter("ss_window")
_SETTLING_BAND = operator.attrgetter("settling_band")

#: The fields of a scenario the batch reads, each once per run.
_RUN_FIELDS = ("duration", "dt", "substeps", "fractional", "controllers", "vehicle", "plant",
               "trajectory", "wind", "disturbances", "initial", "envelope", "thrust_limit",
               "rotors", "sensors", "ground", "metrics", "output")  # fmt: skip


class _Runs(NamedTuple):
    """The runs' fields, one list per field (run order)."""

    duration: list
    dt: list
    substeps: list
    fractional: list
    controllers: list
    vehicle: list
    plant: list
    trajectory: list
    wind: list
    disturbances: list
    initial: list
    envelope: list
    thrust_limit: list
    rotors: list
    sensors: list
    ground: list
    metrics: list
    output: list


def _read_runs(runs: Sequence[Scenario]) -> _Runs:
    # a list per field, each made by one C-level pass (no per-run tuples to take apart)
    return _Runs(*(list(map(operator.attrgetter(f), runs)) for f in _RUN_FIELDS))


def _check_compatible(runs: _Runs) -> None:
    """Runs of one batch share their time grid and fractional method."""
    for key in ("duration", "dt", "substeps"):
        if len(set(getattr(runs, key))) > 1:
            raise ValueError(f"runs of one batch must share {key}")
    methods = list(map(operator.attrgetter("method"), runs.fractional))
    options = list(map(operator.attrgetter("options"), runs.fractional))
    if len(set(methods)) > 1 or options.count(options[0]) < len(options):
        raise ValueError("runs of one batch must share the fractional method")


class Lane(NamedTuple):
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
        Every per-sample diagnostic kept: the cascade's, then the laws' (NaN on the lanes
        of a type that does not produce it).
    controller_specs : list of ControllerSpec
        Each lane's controller.
    metric_settings : MetricSettings
        The settings the lanes share (the steady-state window and settling band are each
        run's own, in :attr:`metric_plan`).
    metric_plan : MetricPlan
        What the online metrics need (:func:`quadsim.simulation.online_metrics.metric_plan`).
    timeseries_every : ndarray of int
        Each run's time-series decimation (``output.decimation``), 0 for a run that writes
        none.

    The constructor refuses a batch whose time series (the scenarios' ``output``) cannot fit
    in memory (:func:`quadsim.simulation.memory.check_memory`); :meth:`integrate` and
    :meth:`run` check again for the samples they are asked to keep.
    """

    def __init__(self, scenarios: Sequence[Scenario]):
        # Thousands of runs make many small lists and tuples: without the collector's passes
        # over every scenario alive (foundation.allocator.paused_collector).
        with paused_collector():
            self._build(scenarios)

    def _build(self, scenarios: Sequence[Scenario]) -> None:
        if not scenarios:
            raise ValueError("nothing to simulate: the batch is empty")
        self.scenarios = runs = list(scenarios)
        first = runs[0]
        # What every lane of a run shares, read once per run; the lanes take it by index.
        self._runs = fields = _read_runs(runs)
        _check_compatible(fields)
        self.dt = first.dt
        self.n_steps = first.n_steps
        self.substeps = first.substeps
        self.t = np.arange(self.n_steps + 1) * self.dt
        self.backend = "numba"
        per_run = list(map(len, fields.controllers))
        self.run_of_lane = run_of_lane = np.repeat(np.arange(len(runs)), per_run)
        self._lane_start = np.concatenate([[0], np.cumsum(per_run)])
        in_run = np.arange(run_of_lane.size) - self._lane_start[run_of_lane]
        # Lane._make of each (run, controller) pair, with no Python call per lane
        pairs = zip(run_of_lane.tolist(), in_run.tolist(), strict=True)
        self.lanes = list(map(partial(tuple.__new__, Lane), pairs))
        self.controller_specs = list(chain.from_iterable(fields.controllers))
        trajectory_keys = list(map(trajectory_json, fields.trajectory))
        need = batch_runs_bytes(runs, fields.controllers, fields.rotors, fields.sensors,
                                fields.output, fields.wind, trajectory_keys)  # fmt: skip
        check_memory(runs, "output", need=need)

        design, plant = _run_parameters(fields.vehicle, fields.plant)
        self.design = design.take(run_of_lane)
        self.plant = plant.take(run_of_lane)
        heights = np.fromiter(map(_HEIGHT, fields.ground), float, count=len(runs))
        enabled = np.fromiter(map(_ENABLED, fields.ground), bool, count=len(runs))
        self._ground = np.where(enabled, heights, np.nan)[run_of_lane]
        self._build_references(trajectory_keys)
        self._build_exogenous()
        self._build_controllers()
        self._build_hardware()
        self.initial_state = self._initial_state()
        rows = _per_lane(list(map(_ENVELOPE, fields.envelope)), run_of_lane)
        bounds = np.empty((len(self.lanes), 12))
        bounds[:, 0:3] = rows[:, 0:1]
        bounds[:, 3:6] = rows[:, 1:2]
        bounds[:, 6:8] = np.deg2rad(rows[:, 2:3])
        bounds[:, 8] = np.inf  # yaw is not wrapped and may grow on a circle
        bounds[:, 9:12] = rows[:, 3:4]
        self.envelope = bounds
        self.metric_settings = MetricSettings()
        self.metric_plan = self._metric_plan()
        self.timeseries_every = np.fromiter(map(output_decimation, fields.output), np.int64,
                                            count=len(runs))  # fmt: skip

    # -- construction -------------------------------------------------------------------------

    def _build_references(self, keys: list) -> None:
        index: dict = {}
        traj_of_run = []
        self.trajectories: list[Trajectory] = []
        for trajectory, key in zip(self._runs.trajectory, keys, strict=True):
            if key not in index:
                index[key] = len(self.trajectories)
                self.trajectories.append(trajectory.build())
            traj_of_run.append(index[key])
        self.traj_of_run = np.array(traj_of_run, dtype=np.int64)
        self.traj_of_lane = self.traj_of_run[self.run_of_lane]
        refs = [tr.evaluate(self.t) for tr in self.trajectories]
        # Time-major layout (N+1, U, ...) so that one sample is a contiguous slice.
        self.ref_pos = np.stack([r.pos for r in refs], axis=1)
        self.ref_vel = np.stack([r.vel for r in refs], axis=1)
        self.ref_acc = np.stack([r.acc for r in refs], axis=1)
        self.ref_yaw = np.stack([r.yaw for r in refs], axis=1)
        self.ref_yaw_rate = np.stack([r.yaw_rate for r in refs], axis=1)
        self.ref_yaw_acc = np.stack([r.yaw_acc for r in refs], axis=1)

    def _build_exogenous(self) -> None:
        n_lanes = len(self.lanes)
        winds = self._runs.wind
        self.wind = _per_lane(list(map(_CONSTANT, winds)), self.run_of_lane)
        # Each distinct disturbance is evaluated once per sample and added to its lanes.
        self.disturbances: list[tuple[StepDisturbance | SinusoidDisturbance, np.ndarray]] = []
        index: dict = {}
        start = self._lane_start
        for r, disturbances in enumerate(self._runs.disturbances):
            for d in disturbances:
                key = d.model_dump_json()
                if key not in index:
                    index[key] = len(self.disturbances)
                    self.disturbances.append((d, np.zeros(n_lanes, dtype=bool)))
                self.disturbances[index[key]][1][start[r] : start[r + 1]] = True
        # Turbulence and gusts: the whole wind history per run, (N+1, R, 3), or None (calm).
        self.wind_series = None
        turbulent = any(map(operator.is_not, map(_TURBULENCE, winds), repeat(None)))
        if turbulent or any(map(_GUSTS, winds)):
            altitudes = self.ref_pos[:, self.traj_of_run, 2].mean(axis=0)
            self.wind_series = scenario_wind_series(self.scenarios, self.t, altitudes)

    def _build_controllers(self) -> None:
        types = list(map(operator.attrgetter("type"), self.controller_specs))
        groups: dict[str, list[int]] = {}
        for i, type_name in enumerate(types):
            groups.setdefault(type_name, []).append(i)
        fractional = self.scenarios[0].fractional
        self.controllers: list[tuple[type, np.ndarray]] = []
        self._groups = []
        names = list(loop.STANDARD_DIAGNOSTICS)
        for type_name, lane_ids in groups.items():
            cls = registry.get(type_name)
            ids = np.array(lane_ids)
            specs = [self.controller_specs[i] for i in lane_ids]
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
        runs, lanes_of, fields = self.scenarios, self.run_of_lane, self._runs
        n_lanes = len(self.lanes)
        limits = [np.nan if x is None else x for x in fields.thrust_limit]
        thrust_max = _per_lane(limits, lanes_of)
        rotor_runs = [r for r, rotors in enumerate(fields.rotors) if rotors.enabled]
        sensor_runs = [r for r, sensors in enumerate(fields.sensors) if sensors is not None]
        self.rotor_lanes = (np.flatnonzero(np.isin(lanes_of, rotor_runs)) if rotor_runs
                            else np.zeros(0, dtype=np.int64))  # fmt: skip
        rotor_on = np.zeros(n_lanes, dtype=np.bool_)
        rotor_on[self.rotor_lanes] = True
        coeffs = np.ones((3, n_lanes))
        max_sq = np.full(n_lanes, np.inf)
        rate = np.zeros(n_lanes)
        for i in self.rotor_lanes:
            run = runs[lanes_of[i]]
            # The allocation uses the plant's rotor coefficients (an ideal mixer); the plant
            # schema has no rotor-coefficient deviations, so they equal the design's.
            vehicle = run.plant_vehicle
            coeffs[:, i] = (vehicle.thrust_coeff, vehicle.torque_coeff, vehicle.arm_length)
            if run.rotors.max_speed is not None:
                max_sq[i] = run.rotors.max_speed**2
            tau = run.rotors.time_constant
            rate[i] = 1.0 / tau if tau > 0 else 0.0
        self.sensor_lanes = (np.flatnonzero(np.isin(lanes_of, sensor_runs)) if sensor_runs
                             else np.zeros(0, dtype=np.int64))  # fmt: skip
        sensor_on = np.zeros(n_lanes, dtype=np.bool_)
        sensor_on[self.sensor_lanes] = True
        bias, std = np.zeros((n_lanes, 12)), np.zeros((n_lanes, 12))
        delay = np.zeros(n_lanes, dtype=np.int64)
        sensor_run = np.zeros(n_lanes, dtype=np.int64)
        position = {r: j for j, r in enumerate(sensor_runs)}
        for i in self.sensor_lanes:
            spec = runs[lanes_of[i]].sensors
            bias[i], std[i] = _per_state(spec.bias), _per_state(spec.noise_std)
            delay[i] = round(spec.delay / self.dt)
            sensor_run[i] = position[lanes_of[i]]
        ring = int(delay.max(initial=0)) + 1
        self._sensor_noise = (
            SensorNoise([sensor_seed_sequence(runs[r]) for r in sensor_runs])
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
        """Each lane's state at t = 0: the run's ``initial``, by default at rest at the
        reference's first point with its yaw; a start below the ground is put on it."""
        n_runs = len(self.scenarios)
        state = np.zeros((n_runs, 12))
        first = self.traj_of_run
        state[:, 0:3] = self.ref_pos[0, first]
        state[:, 8] = self.ref_yaw[0, first]
        rows = list(map(_INITIAL, self._runs.initial))
        for r in range(n_runs) if rows.count(_AT_REST) < n_runs else ():
            position, velocity, attitude, rates = rows[r]
            if position is not None:
                state[r, 0:3] = position
            if attitude is not None:
                state[r, 6:9] = np.deg2rad(attitude)
            state[r, 3:6] = velocity
            state[r, 9:12] = rates
        state = state[self.run_of_lane]
        # quadsim.plant.model.ground_contact
        with np.errstate(invalid="ignore"):
            below = state[:, 2] < self._ground
        state[below, 2] = self._ground[below]
        state[below, 5] = np.maximum(state[below, 5], 0.0)
        return state

    # -- the loop -----------------------------------------------------------------------------

    def _metric_plan(self) -> online.MetricPlan:
        specs = self._runs.metrics
        window = _per_lane(list(map(_SS_WINDOW, specs)), self.run_of_lane)
        band = _per_lane(list(map(_SETTLING_BAND, specs)), self.run_of_lane)
        duration = self.scenarios[0].duration
        segments = [trajectory.step_segments(duration) for trajectory in self.trajectories]
        # without a ground, the metrics' plane is z = 0
        ground = np.where(np.isnan(self._ground), 0.0, self._ground)
        return online.metric_plan(self.t, segments, window, band, ground, self.metric_settings)

    def _series_every(self, request: SeriesRequest) -> tuple[np.ndarray, bool]:
        """Each lane's decimation (0: no series) and whether the input extremes are kept."""
        if request == "output":  # each run's own (memory.series_of: extremes with a series)
            every = self.timeseries_every[self.run_of_lane]
            return every, bool(np.any(every > 0))
        decimation, extremes = series_of(self.scenarios[0], request)  # the same for every run
        return np.full(len(self.lanes), decimation, dtype=np.int64), extremes

    def integrate(
        self, progress: ProgressCallback | None = None, series: SeriesRequest = "output"
    ) -> RunOutput:
        """Integrate every lane over the whole time grid, computing its metrics online.

        Parameters
        ----------
        progress : callable, optional
            ``progress(step, n_steps)``, about 200 times per run.
        series : {"output", "full"}, int or None
            The samples to keep (:mod:`quadsim.simulation.records`): those of each scenario's
            time series (default), every sample of every lane (the full-rate records, see
            :meth:`run`), every ``series``-th sample of every lane, or none.

        Returns
        -------
        RunOutput
            The accumulators of the online metrics (:func:`quadsim.simulation.summary.summarize`
            makes the summary of them), each lane's divergence sample and the series.
        """
        if series != "output":
            check_memory(self.scenarios, series)
        tune_allocator()  # mid-sized temporaries from reused memory, not fresh pages
        n_lanes, n_samples = len(self.lanes), self.n_steps + 1
        names = self.diagnostic_names
        every, extremes = self._series_every(series)
        with_series = every > 0
        buffers = kept.allocate_series(
            every, n_samples, len(names),
            rotors=bool(np.any(self.hardware.rotor_on & with_series)),
            sensors=bool(np.any(self.hardware.sensor_on & with_series)),
            extremes=extremes,
        )  # fmt: skip
        plan = self.metric_plan
        acc, seg = online.new_accumulators(n_lanes, plan)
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
            for i in ids[with_series[ids]] if missing else ():
                buffers.diag[missing, kept.lane_columns(buffers, i, n_samples)] = np.nan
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
            runs.append(
                driver.GroupRun(loop.compiled_loop(cls), group, operators, banks, len(slots))
            )

        lengths = (op.chunk_length for _, _, _, _, ops in self._groups for op in ops)
        chunks = {c for c in lengths if c is not None}
        chunk = min(chunks) if chunks else 512
        if any(c % chunk for c in chunks):
            raise RuntimeError("fractional operators of one batch must share near_field")
        grid = loop.Grid(self.dt, self.dt / self.substeps, self.substeps, self.n_steps)
        metrics = loop.Metrics(plan, acc, seg)
        shared = (grid, self._refs(), self._plant(), self._exo(n_samples), self.hardware,
                  buffers, metrics, status)  # fmt: skip
        noise = self._sensor_noise
        before_chunk: Callable[[int, int], loop.Hardware] | None = None
        if noise is not None:

            def with_noise(k0: int, k1: int) -> loop.Hardware:
                return self.hardware._replace(sensor_normals=noise.block(k1 - k0))

            before_chunk = with_noise
        driver.run_chunks(runs, n_samples, chunk, shared, before_chunk, progress)
        diverged_at = status.diverged_at
        kept.mask_after_divergence(buffers, diverged_at, n_samples)
        return RunOutput(plan, acc, seg, diverged_at, buffers if with_series.any() else None)

    def run(self, progress: ProgressCallback | None = None) -> dict[str, np.ndarray]:
        """Integrate every lane over the whole time grid; returns the full-rate records.

        Every record is indexed (sample, lane, ...): ``states`` (N+1, L, 12), ``inputs``
        (N+1, L, 4), one (N+1, L) array per diagnostic (:attr:`diagnostic_names`),
        ``diverged_at`` (L,), the first sample outside the envelope or -1, and with rotors
        ``rotor_speed`` (N+1, L, 4) and ``rotor_saturated``, with sensors ``measured``
        (N+1, L, 12). They are views of component-major arrays, so index them, don't rely on
        strides. They cost (27 + diagnostics) doubles per lane and sample; :meth:`integrate`
        keeps only what is asked for. ``summarize(sim, records)`` gives their summary.
        """
        result = self.integrate(progress, series="full")
        return full_records(self, result)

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
            p.mass, p.inertia, p.drag, p.rot_drag, p.rotor_inertia, p.gravity,
            self._ground)))  # fmt: skip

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


def _per_state(groups) -> np.ndarray:
    """A sensor noise/bias spec as one value per state component, shape (12,)."""
    out = np.empty(12)
    for name, columns in STATE_GROUPS.items():
        out[columns] = getattr(groups, name)
    return out


def disturbance_value(d: StepDisturbance | SinusoidDisturbance, t: float) -> float:
    """Value of a disturbance at time t [N or N m]; 0 outside [t_start, t_end)."""
    if t < d.t_start or (d.t_end is not None and t >= d.t_end):
        return 0.0
    if isinstance(d, StepDisturbance):
        return d.magnitude
    return d.offset + d.amplitude * np.sin(2 * np.pi * d.frequency * (t - d.t_start) + d.phase)


# -- results ---------------------------------------------------------------------------------


def full_records(sim: BatchSimulation, result: RunOutput) -> dict[str, np.ndarray]:
    """The full-rate records of a run with ``series="full"``, as :meth:`BatchSimulation.run`
    returns them: views (sample, lane, ...) of the component-major series."""
    series = result.series
    n_lanes, n_samples = len(sim.lanes), sim.n_steps + 1
    if series is None or not np.all(series.every == 1) or np.any(series.offset < 0):
        raise ValueError("full-rate records need a run that kept every sample of every lane")

    def per_lane(values: np.ndarray) -> np.ndarray:
        return values.reshape(values.shape[0], n_lanes, n_samples)

    out = {
        "states": per_lane(series.states).transpose(2, 1, 0),
        "inputs": per_lane(series.inputs).transpose(2, 1, 0),
        "diverged_at": result.diverged_at,
    }
    diag = per_lane(series.diag).transpose(0, 2, 1)
    out.update({name: diag[i] for i, name in enumerate(sim.diagnostic_names)})
    if sim.rotor_lanes.size:
        out["rotor_speed"] = per_lane(series.rotor_speed).transpose(2, 1, 0)
        out["rotor_saturated"] = per_lane(series.rotor_saturated)[0].T
    if sim.sensor_lanes.size:
        out["measured"] = per_lane(series.measured).transpose(2, 1, 0)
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
    result = sim.integrate(progress)
    with paused_collector():
        summary = summary_columns(sim, result)
        timeseries = timeseries_columns(sim, result)
    # The large arrays go back to the pool for the next batch (quadsim.foundation.allocator):
    # the series' own arrays, and the operators' buffers.
    owners = [] if result.series is None else [owner(a) for a in kept.arrays(result.series)]
    result.series = None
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
