"""Parameter sweeps: many scenario variants as chunks of one batched simulation, resumable.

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
(``.quadsim-sweep.lock``); it removes the temporary files a killed run left there. That
lifecycle is :mod:`quadsim.experiments.runner`'s, and where the chunks run
:mod:`quadsim.experiments.launch`'s, both shared with tuning runs and studies.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
from pydantic import Field, ValidationError, model_serializer

from ..foundation.digests import digest
from ..foundation.errors import FieldProblem, ScenarioError
from ..foundation.fields import MAX_NAME_LENGTH, StrictModel
from ..foundation.files import load_yaml_file
from ..foundation.streams import MAX_SEED, stream_seed_sequence
from ..schema import Scenario, load_scenario, scenario_from_dict
from ..schema.loading import problems_from_validation
from ..schema.overrides import Override, conflicts, effects
from ..schema.targets import Target, TargetError, resolve_target, set_path
from .values import Distribution, GrammarError, Scalar, count_points, parse_values

__all__ = ["SweepPlan", "SweepResult", "SweepSpec", "expand", "load_sweep"]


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
    seed: int = Field(0, ge=0, le=MAX_SEED, description="seed of the draws")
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
    #: The ``--set`` items applied to ``base`` before it was expanded.
    overrides: list[Override] = field(default_factory=list)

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
        return f"{self.spec.name}-{digest(self.definition())}"

    def fingerprint(self) -> str:
        """Hash of the definition, the ``--set`` items and every expanded point (changes if
        the base changes)."""
        data: dict[str, Any] = {
            "definition": self.definition(),
            "base": self.base.fingerprint(),
            "points": [s.fingerprint() for s in self.scenarios],
        }
        if self.overrides:  # left out when there are none: older folders keep theirs
            data["overrides"] = effects(self.overrides)
        return digest(data)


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


def _draws(spec: SweepSpec, names: Sequence[str]) -> np.ndarray:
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
            sampler = qmc.LatinHypercube(d=len(names), rng=rng)
        except TypeError:  # scipy < 1.15 calls it seed
            sampler = qmc.LatinHypercube(d=len(names), seed=rng)
        return sampler.random(spec.samples)
    return np.column_stack(
        [
            np.random.default_rng(stream_seed_sequence(spec.seed, f"sweep.draws.{name}")).random(
                spec.samples
            )
            for name in names
        ]
    )


def _point_values(spec: SweepSpec, parameters: list[Parameter]) -> list[dict[str, Scalar]]:
    # Parameter name -> its value list, and name -> its distribution (names are unique).
    lists = {p.name: p.values for p in parameters if not isinstance(p.values, Distribution)}
    dists = {p.name: p.values for p in parameters if isinstance(p.values, Distribution)}
    if dists and spec.samples is None:
        name, dist = next(iter(dists.items()))
        raise _param_error(name, f"{dist} is a distribution; give --samples N to draw from it")
    if spec.samples is not None and not dists:
        raise ScenarioError(
            "sweep", [FieldProblem("--samples", "no parameter is a distribution to draw from")]
        )
    if spec.mode == "zip" and lists:
        lengths = {name: len(values) for name, values in lists.items()}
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
        combos = list(zip(*lists.values(), strict=True))
    else:
        combos = list(itertools.product(*lists.values()))
    grid = [dict(zip(lists, combo, strict=True)) for combo in combos]
    if not dists:
        return grid
    u = _draws(spec, list(dists))
    draws = np.column_stack([dist.transform(u[:, j]) for j, dist in enumerate(dists.values())])
    if spec.mode == "zip" and lists:
        return [
            {**g, **{name: float(row[j]) for j, name in enumerate(dists)}}
            for g, row in zip(grid, draws, strict=True)
        ]
    return [
        {**g, **{name: float(row[j]) for j, name in enumerate(dists)}}
        for g in grid
        for row in draws
    ]


def _apply(resolved: dict[str, Any], parameters: Sequence[Parameter], values: dict) -> dict:
    data = json.loads(json.dumps(resolved))  # a deep copy of plain JSON data
    for p in parameters:
        if p.name in values:
            for address in p.target.addresses:
                set_path(data, address, values[p.name])
    return data


def expand(spec: SweepSpec, base: Scenario, overrides: Sequence[Override] = ()) -> SweepPlan:
    """Expand a sweep into validated point scenarios.

    Parameters
    ----------
    spec : SweepSpec
        What to sweep.
    base : Scenario
        The base scenario, with ``overrides`` already applied
        (:func:`~quadsim.experiments.sweep_run.build_spec` applies them).
    overrides : sequence of Override
        The ``--set`` items applied to ``base``: recorded in the plan (its manifest and
        fingerprint), and refused where a swept parameter sets the same field.

    Raises
    ------
    ScenarioError
        Naming the parameter for unknown names, malformed values, empty ranges, zip of unequal
        lengths, values the schema rejects and a ``--set`` of a swept field.
    """
    resolved = base.resolved()
    parameters = _parameters(spec, resolved)
    varied = {f"the sweep parameter {p.name!r}": p.target.addresses for p in parameters}
    clashes = conflicts(overrides, varied)
    if clashes:
        raise ScenarioError("sweep", clashes)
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
    for i, point in enumerate(rows):
        label = ", ".join(
            f"{k}={v:.6g}" if isinstance(v, float) else f"{k}={v}" for k, v in point.items()
        )
        scenarios.append(
            _validate(_apply(resolved, parameters, point), f"point {i} ({label})", parameters)
        )
    table = pd.DataFrame(
        {"point": np.arange(len(rows)), **{p.column: [r[p.name] for r in rows] for p in parameters}}
    )
    return SweepPlan(spec, base, parameters, table, scenarios, list(overrides))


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
