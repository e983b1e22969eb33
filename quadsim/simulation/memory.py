r"""How much memory a batch needs, and the check that refuses one that cannot fit.

A lane holds, besides a few kilobytes that do not grow with the run (its accumulators, state
and parameters, its summary row), only what is asked of it:

* its fractional operators' state: ``n_fractional`` operators of four channels
  (:func:`quadsim.fractional.factory.memory_per_sample`). With exact GL that is the history:
  ``partitioned`` holds :math:`4 \cdot 16\,(N + 1)` bytes per operator and lane (history and
  far-field accumulator, 8 bytes per channel and sample each) plus the weight spectra of each
  distinct order, at most :math:`32\,(N + 1)` bytes, shared by the channels and lanes of that
  order; ``direct`` 8 and 8. The estimate counts one order per operator and lane (a lane's
  channels share it, as with a scalar ``beta``); ``soe``, ``window`` and the rational filters
  hold a fixed amount, whatever the run's length;
* with a series (a time series to write, or the full-rate records), its kept samples
  (:func:`quadsim.simulation.records.series_doubles` doubles each), and for a written time series
  the table made of them.

A batch also holds, once, the references of each distinct trajectory (12 doubles per sample)
and the wind history of each run with turbulence or gusts (3 doubles per sample).
"""

from __future__ import annotations

import operator
import os
from collections import Counter
from collections.abc import Sequence
from functools import lru_cache
from typing import Any, Literal

from ..controllers import registry
from ..foundation.allocator import POOL
from ..foundation.errors import FieldProblem, ScenarioError
from ..fractional.factory import memory_per_sample
from ..schema import Scenario
from ..schema.scenario import OutputSpec
from .records import kept_samples, series_doubles

__all__ = [
    "LANE_BYTES",
    "BatchBytes",
    "MEMORY_SHARE",
    "SeriesRequest",
    "batch_bytes",
    "batch_runs_bytes",
    "bytes_per_lane",
    "check_memory",
    "output_decimation",
    "series_of",
    "trajectory_json",
]

#: Which samples a run keeps: ``"output"`` (each scenario's time series, if any), ``"full"``
#: (every sample of every lane: the full-rate records), a decimation (every lane, that often)
#: or None (none).
SeriesRequest = Literal["output", "full"] | int | None
#: What one run may hold in memory at most, as a share of the memory available when it starts.
MEMORY_SHARE = 0.8
#: A batch needing less than this share of the physical memory is not checked against the
#: memory available: it fits wherever quadsim can run at all.
SMALL_SHARE = 0.01
#: Bytes of a lane that do not grow with the run: accumulators, state, parameters, its
#: summary row and its Python objects (``tests/controllers/test_registry.py`` measures 0.3-0.6
#: KiB of numpy buffers per lane; the rest is the Python objects of the lane).
LANE_BYTES = 2 * 1024
#: Doubles per kept sample of a written time-series table beyond the series itself: step,
#: time, references and errors (6 each), wind (3) and the two text columns' pointers.
TABLE_DOUBLES = 2 + 6 + 6 + 3 + 2
#: Doubles per kept sample of a sweep's time-series table (states, inputs, references, wind,
#: step, time, ids), counted twice: the sweep's columns and pandas' frame of them.
SWEEP_TABLE_DOUBLES = 2 * (12 + 4 + 3 + 3 + 2 + 3)


def output_decimation(output: OutputSpec) -> int:
    """A run's time-series decimation (its ``output`` spec's), 0 for a run that writes none."""
    return output.decimation if output.timeseries else 0


def series_of(scenario: Scenario, request: SeriesRequest) -> tuple[int, bool]:
    """(decimation, extremes) of one run's lanes under ``request``; decimation 0: none. A
    run's own time series keeps the input extremes of the samples it leaves out."""
    if request == "output":
        decimation = output_decimation(scenario.output)
        return decimation, decimation > 0
    if request == "full":
        return 1, False
    if request is None:
        return 0, False
    return int(request), False


def bytes_per_lane(
    scenario: Scenario, controller_type: str, every: SeriesRequest = "output"
) -> int:
    """Estimated peak bytes of one lane of ``scenario`` flown by ``controller_type``.

    Parameters
    ----------
    scenario : Scenario
    controller_type : str
        A registered type (its diagnostics are kept with a series; its fractional operators
        hold state).
    every : SeriesRequest
        The samples the run keeps (default: the scenario's own time series).
    """
    return _run_lanes_bytes(scenario, (controller_type,), every)


def _table_kind(every: SeriesRequest) -> str:
    """The table made of the series: a run's time series, a sweep's, or none."""
    if every == "output":
        return "output"
    return "sweep" if isinstance(every, int) and not isinstance(every, bool) else ""


@lru_cache(maxsize=256)
def _lane_bytes(
    controller_type: str,
    samples: int,
    method: str,
    options: tuple,
    rotors: bool,
    sensors: bool,
    decimation: int,
    extremes: bool,
    table: str,
) -> int:
    cls = registry.get(controller_type)
    per_channel, per_order = memory_per_sample(method, samples, dict(options))
    total = LANE_BYTES + cls.n_fractional * (4 * per_channel + per_order) * samples
    if decimation:
        kept = kept_samples(samples, decimation)
        doubles = series_doubles(len(cls.diagnostics) + 3, rotors, sensors, extremes)
        # the table made of the series: a run's time series, or a sweep's
        doubles += {"output": TABLE_DOUBLES + doubles, "sweep": SWEEP_TABLE_DOUBLES}.get(table, 0)
        total += 8 * kept * doubles
    return int(total)


class BatchBytes:
    """The estimate of a batch filled one scenario at a time (the sweep's chunk planner):
    its lanes, the references of its distinct trajectories, the wind of its windy runs."""

    def __init__(self, every: SeriesRequest = "output") -> None:
        self.every = every
        self.total = 0
        self._trajectories: set = set()
        self._lanes: dict[tuple, int] = {}

    def cost(self, scenario: Scenario, trajectory_key: Any = None) -> int:
        """What adding ``scenario`` would add [bytes] (``trajectory_key``: its trajectory's
        pydantic JSON, if known)."""
        controllers, duration, dt, fractional, rotors, sensors, output, wind = _COST_FIELDS(
            scenario
        )
        options = fractional.options
        # the runs of a batch mostly share this: their lanes' cost is computed once
        lanes_key = _lanes_key(controllers, rotors, sensors, output)
        run = (
            lanes_key,
            duration,
            dt,
            fractional.method,
            tuple(sorted(options.items())) if options else (),
        )
        lanes = self._lanes.get(run)
        if lanes is None:
            lanes = self._lanes[run] = _run_lanes_bytes(scenario, lanes_key[0], self.every)
        if trajectory_key is None:
            trajectory_key = trajectory_json(scenario.trajectory)
        shared = 0
        if trajectory_key not in self._trajectories:
            shared += _reference_bytes(scenario.n_steps + 1)
        if _windy(wind):
            shared += _wind_bytes(scenario.n_steps + 1)
        return lanes + shared

    def add(self, scenario: Scenario, trajectory_key: Any = None) -> None:
        if trajectory_key is None:
            trajectory_key = trajectory_json(scenario.trajectory)
        self.total += self.cost(scenario, trajectory_key)
        self._trajectories.add(trajectory_key)


#: What :meth:`BatchBytes.cost` reads of a scenario, in one call.
_COST_FIELDS = operator.attrgetter(
    "controllers", "duration", "dt", "fractional", "rotors", "sensors", "output", "wind"
)
_TYPE = operator.attrgetter("type")


def _reference_bytes(samples: int) -> int:
    """A distinct trajectory's references: positions, velocities, accelerations, yaw, its
    rate and acceleration."""
    return 8 * 12 * samples


def _wind_bytes(samples: int) -> int:
    """A windy run's wind history (three components)."""
    return 8 * 3 * samples


def _lanes_key(controllers: Sequence[Any], rotors: Any, sensors: Any, output: Any) -> tuple:
    """What decides the cost of a run's lanes, beside the time grid and fractional method:
    its controller types first, then whether it has rotors and sensors and its series."""
    types = tuple(map(_TYPE, controllers))
    return types, rotors.enabled, sensors is not None, output.timeseries, output.decimation


def _windy(wind: Any) -> bool:
    """Whether a wind spec makes a history (turbulence or gusts), not a constant."""
    return wind.turbulence is not None or bool(wind.gusts)


def batch_runs_bytes(
    scenarios: Sequence[Scenario],
    controllers: Sequence[Sequence[Any]],
    rotors: Sequence[Any],
    sensors: Sequence[Any],
    outputs: Sequence[Any],
    winds: Sequence[Any],
    trajectory_keys: Sequence[Any],
) -> int:
    """:func:`batch_bytes` of one batch's runs (one time grid and fractional method, each
    keeping its own time series) from the fields the batch has read already, one list per
    field in run order: the runs are grouped by what decides their lanes' cost (the key
    :meth:`BatchBytes.cost` uses) and each group is costed once."""
    keys = list(map(_lanes_key, controllers, rotors, sensors, outputs))
    backwards = range(len(keys) - 1, -1, -1)
    first = dict(zip(reversed(keys), backwards, strict=True))  # each key's first run
    total = sum(
        count * _run_lanes_bytes(scenarios[first[key]], key[0], "output")
        for key, count in Counter(keys).items()
    )
    samples = scenarios[0].n_steps + 1
    total += len(set(trajectory_keys)) * _reference_bytes(samples)
    total += sum(map(_windy, winds)) * _wind_bytes(samples)
    return total


def trajectory_json(trajectory: Any) -> bytes:
    """A trajectory spec's pydantic JSON: equal for equal specs, the key that tells a batch's
    distinct references apart."""
    return trajectory.__pydantic_serializer__.to_json(trajectory)


def _run_lanes_bytes(scenario: Scenario, types: tuple[str, ...], every: SeriesRequest) -> int:
    """The lanes of one run (:func:`bytes_per_lane` of each controller)."""
    decimation, extremes = series_of(scenario, every)
    fractional = scenario.fractional
    options = fractional.options
    return sum(
        _lane_bytes(
            controller_type,
            scenario.n_steps + 1,
            fractional.method,
            tuple(sorted(options.items())) if options else (),
            scenario.rotors.enabled,
            scenario.sensors is not None,
            decimation,
            extremes,
            _table_kind(every),
        )
        for controller_type in types
    )


def batch_bytes(
    scenarios: Sequence[Scenario],
    every: SeriesRequest = "output",
    trajectory_keys: Sequence[Any] | None = None,
) -> int:
    """Estimated peak bytes of one batch of ``scenarios`` (see :class:`BatchBytes`)."""
    batch = BatchBytes(every)
    keys = trajectory_keys if trajectory_keys is not None else [None] * len(scenarios)
    for scenario, key in zip(scenarios, keys, strict=True):
        batch.add(scenario, key)
    return batch.total


@lru_cache(maxsize=1)
def physical_memory() -> int:
    """Bytes of physical memory (0 if unknown)."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 0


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


def check_memory(
    scenarios: Sequence[Scenario],
    every: SeriesRequest = "output",
    trajectory_keys: Sequence[Any] | None = None,
    need: int | None = None,
) -> None:
    """Refuse, before allocating anything, a batch that cannot fit in memory (``need``: its
    :func:`batch_bytes`, if known)."""
    if need is None:
        need = batch_bytes(scenarios, every, trajectory_keys)
    if need < SMALL_SHARE * physical_memory():
        return  # not worth reading /proc/meminfo (0.05 ms, a tenth of a one-lane run) for
    available = _available_memory()
    if available is not None and need > MEMORY_SHARE * available and POOL.idle_bytes:
        POOL.clear()  # the idle arrays of earlier batches go back to the system first
        available = _available_memory()
    if available is None or need <= MEMORY_SHARE * available:
        return
    first = scenarios[0]
    what = "full-rate records" if every == "full" else "operators and series"
    raise ScenarioError(
        first.name,
        [
            FieldProblem(
                "duration",
                f"the run needs about {need / 2**30:.1f} GiB for its {what} "
                f"({first.n_steps + 1} samples of {len(scenarios)} run(s)), more than "
                f"{MEMORY_SHARE:.0%} of the {available / 2**30:.1f} GiB available",
                "a shorter duration, a larger dt, a larger output.decimation, fewer "
                "controllers, or a sweep (quadsim sweep --max-memory) that runs the points "
                "in chunks",
            )
        ],
    )
