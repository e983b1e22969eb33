r"""Parameter sweeps: many scenario variants as chunks of one batched simulation, resumable.

A sweep is a base scenario and a set of parameters (:mod:`quadsim.schema.targets`), each with
values written in the grammar of :mod:`quadsim.experiments.values`. :func:`expand` turns it into
*points*, each a fully validated :class:`~quadsim.schema.Scenario`:

- ``grid`` (default): the cartesian product of the parameters' values, the last parameter
  varying fastest;
- ``zip``: the i-th values of every parameter together (all lists of one length);
- ``samples = N``: parameters given as distributions are drawn N times, by plain Monte Carlo
  (each parameter from its own stream ``sweep.draws.<name>`` of the sweep's ``seed``, so adding
  a parameter does not change the others' draws) or, with ``lhs``, by a Latin hypercube
  (:class:`scipy.stats.qmc.LatinHypercube`, stream ``sweep.lhs``); parameters given as lists
  are crossed with the draws in ``grid`` mode, and paired with them in ``zip`` mode (draw i
  with the i-th value of every list, so each list must hold N values: e.g. one noise seed per
  Monte Carlo draw).

Random streams of the points (wind, sensor noise) are keyed by the scenario ``seed`` alone
(:mod:`quadsim.foundation.streams`), so every point with the same seed sees the same realisation
(common random numbers). ``replicates = N`` runs every point with the seeds ``s0, ..., s0 + N - 1``
(``s0`` the base scenario's seed; a ``param_seed`` column): every point then sees the same N
realisations. ``sample_seeds`` (Monte Carlo) runs draw i with the seed ``s0 + i`` instead, so
the draws are independent in their wind too and every grid point sees the same (draw, wind)
pairs. :mod:`quadsim.experiments.statistics` summarises the repeats into ``statistics.parquet``
(grouped by the list parameters) and ``paired.parquet`` (controller differences on the same points).

:func:`run_sweep` groups the points into chunks that fit a memory budget and simulates each
chunk as one :class:`~quadsim.simulation.batch.BatchSimulation`. Every lane of a batch evolves by
elementwise operations, so point i of a sweep equals a single simulation of the same resolved
scenario (to round-off of the BLAS sums in the fractional operators). Results go to
``OUT/<name>-<hash>/``::

    manifest.json                 spec, fingerprint, versions, chunk plan and per-chunk status
    chunks/chunk-00000.parquet    summary rows of one chunk (written atomically, last)
    timeseries/controller=NAME/chunk-00000.parquet   decimated series (opt-in)
    summary.parquet               all chunks, in point order
    statistics.parquet            per group of non-random parameters and controller, per metric
    paired.parquet                paired controller differences per group and metric

A chunk file is the proof that its chunk is complete, so re-running the same sweep skips the
chunks that exist; the manifest's fingerprint of the expanded points guards against resuming
into a sweep whose base scenario or presets have changed since, and its ``options`` against a
resume that would write other outputs (``timeseries``, ``decimation``). The remaining points are
planned under the resuming call's memory budget. One process at a time holds the folder's lock
(``.quadsim-sweep.lock``); it removes the temporary files a killed run left there.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import re
import signal
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
from pydantic import Field, ValidationError, model_serializer

from ..foundation.errors import FieldProblem, ScenarioError
from ..foundation.fields import MAX_NAME_LENGTH, StrictModel
from ..foundation.files import load_yaml_file
from ..foundation.storage import (
    FolderLock,
    FolderLockedError,
    remove_abandoned_temps,
    write_json,
    write_parquet,
)
from ..foundation.streams import stream_seed_sequence
from ..plant.model import INPUT_NAMES, STATE_NAMES
from ..schema import Scenario, load_scenario, scenario_from_dict
from ..schema.loading import problems_from_validation
from ..schema.targets import Target, TargetError, resolve_target, set_path
from ..simulation.batch import BatchSimulation, bytes_per_lane, summarize
from ..simulation.loop import set_threads
from ..simulation.loop import threads as kernel_threads
from ..simulation.memory import BatchBytes, batch_bytes
from ..simulation.provenance import provenance
from .values import Distribution, GrammarError, Scalar, count_points, parse_values
from .workers import tie_to_parent

__all__ = [
    "DEFAULT_MAX_MEMORY",
    "SweepPlan",
    "SweepResult",
    "SweepSpec",
    "bytes_per_lane",
    "expand",
    "load_sweep",
    "parse_memory",
    "run_sweep",
    "sweep",
]

DEFAULT_MAX_MEMORY = 2 * 1024**3  # bytes; leaves room for two chunks in flight on 8 GiB


class SweepSpec(StrictModel):
    """A sweep as written in a ``sweep:`` block (or assembled from the command line)."""

    name: str = Field(
        "sweep",
        pattern=r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$",
        max_length=MAX_NAME_LENGTH,
        description=f"sweep name (folder), at most {MAX_NAME_LENGTH} characters",
    )
    base: str | None = Field(
        None, description="base scenario file, relative to the sweep file (default: this file)"
    )
    params: dict[str, str | float | int | bool | list[str | float | int | bool]] = Field(
        default_factory=dict, description="parameter name -> values (grammar or YAML list)"
    )
    mode: Literal["grid", "zip"] = Field("grid", description="grid (cartesian) or zip")
    samples: int | None = Field(None, ge=1, le=10_000_000, description="Monte Carlo draws")
    seed: int = Field(0, ge=0, description="seed of the draws")
    lhs: bool = Field(False, description="Latin hypercube instead of plain Monte Carlo draws")
    replicates: int | None = Field(
        None,
        ge=1,
        le=1_000_000,
        description="seeds per point: every point runs with scenario seeds s0 .. s0+N-1 (the "
        "same N wind and noise realisations at every point)",
    )
    sample_seeds: bool = Field(
        False,
        description="Monte Carlo: draw i runs with scenario seed s0 + i (its own wind and "
        "noise, shared by its controllers and by every grid point)",
    )
    paired: list[str] | None = Field(
        None,
        description="controller comparisons 'A-B' for paired.parquet (default: every "
        "controller minus the first); does not change the simulated points",
    )

    @model_serializer(mode="wrap")
    def _omit_unset(self, handler: Any) -> dict[str, Any]:
        # Options that are off are left out, so that sweeps written before they existed keep
        # their folder names and fingerprints (and resume).
        data = handler(self)
        for key, off in (("replicates", None), ("sample_seeds", False), ("paired", None)):
            if data.get(key, off) == off:
                data.pop(key, None)
        return data


@dataclass
class Parameter:
    """One swept parameter: its name, values (or distribution) and destinations."""

    name: str
    values: list[Scalar] | Distribution
    target: Target

    @property
    def column(self) -> str:
        return f"param_{self.name}"


@dataclass
class SweepPlan:
    """An expanded sweep: the points as validated scenarios, and their table."""

    spec: SweepSpec
    base: Scenario
    parameters: list[Parameter]
    points: pd.DataFrame  # one row per point: point index and param_<name> columns
    scenarios: list[Scenario]

    @property
    def n_points(self) -> int:
        return len(self.scenarios)

    @property
    def n_lanes(self) -> int:
        return sum(len(s.controllers) for s in self.scenarios)

    def definition(self) -> dict[str, Any]:
        """What names the sweep's folder: the spec as written, with the base by name."""
        spec = self.spec.model_dump(mode="json")
        spec["base"] = self.base.name
        # Which controllers are compared is analysis, not simulation: not part of the name.
        spec.pop("paired", None)
        return spec

    def group_columns(self) -> list[str]:
        """The non-random parameter columns: list parameters other than the seed.

        Points that share them differ only in random draws or seeds; ``statistics.parquet``
        summarises each such group.
        """
        return [
            p.column
            for p in self.parameters
            if not isinstance(p.values, Distribution) and p.name != SEED_PARAMETER
        ]

    def folder_name(self) -> str:
        return f"{self.spec.name}-{_digest(self.definition())}"

    def fingerprint(self) -> str:
        """Hash of the definition and every expanded point (changes if the base changes)."""
        return _digest(
            {
                "definition": self.definition(),
                "base": self.base.fingerprint(),
                "points": [s.fingerprint() for s in self.scenarios],
            }
        )


@dataclass
class SweepResult:
    """What :func:`run_sweep` returns."""

    folder: Path
    summary: pd.DataFrame
    manifest: dict[str, Any]
    wall_time: float
    chunks_run: int
    chunks_reused: int
    vehicle_steps: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


def _digest(data: Any) -> str:
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:10]


# -- loading ----------------------------------------------------------------------------------


def load_sweep(path: str | Path) -> tuple[SweepSpec, Scenario]:
    """Read a sweep file or a scenario file (with or without a ``sweep:`` block).

    A file with ``sweep: {base: other.yaml, ...}`` names its base scenario (relative to the
    file) and holds nothing else; a file with ``sweep:`` and scenario fields is its own base;
    a plain scenario file is a base with an empty sweep (parameters come from the caller).
    """
    path = Path(path)
    data = load_yaml_file(path)  # undecodable, duplicate keys, too deep: ScenarioError
    if not isinstance(data, dict):
        raise ScenarioError(str(path), [FieldProblem("", "the file must contain a mapping")])
    block = data.pop("sweep", None) or {}
    try:
        spec = SweepSpec.model_validate(block)
    except ValidationError as exc:
        problems = problems_from_validation(exc, SweepSpec)
        raise ScenarioError(
            str(path), [FieldProblem(f"sweep.{p.location}", p.problem, p.allowed) for p in problems]
        ) from None
    if spec.base is not None:
        if data:
            raise ScenarioError(
                str(path),
                [FieldProblem(", ".join(data), "a sweep file with sweep.base has no other keys")],
            )
        base = load_scenario((path.parent / spec.base).resolve())
    else:
        base = scenario_from_dict(data, source=str(path), folder=path.parent)
        if "name" not in block:
            spec = spec.model_copy(update={"name": path.stem})
    return spec, base


# -- expansion --------------------------------------------------------------------------------


def _param_error(name: str, problem: str, allowed: str = "") -> ScenarioError:
    return ScenarioError("sweep", [FieldProblem(f"--param {name}", problem, allowed)])


def _parameters(spec: SweepSpec, resolved: dict[str, Any]) -> list[Parameter]:
    if not spec.params:
        raise ScenarioError("sweep", [FieldProblem("params", "no parameters to sweep")])
    out = []
    for name, text in spec.params.items():
        try:
            target = resolve_target(name, resolved)
        except TargetError as exc:
            raise _param_error(name, str(exc)) from None
        try:
            values = parse_values(text)
        except GrammarError as exc:
            raise _param_error(name, str(exc)) from None
        out.append(Parameter(name, values, target))
    return out


def _draws(spec: SweepSpec, dists: list[Parameter]) -> np.ndarray:
    """Uniform numbers of shape (samples, n_dists): Monte Carlo or Latin hypercube.

    Each Monte Carlo parameter has its own named stream of the sweep seed, so its draws do
    not depend on which other parameters are drawn (common random numbers between studies);
    a Latin hypercube stratifies all parameters jointly and has one stream.
    """
    assert spec.samples is not None
    if spec.lhs:
        from scipy.stats import qmc

        rng = np.random.default_rng(stream_seed_sequence(spec.seed, "sweep.lhs"))
        try:
            sampler = qmc.LatinHypercube(d=len(dists), rng=rng)
        except TypeError:  # scipy < 1.15 calls it seed
            sampler = qmc.LatinHypercube(d=len(dists), seed=rng)
        return sampler.random(spec.samples)
    return np.column_stack(
        [
            np.random.default_rng(stream_seed_sequence(spec.seed, f"sweep.draws.{p.name}")).random(
                spec.samples
            )
            for p in dists
        ]
    )


def _point_values(spec: SweepSpec, parameters: list[Parameter]) -> list[dict[str, Scalar]]:
    lists = [p for p in parameters if not isinstance(p.values, Distribution)]
    dists = [p for p in parameters if isinstance(p.values, Distribution)]
    if dists and spec.samples is None:
        raise _param_error(
            dists[0].name, f"{dists[0].values} is a distribution; give --samples N to draw from it"
        )
    if spec.samples is not None and not dists:
        raise ScenarioError(
            "sweep", [FieldProblem("--samples", "no parameter is a distribution to draw from")]
        )
    if spec.mode == "zip" and lists:
        lengths = {p.name: len(p.values) for p in lists}  # type: ignore[arg-type]
        if len(set(lengths.values())) > 1:
            text = ", ".join(f"{n}: {k}" for n, k in lengths.items())
            raise ScenarioError(
                "sweep",
                [FieldProblem("--mode zip", f"parameters have unequal lengths ({text})")],
            )
        if dists and spec.samples not in lengths.values():
            # zip pairs draw i with value i of each list; crossing them instead (as grid does)
            # would silently multiply the point count, so unequal counts are refused.
            text = ", ".join(f"{n}: {k}" for n, k in lengths.items())
            raise ScenarioError(
                "sweep",
                [
                    FieldProblem(
                        "--mode zip",
                        f"--samples {spec.samples} draws are paired with the list values, "
                        f"which have another length ({text})",
                        "--samples equal to the lists' length, or --mode grid to cross them",
                    )
                ],
            )
        combos = list(zip(*(p.values for p in lists), strict=True))  # type: ignore[misc]
    else:
        combos = list(itertools.product(*(p.values for p in lists)))  # type: ignore[misc]
    grid = [dict(zip((p.name for p in lists), combo, strict=True)) for combo in combos]
    if not dists:
        return grid
    u = _draws(spec, dists)
    draws = np.column_stack([p.values.transform(u[:, j]) for j, p in enumerate(dists)])  # type: ignore[union-attr]
    if spec.mode == "zip" and lists:
        return [
            {**g, **{p.name: float(row[j]) for j, p in enumerate(dists)}}
            for g, row in zip(grid, draws, strict=True)
        ]
    return [
        {**g, **{p.name: float(row[j]) for j, p in enumerate(dists)}} for g in grid for row in draws
    ]


def _apply(resolved: dict[str, Any], parameters: Sequence[Parameter], values: dict) -> dict:
    data = json.loads(json.dumps(resolved))  # a deep copy of plain JSON data
    for p in parameters:
        if p.name in values:
            for address in p.target.addresses:
                set_path(data, address, values[p.name])
    return data


def expand(spec: SweepSpec, base: Scenario) -> SweepPlan:
    """Expand a sweep into validated point scenarios.

    Raises
    ------
    ScenarioError
        Naming the parameter for unknown names, malformed values, empty ranges, zip of unequal
        lengths and values the schema rejects.
    """
    resolved = base.resolved()
    parameters = _parameters(spec, resolved)
    if spec.paired:
        from .statistics import StatisticsError, parse_pair

        names = [c.name for c in base.controllers]
        for text in spec.paired:
            try:
                parse_pair(text, names)
            except StatisticsError as exc:
                raise ScenarioError("sweep", [FieldProblem("paired", str(exc))]) from None
    try:  # before any point is built: a sweep too large to expand is refused, not run out of memory
        values = {p.name: p.values for p in parameters}
        count_points(values, spec.mode, spec.samples, spec.replicates)
    except GrammarError as exc:
        raise ScenarioError("sweep", [FieldProblem("params", str(exc))]) from None
    # Check each value of each list parameter alone first, so a rejected value is reported
    # against the parameter that carries it rather than against a whole point.
    for p in parameters:
        if isinstance(p.values, Distribution):
            continue
        for value in dict.fromkeys(p.values):
            _validate(_apply(resolved, [p], {p.name: value}), f"{p.name}={value}", [p])
    rows = _point_values(spec, parameters)
    rows = _with_seeds(spec, base, resolved, parameters, rows)
    scenarios = []
    for i, values in enumerate(rows):
        label = ", ".join(
            f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}" for k, v in values.items()
        )
        scenarios.append(
            _validate(_apply(resolved, parameters, values), f"point {i} ({label})", parameters)
        )
    table = pd.DataFrame(
        {"point": np.arange(len(rows)), **{p.column: [r[p.name] for r in rows] for p in parameters}}
    )
    return SweepPlan(spec, base, parameters, table, scenarios)


#: The parameter name that carries a point's scenario seed (replicates and sample seeds).
SEED_PARAMETER = "seed"


def _with_seeds(
    spec: SweepSpec,
    base: Scenario,
    resolved: dict[str, Any],
    parameters: list[Parameter],
    rows: list[dict[str, Scalar]],
) -> list[dict[str, Scalar]]:
    """Add the seed of each point for ``replicates`` or ``sample_seeds`` (``parameters`` too).

    Replicates vary fastest, like a last grid parameter: the N seeds of one point are
    neighbours. With ``sample_seeds``, draw i of every grid point gets seed s0 + i.
    """
    if not spec.replicates and not spec.sample_seeds:
        return rows
    where = "sweep.replicates" if spec.replicates else "sweep.sample_seeds"
    if any(p.name == SEED_PARAMETER for p in parameters):
        raise ScenarioError(
            "sweep", [FieldProblem(where, "the seed is swept already (params: seed)", "one")]
        )
    if spec.sample_seeds and (spec.replicates or 1) > 1:
        raise ScenarioError(
            "sweep",
            [FieldProblem(where, "sample_seeds gives every draw its own seed", "not replicates")],
        )
    if spec.sample_seeds and spec.samples is None:
        raise ScenarioError(
            "sweep", [FieldProblem(where, "sample_seeds needs Monte Carlo draws", "samples: N")]
        )
    s0 = base.seed
    if spec.sample_seeds:
        assert spec.samples is not None
        # _point_values crosses grid x draws with the draws varying fastest.
        seeds = [s0 + i % spec.samples for i in range(len(rows))]
        out = [{**row, SEED_PARAMETER: seed} for row, seed in zip(rows, seeds, strict=True)]
        values: list[Scalar] = list(range(s0, s0 + spec.samples))
    else:
        assert spec.replicates is not None
        values = list(range(s0, s0 + spec.replicates))
        out = [{**row, SEED_PARAMETER: seed} for row in rows for seed in values]
    parameters.append(Parameter(SEED_PARAMETER, values, resolve_target(SEED_PARAMETER, resolved)))
    return out


def _validate(data: dict, label: str, parameters: Sequence[Parameter]) -> Scenario:
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        problems = problems_from_validation(exc, Scenario)
        names = ", ".join(p.name for p in parameters)
        raise ScenarioError(
            f"sweep parameter {label}",
            [FieldProblem(p.location, p.problem, p.allowed) for p in problems]
            + ([] if len(parameters) == 1 else [FieldProblem("parameters", f"swept: {names}")]),
        ) from None


# -- chunking ---------------------------------------------------------------------------------


def parse_memory(text: str | int | float) -> int:
    """``"2GiB"``, ``"512MB"``, ``"1.5G"`` or a number of bytes -> bytes."""
    if isinstance(text, int | float):
        return int(text)
    match = re.fullmatch(r"\s*(\d+(?:\.\d*)?)\s*([kKmMgGtT]?)(i?)[bB]?\s*", text)
    if match is None:
        raise ValueError(f"cannot read memory size {text!r}; e.g. 2GiB, 512MB, 1.5G")
    number, unit, binary = float(match.group(1)), match.group(2).upper(), match.group(3)
    base = 1024 if (binary or unit) else 1
    return int(number * base ** " KMGT".index(unit or " "))


def plan_chunks(
    scenarios: Sequence[Scenario],
    max_memory: int,
    max_points: int | None = None,
    every: int | None = None,
) -> list[list[int]]:
    """Split point indices into chunks: compatible time grids, and within the memory budget.

    Points of one chunk share duration, dt, substeps and fractional method (one batch must);
    a chunk never exceeds ``max_memory`` by :class:`~quadsim.simulation.memory.BatchBytes`
    (with time series every ``every`` samples, or none), except that a single point always
    makes a chunk.
    """
    groups: dict[str, list[int]] = {}
    for i, s in enumerate(scenarios):
        key = json.dumps([s.duration, s.dt, s.substeps, s.fractional.model_dump()])
        groups.setdefault(key, []).append(i)
    chunks: list[list[int]] = []
    for members in groups.values():
        current: list[int] = []
        batch = BatchBytes(every)
        for i in members:
            full = max_points is not None and len(current) >= max_points
            if current and (batch.total + batch.cost(scenarios[i]) > max_memory or full):
                chunks.append(current)
                current, batch = [], BatchBytes(every)
            current.append(i)
            batch.add(scenarios[i])
        if current:
            chunks.append(current)
    return chunks


# -- one chunk --------------------------------------------------------------------------------


def run_chunk(
    scenarios: list[dict[str, Any]],
    decimation: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame | None, float]:
    """Simulate one chunk as one batch: (summary rows, decimated time series or None, seconds).

    Takes and returns plain data so it can run in another process or on a Dask worker.
    """
    start = time.perf_counter()
    batch = [Scenario.model_validate(s) for s in scenarios]
    sim = BatchSimulation(batch)
    result = sim.integrate(progress, series=decimation)
    # Which time loop ran (numpy or numba) goes with the rows, for the manifest and report.
    summary = summarize(sim, result).assign(backend=sim.backend)
    series = None if decimation is None else _timeseries(sim, result.series, decimation)
    return summary, series, time.perf_counter() - start


def _timeseries(sim: BatchSimulation, kept: Any, decimation: int) -> pd.DataFrame:
    """Long table of states, inputs and position references, every ``decimation`` steps
    (``kept``: the run's series, :class:`quadsim.simulation.records.Series`)."""
    keep = np.arange(0, sim.n_steps + 1, decimation)
    n_lanes, n_keep = len(sim.lanes), keep.size
    cols: dict[str, Any] = {
        "run_index": np.repeat([lane.run for lane in sim.lanes], n_keep),
        "controller": np.repeat(
            [sim.scenarios[ln.run].controllers[ln.controller].name for ln in sim.lanes], n_keep
        ),
        "step": np.tile(keep, n_lanes),
        "t": np.tile(sim.t[keep], n_lanes),
    }
    # every lane's kept samples one after the other: (component, lane, sample)
    states = kept.states.reshape(12, n_lanes, n_keep).transpose(1, 2, 0).reshape(-1, 12)
    inputs = kept.inputs.reshape(4, n_lanes, n_keep).transpose(1, 2, 0).reshape(-1, 4)
    ref = sim.ref_pos[keep][:, sim.traj_of_lane].transpose(1, 0, 2).reshape(-1, 3)
    for j, name in enumerate(STATE_NAMES):
        cols[name] = states[:, j]
    for j, name in enumerate(INPUT_NAMES):
        cols[name] = inputs[:, j]
    for j, name in enumerate(("x_ref", "y_ref", "z_ref")):
        cols[name] = ref[:, j]
    if sim.wind_series is not None:
        # The wind each lane flew [m/s]: shows that points with one seed share it (CRN).
        runs = np.array([lane.run for lane in sim.lanes])
        wind = sim.wind_series[keep][:, runs].transpose(1, 0, 2).reshape(-1, 3)
        for j, name in enumerate(("wind_x", "wind_y", "wind_z")):
            cols[name] = wind[:, j]
    return pd.DataFrame(cols)


# -- running ----------------------------------------------------------------------------------


SweepProgress = Callable[[float, int], None]  # (points done, vehicle-steps done)


def _chunk_path(folder: Path, index: int) -> Path:
    return folder / "chunks" / f"chunk-{index:05d}.parquet"


def _completed(folder: Path, index: int, points: list[int]) -> pd.DataFrame | None:
    path = _chunk_path(folder, index)
    if not path.exists():
        return None
    try:
        frame = pd.read_parquet(path)
    except Exception:  # an unreadable file is re-computed, never trusted
        return None
    if sorted(set(frame["point"].tolist())) != sorted(points):
        return None
    return frame


class SweepFolderError(ScenarioError):
    """A sweep folder that this sweep cannot be run into (the CLI exits 2 on it)."""

    heading = "cannot run this sweep into its folder"


#: Lock file of a sweep folder (held by the one process running or resuming the sweep).
LOCK_FILE = ".quadsim-sweep.lock"

#: Files written with atomic_write in a sweep folder, whose temporaries a kill leaves behind.
_WRITTEN = r"chunk-\d{5}\.parquet|summary\.parquet|manifest\.json"


def _output_options(timeseries: bool, every: int | None) -> dict[str, Any]:
    """The run options that change what a sweep writes (recorded, and checked on resume)."""
    return {"timeseries": bool(timeseries), "decimation": every if timeseries else None}


def _check_options(folder: Path, manifest: dict, options: dict[str, Any]) -> None:
    stored = manifest.get("options")
    if stored is None:  # written before options were recorded: check what the files show
        stored = {"timeseries": (folder / "timeseries").is_dir()}
    problems = []
    for key, now in options.items():
        if key not in stored or stored[key] == now:
            continue
        before = stored[key]
        if key == "timeseries":
            text = f"started {'with' if before else 'without'} --timeseries, now "
            text += "with it" if now else "without it"
        else:
            text = f"started with --decimation {before}, now {now}"
        problems.append(
            FieldProblem(
                f"--{key}",
                f"this sweep was {text}; resuming would mix outputs of both",
                f"the first run's value ({before}), or another --out or --name for a new sweep",
            )
        )
    if problems:
        raise SweepFolderError(str(folder), problems)


def _open_folder(plan: SweepPlan, folder: Path, options: dict[str, Any]) -> dict | None:
    """The manifest of an existing sweep folder (checked against ``plan``), or None."""
    manifest_path = folder / "manifest.json"
    fingerprint = plan.fingerprint()
    if not manifest_path.exists():
        return None
    manifest = json.loads(manifest_path.read_text())
    if manifest.get("fingerprint") != fingerprint:
        raise SweepFolderError(
            str(folder),
            [
                FieldProblem(
                    "fingerprint",
                    f"this folder holds a sweep with fingerprint {manifest.get('fingerprint')}"
                    f", but the spec now expands to {fingerprint}: the base scenario or a "
                    "preset changed since it was started. Refusing to mix results; remove "
                    "the folder or choose another --out",
                )
            ],
        )
    _check_options(folder, manifest, options)
    return manifest


def _new_manifest(plan: SweepPlan, options: dict[str, Any]) -> dict:
    return {
        "kind": "sweep",
        "name": plan.spec.name,
        "spec": plan.spec.model_dump(mode="json"),
        "definition": plan.definition(),
        "fingerprint": plan.fingerprint(),
        "base_scenario": plan.base.resolved(),
        "base_fingerprint": plan.base.fingerprint(),
        "n_points": plan.n_points,
        "n_lanes": plan.n_lanes,
        "n_steps": sorted({s.n_steps for s in plan.scenarios}),
        "options": options,
        "chunks": [],
        "provenance": provenance(),
        "status": "running",
    }


def _lock(folder: Path) -> FolderLock:
    lock = FolderLock(folder, LOCK_FILE)
    try:
        return lock.__enter__()
    except FolderLockedError as exc:
        raise SweepFolderError(
            str(folder),
            [
                FieldProblem(
                    "lock",
                    f"another process is running this sweep now ({exc.holder}); two at once "
                    "would both compute every chunk",
                    "wait for it to finish (re-running then resumes: nothing is lost), or "
                    "use another --out",
                )
            ],
        ) from None


def _chunk_bytes(plan: SweepPlan, points: Sequence[int], every: int | None) -> int:
    return batch_bytes([plan.scenarios[i] for i in points], every)


def _chunk_line(
    plan: SweepPlan, chunks: dict[int, list[int]], done: set[int], budget: int, every: int | None
) -> str:
    """The plan that runs: points, runs, chunks (done / to run) and the largest chunk."""
    biggest = max(
        (_chunk_bytes(plan, pts, every) for i, pts in chunks.items() if i not in done), default=0
    )
    state = f", {len(done)} done, {len(chunks) - len(done)} to run" if done else ""
    return (
        f"{plan.n_points} points x controllers = {plan.n_lanes} runs in {len(chunks)} "
        f"chunk(s){state}, largest ~{biggest / 2**20:.0f} MiB (budget {budget / 2**20:.0f} MiB)"
    )


def _discard_chunk_files(folder: Path, index: int) -> None:
    """Remove what an unfinished chunk may have left (time-series parts are written first)."""
    name = f"chunk-{index:05d}.parquet"
    for part in folder.glob(f"timeseries/controller=*/{name}"):
        part.unlink(missing_ok=True)
    _chunk_path(folder, index).unlink(missing_ok=True)


def run_sweep(
    plan: SweepPlan,
    out: str | Path = "results",
    *,
    max_memory: int = DEFAULT_MAX_MEMORY,
    max_points: int | None = None,
    executor: Literal["local", "dask"] = "local",
    workers: int = 1,
    scheduler: str | None = None,
    scheduler_file: str | None = None,
    timeseries: bool = False,
    decimation: int | None = None,
    progress: SweepProgress | None = None,
    announce: Callable[[str], None] | None = None,
) -> SweepResult:
    """Run (or resume) an expanded sweep and write its results.

    Parameters
    ----------
    plan : SweepPlan
        From :func:`expand`.
    out : path
        Parent folder; results go to ``out/<name>-<hash>/``.
    max_memory : int
        Memory budget of the chunks in flight [bytes] (divided among local workers).
    max_points : int, optional
        Upper bound on points per chunk (on top of the memory budget).
    executor : {"local", "dask"}
        ``local`` runs chunks in this process (``workers = 1``) or in a process pool whose
        workers end when this process ends, however it ends; ``dask`` submits them to a Dask
        distributed cluster at ``scheduler`` (address) or ``scheduler_file``. Only this process
        writes files.
    timeseries : bool
        Also write decimated time series (every ``decimation`` steps; default the base
        scenario's ``output.decimation``) as a dataset partitioned by controller.
    progress : callable, optional
        Called as ``progress(points_done, vehicle_steps_done)``.
    announce : callable, optional
        Called once, before any chunk runs, with a line describing the chunk plan that runs
        (and what was cleaned up from a killed run).

    Returns
    -------
    SweepResult

    Raises
    ------
    SweepFolderError
        If the folder holds a sweep of another fingerprint, was started with another
        ``timeseries`` or ``decimation``, or another process is running this sweep now.

    Notes
    -----
    Resuming keeps the completed chunks and plans the remaining points afresh under this call's
    ``max_memory``, ``max_points`` and ``workers``, so a sweep killed for want of memory can be
    resumed with a smaller budget. That is safe because a point's results do not depend on the
    chunk it ran in: lanes of a batch evolve independently, and the same sweep run as 1, 4 or
    18 points per chunk agreed to 2e-15 relative in every metric (round-off of the BLAS sums).
    ``timeseries`` and ``decimation`` change what is written, so a resume with other values is
    refused. One process at a time runs a sweep: a second one is refused (not queued), since
    once the first finishes, running it again resumes with nothing lost.
    """
    start = time.perf_counter()
    budget = max_memory // max(1, workers if executor == "local" else 1)
    every = (decimation or plan.base.output.decimation) if timeseries else None
    options = _output_options(timeseries, every)
    folder = Path(out) / plan.folder_name()
    folder.mkdir(parents=True, exist_ok=True)
    lock = _lock(folder)
    try:
        return _run_locked(
            plan, folder, options, budget, max_points, executor, workers, scheduler,
            scheduler_file, every, progress, announce, start,
        )  # fmt: skip
    finally:
        lock.__exit__(None, None, None)


def _run_locked(
    plan: SweepPlan,
    folder: Path,
    options: dict[str, Any],
    budget: int,
    max_points: int | None,
    executor: str,
    workers: int,
    scheduler: str | None,
    scheduler_file: str | None,
    every: int | None,
    progress: SweepProgress | None,
    announce: Callable[[str], None] | None,
    start: float,
) -> SweepResult:
    manifest = _open_folder(plan, folder, options)
    # This process holds the lock, so every temporary file of ours in the folder is one that
    # a killed run left.
    freed = remove_abandoned_temps(folder, _WRITTEN, ["chunks", "timeseries/controller=*"])
    if manifest is None:
        manifest = _new_manifest(plan, options)
    manifest.setdefault("options", options)  # a manifest from before options were recorded
    stored = {int(c["index"]): list(c["points"]) for c in manifest["chunks"]}

    frames: dict[int, pd.DataFrame] = {}
    for i, pts in stored.items():
        frame = _completed(folder, i, pts)
        if frame is not None:
            frames[i] = frame
    # The points still to run are planned under this call's budget; the plan of the manifest
    # is kept where it is the same, so an unchanged resume writes the chunks of an
    # uninterrupted run.
    done_points = {p for i in frames for p in stored[i]}
    pending = [p for p in range(plan.n_points) if p not in done_points]
    fresh = [
        [pending[k] for k in chunk]
        for chunk in plan_chunks([plan.scenarios[p] for p in pending], budget, max_points, every)
    ]
    unfinished = {i: pts for i, pts in stored.items() if i not in frames}
    if sorted(unfinished.values()) == sorted(fresh):
        chunks = dict(stored)
    else:
        next_index = max(stored, default=-1) + 1
        chunks = {i: stored[i] for i in sorted(frames)}
        chunks.update({next_index + k: pts for k, pts in enumerate(fresh)})
    for i in [*unfinished, *(i for i in chunks if i not in frames)]:
        _discard_chunk_files(folder, i)
    manifest["chunks"] = [
        {"index": i, "points": pts, "status": "done" if i in frames else "pending"}
        for i, pts in sorted(chunks.items())
    ]
    manifest["chunking"] = {
        "max_memory_per_chunk": budget,
        "max_points": max_points,
        "executor": executor,
        "workers": workers,
    }
    manifest["status"] = "running"
    write_json(manifest, folder / "manifest.json")
    entry = {c["index"]: c for c in manifest["chunks"]}
    if announce is not None:
        line = _chunk_line(plan, chunks, set(frames), budget, every)
        if freed:
            line += f"; removed {freed / 2**20:.1f} MiB of temporary files a killed run left"
        announce(line)

    resolved = [s.resolved() for s in plan.scenarios]
    steps_of = [s.n_steps * len(s.controllers) for s in plan.scenarios]
    todo = [i for i in sorted(chunks) if i not in frames]
    reused = len(frames)
    points_done = float(sum(len(chunks[i]) for i in frames))
    steps_done = sum(steps_of[p] for i in frames for p in chunks[i])
    if progress is not None:
        progress(points_done, steps_done)

    def finish(i: int, result: tuple[pd.DataFrame, pd.DataFrame | None, float]) -> None:
        summary, series, seconds = result
        frame = _decorate(plan, chunks[i], summary, i)
        if series is not None:
            # One fingerprint per run, not per row (a JSON dump and a hash each).
            runs = series["run_index"]
            unique = runs.unique()
            run_ids = {r: plan.scenarios[chunks[i][r]].fingerprint() for r in unique}
            points = {r: chunks[i][r] for r in unique}
            series = series.assign(run_id=runs.map(run_ids), point=runs.map(points)).drop(
                columns="run_index"
            )
            for name, part in series.groupby("controller", sort=False):
                path = folder / "timeseries" / f"controller={name}" / f"chunk-{i:05d}.parquet"
                write_parquet(part.drop(columns="controller"), path)
        write_parquet(frame, _chunk_path(folder, i))  # last: marks the chunk complete
        frames[i] = frame
        entry[i].update(status="done", wall_time_s=round(seconds, 3), lanes=len(frame))
        write_json(manifest, folder / "manifest.json")

    ran = 0
    if todo and executor == "local" and workers <= 1:
        for i in todo:
            n_pts = len(chunks[i])
            chunk_steps = sum(steps_of[p] for p in chunks[i])

            def report(k: int, n: int, _p=points_done, _s=steps_done, _n=n_pts, _c=chunk_steps):
                if progress is not None:
                    progress(_p + _n * k / n, _s + int(_c * k / n))

            finish(i, run_chunk([resolved[p] for p in chunks[i]], every, report))
            ran += 1
            points_done += n_pts
            steps_done += chunk_steps
    elif todo:
        pool, owned, client = _executor(executor, workers, scheduler, scheduler_file)
        try:
            futures = {
                pool.submit(run_chunk, [resolved[p] for p in chunks[i]], every): i for i in todo
            }
            for future in as_completed(futures):
                i = futures[future]
                finish(i, future.result())
                ran += 1
                points_done += len(chunks[i])
                steps_done += sum(steps_of[p] for p in chunks[i])
                if progress is not None:
                    progress(points_done, steps_done)
        finally:
            if owned:
                pool.shutdown()
            if client is not None:
                client.close()

    summary = pd.concat([frames[i] for i in sorted(chunks)], ignore_index=True)
    summary = summary.sort_values(["point", "controller_index"], kind="stable")
    summary = summary.drop(columns="controller_index").reset_index(drop=True)
    write_parquet(summary, folder / "summary.parquet")
    statistics = write_statistics(plan, summary, folder)
    wall = time.perf_counter() - start
    backends = summary["backend"].dropna().unique() if "backend" in summary else []
    manifest.update(
        status="complete",
        statistics=statistics.info(),
        backend=", ".join(sorted(map(str, backends))) or "unknown",
        # This invocation's wall time, and the compute time of every chunk (resumed ones too).
        wall_time_s=round(wall, 3),
        chunk_time_s=round(sum(c.get("wall_time_s", 0.0) for c in manifest["chunks"]), 3),
        files=_files(folder),
    )
    write_json(manifest, folder / "manifest.json")
    return SweepResult(
        folder,
        summary,
        manifest,
        wall,
        ran,
        reused,
        vehicle_steps=steps_done,
        extra={"statistics": statistics, "temp_bytes_removed": freed},
    )


def write_statistics(plan: SweepPlan, summary: pd.DataFrame, folder: Path):
    """Write ``statistics.parquet`` and ``paired.parquet`` (:mod:`.statistics`)."""
    from .statistics import sweep_statistics

    result = sweep_statistics(summary, plan.group_columns(), plan.spec.paired)
    write_parquet(result.table, folder / "statistics.parquet")
    write_parquet(result.paired, folder / "paired.parquet")
    return result


def _files(folder: Path) -> list[str]:
    return sorted(
        str(p.relative_to(folder))
        for p in folder.rglob("*.parquet")
        if not p.name.startswith(".") and p.parent.name != "chunks"
    ) + ["manifest.json"]


def _decorate(plan: SweepPlan, points: list[int], summary: pd.DataFrame, chunk: int):
    """Sweep rows: global point index, parameter columns and status in front of the metrics."""
    point = np.asarray(points)[summary["run_index"].to_numpy()]
    controller_index = summary.groupby("run_index").cumcount().to_numpy()
    params = plan.points.set_index("point").loc[point].reset_index(drop=True)
    front = pd.DataFrame(
        {
            "point": point,
            "run_id": summary["run_id"].to_numpy(),
            "chunk": chunk,
            "controller_index": controller_index,
        }
    )
    rest = summary.drop(columns=["run_id", "run_index"]).reset_index(drop=True)
    status = np.where(rest["diverged"].to_numpy(), "diverged", "ok")
    return pd.concat([front, params, rest], axis=1).assign(status=status)


def _init_worker(threads: int, creator: int) -> None:
    """Initializer of a local pool worker: its kernel threads, and its end with the parent.

    Ctrl-C reaches every process of the terminal's process group; only the parent handles it
    (one line, exit 130, the pool shut down), so a worker ignores it instead of printing a
    KeyboardInterrupt traceback of its own. It still ends with the parent (tie_to_parent).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    tie_to_parent(creator)
    set_threads(threads)


def _executor(
    kind: str, workers: int, scheduler: str | None, scheduler_file: str | None
) -> tuple[Executor, bool, Any]:
    if kind == "local":
        # Each worker process gets its share of the cores for the compiled kernels' threads:
        # `workers` processes of all-core thread pools would oversubscribe the machine.
        share = max(1, kernel_threads() // max(1, workers))
        pool = ProcessPoolExecutor(
            max_workers=workers, initializer=_init_worker, initargs=(share, os.getpid())
        )
        return pool, True, None
    if kind != "dask":
        raise ValueError(f"unknown executor {kind!r}; choose local or dask")
    try:
        from distributed import Client
    except ImportError:
        raise ScenarioError(
            "sweep",
            [
                FieldProblem(
                    "--executor dask", "needs dask.distributed: pip install quadsim[distributed]"
                )
            ],
        ) from None
    if scheduler_file:
        client = Client(scheduler_file=scheduler_file)
    elif scheduler:
        client = Client(scheduler)
    else:
        raise ScenarioError(
            "sweep",
            [FieldProblem("--executor dask", "give --scheduler ADDRESS or --scheduler-file PATH")],
        )
    return client.get_executor(), False, client


# -- the one-call API -------------------------------------------------------------------------


def sweep(
    source: str | Path | Scenario,
    params: dict[str, Any] | None = None,
    *,
    out: str | Path = "results",
    mode: Literal["grid", "zip"] | None = None,
    samples: int | None = None,
    seed: int | None = None,
    lhs: bool | None = None,
    name: str | None = None,
    **options: Any,
) -> SweepResult:
    """Load, expand and run a sweep in one call.

    Parameters
    ----------
    source : path or Scenario
        A sweep file, a scenario file (with or without a ``sweep:`` block) or a scenario.
    params : dict, optional
        Parameter name -> values, added to (and overriding) the file's ``params``.
    mode, samples, seed, lhs, name
        Override the file's sweep settings when given.
    **options
        Passed to :func:`run_sweep` (``max_memory``, ``executor``, ``timeseries``, ...).

    Examples
    --------
    >>> result = quadsim.sweep("scenarios/hover.yaml", {"beta": "linspace(0.1,0.9,9)"})
    ... # doctest: +SKIP
    """
    spec = build_spec(source, params, mode=mode, samples=samples, seed=seed, lhs=lhs, name=name)
    return run_sweep(expand(*spec), out, **options)


def build_spec(
    source: str | Path | Scenario, params: dict[str, Any] | None = None, **overrides: Any
) -> tuple[SweepSpec, Scenario]:
    """The sweep spec and base scenario of ``source`` with ``params`` and overrides merged."""
    if isinstance(source, Scenario):
        spec, base = SweepSpec(name=source.name), source
    else:
        spec, base = load_sweep(source)
    update = {k: v for k, v in overrides.items() if v is not None}
    update["params"] = {**spec.params, **(params or {})}
    try:
        spec = SweepSpec.model_validate({**spec.model_dump(), **update})
    except ValidationError as exc:
        raise ScenarioError("sweep", problems_from_validation(exc, SweepSpec)) from None
    return spec, base


def parse_param_option(text: str) -> tuple[str, str]:
    """``NAME=VALUES`` from the command line -> (name, values text)."""
    name, sep, values = text.partition("=")
    if not sep or not name.strip() or not values.strip():
        raise ScenarioError(
            "sweep", [FieldProblem(f"--param {text}", "expected NAME=VALUES, e.g. beta=0.3,0.5")]
        )
    return name.strip(), values.strip()


def chunk_plan_summary(
    plan: SweepPlan, max_memory: int, max_points: int | None, every: int | None = None
) -> str:
    """One line: points, lanes, chunks and the estimated memory per chunk (with time series
    every ``every`` samples, or none)."""
    chunks = plan_chunks(plan.scenarios, max_memory, max_points, every)
    biggest = max(_chunk_bytes(plan, ch, every) for ch in chunks)
    return (
        f"{plan.n_points} points x controllers = {plan.n_lanes} runs in {len(chunks)} chunk(s), "
        f"largest ~{biggest / 2**20:.0f} MiB (budget {max_memory / 2**20:.0f} MiB)"
    )


def headline(summary: pd.DataFrame, metrics: Sequence[str], max_rows: int = 30) -> pd.DataFrame:
    """Metrics vs parameters, one row per point and controller (points thinned to max_rows)."""
    params = [c for c in summary.columns if c.startswith("param_")]
    points = summary["point"].unique()
    if len(points) > max_rows:
        points = points[np.unique(np.linspace(0, len(points) - 1, max_rows).round().astype(int))]
    rows = summary[summary["point"].isin(points)]
    return rows[["controller", "point", *params, *metrics]].reset_index(drop=True)
