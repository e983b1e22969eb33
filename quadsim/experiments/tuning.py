r"""Gain tuning: a controller's parameters optimised over a robustness set, in batches, resumably.

A tuning run (``quadsim tune``) takes a base scenario, one of its controllers and a spec
(:class:`TuneSpec`, the ``tune:`` block of a tuning file or the command-line options):

- **parameters** with bounds on a linear or log scale, addressed like sweep targets
  (:mod:`quadsim.schema.targets`): ``kp`` sets every channel of FBL's Kp to one value (tied),
  ``kp.z`` only the altitude channel, ``kp.roll+kp.pitch`` ties two channels;
- an **objective** and **constraints** over metrics aggregated across the robustness set
  (:mod:`quadsim.experiments.objectives`), e.g. ``mean(z_itae) + 0.05 * mean(u1_chattering)`` and
  ``count(diverged) == 0``;
- a **robustness set**: a sweep over plant masses, inertia scales, wind seeds, ... written
  exactly as a sweep's parameters (lists, grids, or distributions drawn ``samples`` times with
  a ``seed``; :mod:`quadsim.experiments.sweep`). The set is drawn once, and every candidate is flown
  on the same members; random streams are keyed by a run's seed and the stream's name alone
  (:mod:`quadsim.foundation.streams`), so a member's turbulence and sensor noise are the same for
  every candidate: common random numbers, and differences between candidates are differences of the
  controllers, not of the draws.

The optimiser is :func:`scipy.optimize.differential_evolution` with ``vectorized=True`` and
``updating="deferred"``: it hands over a whole generation at once, and the generation times
the robustness set is simulated as one batch (one :func:`quadsim.simulate` call, split only
if it would exceed the memory budget). Constraints are scipy's (Lampinen's feasibility rules:
a feasible candidate beats an infeasible one, two infeasible ones are ranked by violation);
a candidate whose objective is NaN (a diverged member) is infeasible. The budget is counted
in simulations (candidates x members); it fixes the number of generations, and the search
stops earlier if DE's convergence test (``tol``) is met. ``optimizer: cma`` runs CMA-ES (the
``cma`` extra) over the same evaluator instead (:func:`_run_cma`).

Resuming after a kill
    Every simulated batch is written atomically to ``evaluations/batch-NNNNN.parquet`` before
    the optimiser sees its values. A resumed run starts the optimiser afresh from the same seed
    with a cache of the stored evaluations, keyed by the exact bytes of the parameter vectors
    the optimiser asks for: it replays its own history (the same random draws meet the same
    values, so it asks for the same vectors) without simulating, until it reaches the first
    vector with no stored result, and from there on it simulates as an uninterrupted run would.
    No optimiser state is pickled, so the replay is exact by construction, whatever scipy
    (or ``cma``) keeps internally. The folder's manifest holds a fingerprint of the spec and of
    every member scenario; a resume into a folder of another spec is refused.

Outputs, in ``OUT/<name>-<hash>/``::

    manifest.json        spec, fingerprint, members, budget, status, best, provenance
    evaluations/         one file per simulated batch: every (candidate, member) summary row
    history.parquet      one row per candidate: parameters, aggregates, objective, constraint
                         values and violations, feasibility, best-so-far
    best.yaml            the best feasible candidate as a controller preset
    members/member-NNN.yaml   each member scenario flown by ``../best.yaml``
    convergence.png      best feasible objective vs simulations (with matplotlib)

The objective reported for ``best.yaml`` is computed from one :func:`~quadsim.simulate` call
per member, as ``quadsim run members/member-NNN.yaml`` computes it, so re-running those files
reproduces it exactly. The batched search value of the same candidate is kept beside it
(``objective_search``): lanes of a batch evolve bit for bit as single runs, but the metrics'
integrals are BLAS sums whose rounding depends on the batch width (about 1e-16 relative).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
import yaml
from pydantic import Field, ValidationError, field_validator

from ..foundation.errors import FieldProblem, ScenarioError
from ..foundation.fields import StrictModel
from ..foundation.files import load_yaml_file
from ..foundation.storage import (
    FolderLock,
    FolderLockedError,
    remove_abandoned_temps,
    write_json,
    write_parquet,
    write_text,
)
from ..schema import Scenario, load_scenario, scenario_from_dict
from ..schema.loading import problems_from_validation
from ..schema.targets import Target, TargetError, resolve_target, set_path
from ..simulation.provenance import provenance
from .objectives import (
    Aggregate,
    Constraint,
    Objective,
    ObjectiveError,
    Param,
    aggregate_values,
    parse_constraint,
    parse_objective,
)
from .sweep import DEFAULT_MAX_MEMORY, SweepSpec, expand, plan_chunks

__all__ = [
    "Bound",
    "RobustnessSpec",
    "TuneError",
    "TunePlan",
    "TuneResult",
    "TuneSpec",
    "build_tune",
    "evaluate_preset",
    "load_tune",
    "merge_spec",
    "parse_bound",
    "run_tune",
    "score_summary",
    "tune",
]

#: Aggregates always recorded in the history (besides those of the objective and constraints).
REPORTED = (
    "mean(z_ss_error_abs)",
    "mean(z_overshoot_pct)",
    "mean(u1_chattering)",
    "max(max_tilt_deg)",
    "count(diverged)",
)

#: Files written with atomic_write in a tuning folder.
_WRITTEN = r"batch-\d{5}\.parquet|history\.parquet|manifest\.json|best\.yaml|member-\d{3,}\.yaml"
LOCK_FILE = ".quadsim-tune.lock"


class TuneError(ScenarioError):
    """A tuning spec or folder that cannot be used (the CLI exits 2 on it)."""

    heading = "cannot tune"


# -- the spec ---------------------------------------------------------------------------------


class Bound(StrictModel):
    """Bounds of one tuned parameter: ``[low, high]`` on a linear or log scale."""

    low: float = Field(description="lower bound, in the parameter's unit")
    high: float = Field(description="upper bound, in the parameter's unit")
    scale: Literal["linear", "log"] = Field("linear", description="linear or log (decades)")


class RobustnessSpec(StrictModel):
    """The robustness set: a sweep's parameters, drawn once
    (:class:`~quadsim.experiments.sweep.SweepSpec`)."""

    params: dict[str, str | float | int | bool | list[str | float | int | bool]] = Field(
        default_factory=dict,
        description="member parameters (mass, inertia_scale, seed, ...) in the sweep grammar",
    )
    mode: Literal["grid", "zip"] = Field("grid", description="grid (cartesian) or zip")
    samples: int | None = Field(None, ge=1, le=100_000, description="draws of distributions")
    seed: int = Field(0, ge=0, description="seed of the draws")
    lhs: bool = Field(False, description="Latin hypercube instead of plain Monte Carlo draws")


class TuneSpec(StrictModel):
    """A tuning run as written in a ``tune:`` block (or assembled from the command line)."""

    name: str = Field(
        "tune", pattern=r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$", description="tuning name (folder)"
    )
    base: str | None = Field(
        None, description="base scenario file, relative to the tuning file (default: this file)"
    )
    controller: str | None = Field(
        None,
        description="controller to tune: a name in the scenario, or a preset name (default: "
        "the scenario's only controller)",
    )
    params: dict[str, str | Bound] = Field(
        default_factory=dict,
        description="parameter -> bounds: log(a, b), linear(a, b), uniform(a, b), "
        "loguniform(a, b) or {low, high, scale}",
    )
    objective: str = Field("", description="expression to minimise, e.g. mean(z_itae)")
    constraints: list[str] = Field(default_factory=list, description="e.g. count(diverged) == 0")
    robustness: RobustnessSpec = Field(
        default_factory=RobustnessSpec, description="members every candidate is flown on"
    )
    optimizer: Literal["de", "cma"] = Field(
        "de", description="de (scipy's differential evolution) or cma (CMA-ES, the cma extra)"
    )
    sigma0: float = Field(
        0.3, gt=0, le=1, description="CMA-ES initial step, a fraction of the box's width"
    )
    population: int = Field(16, ge=5, le=100_000, description="candidates per generation")
    budget: int = Field(4000, ge=1, description="simulations (candidates x members) at most")
    seed: int = Field(0, ge=0, description="seed of the optimiser")
    tol: float = Field(
        0.01, ge=0, description="DE's relative convergence tolerance (0: use the whole budget)"
    )
    mutation: tuple[float, float] = Field((0.5, 1.0), description="DE mutation (dither) range")
    recombination: float = Field(0.7, ge=0, le=1, description="DE crossover probability")

    @field_validator("mutation")
    @classmethod
    def _mutation(cls, value: tuple[float, float]) -> tuple[float, float]:
        if not 0 <= value[0] <= value[1] < 2:
            raise ValueError("mutation must be (low, high) with 0 <= low <= high < 2")
        return value


_BOUND = re.compile(
    r"^\s*(linear|log|uniform|loguniform)\s*\(\s*([^,()]+?)\s*,\s*([^,()]+?)\s*\)\s*$"
)


def parse_bound(text: str | Bound, name: str = "") -> Bound:
    """``log(a, b)`` / ``loguniform(a, b)`` (log scale) or ``linear(a, b)`` / ``uniform(a, b)``.

    Raises
    ------
    TuneError
        For other text, non-numbers, ``a >= b`` and non-positive bounds on a log scale.
    """
    if isinstance(text, Bound):
        bound = text
    else:
        match = _BOUND.match(str(text))
        where = f"params.{name}" if name else "bounds"
        allowed = "log(a, b), linear(a, b), uniform(a, b), loguniform(a, b), {low, high, scale}"
        if match is None:
            raise TuneError("tune", [FieldProblem(where, f"cannot read {text!r}", allowed)])
        try:
            low, high = float(match.group(2)), float(match.group(3))
        except ValueError:
            raise TuneError(
                "tune", [FieldProblem(where, f"bounds of {text!r} must be numbers", allowed)]
            ) from None
        scale = "log" if match.group(1) in ("log", "loguniform") else "linear"
        bound = Bound(low=low, high=high, scale=scale)
    problem = None
    if not (math.isfinite(bound.low) and math.isfinite(bound.high)) or not bound.low < bound.high:
        problem = f"needs finite low < high, got [{bound.low}, {bound.high}]"
    elif bound.scale == "log" and bound.low <= 0:
        problem = f"a log scale needs low > 0, got {bound.low}"
    if problem:
        raise TuneError("tune", [FieldProblem(f"params.{name}", problem)])
    return bound


# -- loading ----------------------------------------------------------------------------------


def load_tune(path: str | Path) -> tuple[TuneSpec, Scenario]:
    """Read a tuning file or a scenario file (with or without a ``tune:`` block).

    As with sweep files: ``tune: {base: other.yaml, ...}`` names the base scenario (relative
    to the file) and the file holds nothing else; a file with ``tune:`` and scenario fields is
    its own base; a plain scenario file is a base with an empty spec (from the command line).
    """
    path = Path(path)
    data = load_yaml_file(path, TuneError)  # unreadable, duplicate keys, too deep: TuneError
    if not isinstance(data, dict):
        raise TuneError(str(path), [FieldProblem("", "the file must contain a mapping")])
    block = data.pop("tune", None) or {}
    data.pop("sweep", None)  # a sweep file may be tuned too; its sweep block is not used
    try:
        spec = TuneSpec.model_validate(block)
    except ValidationError as exc:
        problems = problems_from_validation(exc, TuneSpec)
        raise TuneError(
            str(path), [FieldProblem(f"tune.{p.location}", p.problem, p.allowed) for p in problems]
        ) from None
    if spec.base is not None:
        if data:
            raise TuneError(
                str(path),
                [FieldProblem(", ".join(data), "a tuning file with tune.base has no other keys")],
            )
        base = load_scenario((path.parent / spec.base).resolve())
    else:
        base = scenario_from_dict(data, source=str(path), folder=path.parent)
        if "name" not in block:
            spec = spec.model_copy(update={"name": f"{path.stem}"})
    return spec, base


def merge_spec(spec: TuneSpec, **overrides: Any) -> TuneSpec:
    """``spec`` with the given (non-None) fields replaced; ``params`` are merged."""
    update = {k: v for k, v in overrides.items() if v is not None}
    if "params" in update:
        update["params"] = {**spec.params, **update["params"]}
    if "robustness" in update and isinstance(update["robustness"], dict):
        update["robustness"] = {**spec.robustness.model_dump(), **update["robustness"]}
    try:
        return TuneSpec.model_validate({**spec.model_dump(), **update})
    except ValidationError as exc:
        raise TuneError("tune", problems_from_validation(exc, TuneSpec)) from None


# -- the plan ---------------------------------------------------------------------------------


@dataclass
class TunedParameter:
    """One tuned parameter: its bounds and the scenario fields it sets."""

    name: str
    bound: Bound
    targets: list[Target]

    @property
    def column(self) -> str:
        return f"param_{self.name}"

    @property
    def search_bounds(self) -> tuple[float, float]:
        """Bounds in the optimiser's coordinate: the value, or its log10 on a log scale."""
        b = self.bound
        return (math.log10(b.low), math.log10(b.high)) if b.scale == "log" else (b.low, b.high)

    def value(self, u: float) -> float:
        """The parameter value of optimiser coordinate ``u``."""
        return float(10.0**u) if self.bound.scale == "log" else float(u)


@dataclass
class TunePlan:
    """A tuning run made concrete: the controller, parameters, members and objective."""

    spec: TuneSpec
    base: Scenario  # the base scenario flying only the tuned controller
    controller: dict[str, Any]  # its resolved spec
    parameters: list[TunedParameter]
    members: list[Scenario]
    member_table: pd.DataFrame  # member index and param_<name> columns of the robustness set
    objective: Objective
    constraints: list[Constraint]
    member_data: list[dict[str, Any]] = field(default_factory=list)

    @property
    def n_members(self) -> int:
        return len(self.members)

    @property
    def sims_per_generation(self) -> int:
        return self.spec.population * self.n_members

    @property
    def generations(self) -> int:
        """Generations the budget allows (the initial population is the first)."""
        return self.spec.budget // self.sims_per_generation

    @property
    def aggregates(self) -> list[Aggregate]:
        """Every aggregate recorded: objective's, constraints', then :data:`REPORTED`."""
        found = list(self.objective.aggregates)
        for c in self.constraints:
            found += [a for a in c.aggregates if a not in found]
        for text in REPORTED:
            a = parse_objective(text).aggregates[0]
            if a not in found:
                found.append(a)
        return found

    def definition(self) -> dict[str, Any]:
        spec = self.spec.model_dump(mode="json")
        spec["base"] = self.base.name
        return spec

    def folder_name(self) -> str:
        return f"{self.spec.name}-{_digest(self.definition())}"

    def fingerprint(self) -> str:
        """Hash of the spec, the tuned controller and every member (changes if a preset does)."""
        return _digest(
            {
                "definition": self.definition(),
                "controller": self.controller,
                "members": [m.fingerprint() for m in self.members],
            }
        )

    def param_values(self, u: np.ndarray) -> dict[Param, float]:
        """The ``param(name)`` terms of the objective and constraints for vector ``u``."""
        values = self.values(u)
        return {Param(name): values[name] for name in values}

    def read_values(self, controller: dict[str, Any]) -> dict[str, float]:
        """The tuned parameters' values in a resolved controller mapping.

        A parameter that sets several fields (a tied or per-channel one) reads as their common
        value, or NaN if they differ.
        """
        out = {}
        for p in self.parameters:
            found: list[float] = []
            for target in p.targets:
                for address in target.addresses:
                    node: Any = {"controllers": [controller]}
                    for part in address:
                        node = node[part]
                    found += list(node.values()) if isinstance(node, dict) else [node]
            floats = [float(v) for v in found]
            out[p.name] = floats[0] if len(set(floats)) == 1 else math.nan
        return out

    def values(self, u: np.ndarray) -> dict[str, float]:
        """Parameter values of optimiser vector ``u``."""
        return {p.name: p.value(float(x)) for p, x in zip(self.parameters, u, strict=True)}

    def controller_spec(self, values: dict[str, float]) -> dict[str, Any]:
        """The tuned controller's resolved mapping with ``values`` written in."""
        scenario = {"controllers": [json.loads(json.dumps(self.controller))]}
        for p in self.parameters:
            for target in p.targets:
                for address in target.addresses:
                    set_path(scenario, address, values[p.name])
        return scenario["controllers"][0]

    def scenarios(self, u: np.ndarray) -> list[Scenario]:
        """The members flown by candidate ``u``, in member order."""
        controller = self.controller_spec(self.values(u))
        out = []
        for m, data in enumerate(self.member_data):
            data = {**data, "controllers": [controller]}
            try:
                out.append(Scenario.model_validate(data))
            except ValidationError as exc:
                label = ", ".join(f"{k}={v:.6g}" for k, v in self.values(u).items())
                raise TuneError(
                    f"candidate ({label}) on member {m}",
                    problems_from_validation(exc, Scenario),
                ) from None
        return out


def _digest(data: Any) -> str:
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:10]


def _pick_controller(base: Scenario, name: str | None) -> dict[str, Any]:
    resolved = base.resolved()
    controllers = resolved["controllers"]
    if name is None:
        if len(controllers) == 1:
            return controllers[0]
        names = ", ".join(c["name"] for c in controllers)
        raise TuneError(
            base.name,
            [FieldProblem("--controller", "the scenario has several controllers", names)],
        )
    for c in controllers:
        if c["name"] == name:
            return c
    # a preset name: fly that preset instead of the scenario's controllers
    try:
        probe = Scenario.model_validate({**resolved, "controllers": [name]})
    except ValidationError:
        from ..schema.presets import available

        names = ", ".join(c["name"] for c in controllers)
        raise TuneError(
            base.name,
            [
                FieldProblem(
                    "--controller",
                    f"{name!r} is neither a controller of the scenario nor a preset",
                    f"scenario controllers: {names}; "
                    f"presets: {', '.join(available('controllers'))}",
                )
            ],
        ) from None
    return probe.resolved()["controllers"][0]


def build_tune(spec: TuneSpec, base: Scenario) -> TunePlan:
    """Resolve the controller, parameters, robustness set and objective of a tuning run.

    Raises
    ------
    TuneError
        Naming the field for an unknown controller or parameter, bad bounds, bounds the schema
        rejects, a parameter that the robustness set also sets, an unparsable objective or
        constraint, and a budget smaller than one generation.
    """
    controller = _pick_controller(base, spec.controller)
    data = base.resolved()
    data["controllers"] = [controller]
    data["output"] = {**data["output"], "timeseries": False}
    tuned = Scenario.model_validate(data)
    resolved = tuned.resolved()
    if not spec.params:
        raise TuneError("tune", [FieldProblem("params", "no parameters to tune")])
    parameters = []
    for name, text in spec.params.items():
        bound = parse_bound(text, name)
        try:
            targets = [resolve_target(part.strip(), resolved) for part in name.split("+")]
        except TargetError as exc:
            raise TuneError("tune", [FieldProblem(f"params.{name}", str(exc))]) from None
        for t in targets:
            for address in t.addresses:
                if address[:2] != ("controllers", 0):
                    raise TuneError(
                        "tune",
                        [
                            FieldProblem(
                                f"params.{name}",
                                f"addresses {t.dotted()}, not the tuned controller",
                                "a field of the controller: kp, beta.z, lambda, outer.kp, ...",
                            )
                        ],
                    )
        parameters.append(TunedParameter(name, bound, targets))
    try:
        objective = parse_objective(spec.objective, "tune.objective") if spec.objective else None
        constraints = [parse_constraint(c, "tune.constraints") for c in spec.constraints]
    except ObjectiveError as exc:
        raise TuneError("tune", exc.problems) from None
    if objective is None:
        raise TuneError(
            "tune",
            [FieldProblem("objective", "missing", "e.g. mean(z_itae) + mean(z_ss_error_abs)")],
        )
    names = [p.name for p in parameters]
    unknown = [q.name for e in [objective, *constraints] for q in e.params if q.name not in names]
    if unknown:
        raise TuneError(
            "tune",
            [
                FieldProblem(f"param({n})", "not a tuned parameter", ", ".join(names))
                for n in unknown
            ],
        )
    members, table = _members(spec.robustness, tuned)
    plan = TunePlan(spec, tuned, controller, parameters, members, table, objective, constraints)
    plan.member_data = [m.resolved() for m in members]
    _check_metrics(plan)
    # every corner of the box must be a valid controller: checked now, not mid-run
    for p in parameters:
        for u in p.search_bounds:
            values = {q.name: q.value(sum(q.search_bounds) / 2) for q in parameters}
            values[p.name] = p.value(u)
            try:
                Scenario.model_validate(
                    {**plan.member_data[0], "controllers": [plan.controller_spec(values)]}
                )
            except ValidationError as exc:
                raise TuneError(
                    f"tune parameter {p.name}={p.value(u):.6g}",
                    problems_from_validation(exc, Scenario),
                ) from None
    if plan.generations < 1:
        raise TuneError(
            "tune",
            [
                FieldProblem(
                    "budget",
                    f"{spec.budget} simulations do not cover one generation of "
                    f"{spec.population} candidates x {plan.n_members} members "
                    f"= {plan.sims_per_generation}",
                    f">= {plan.sims_per_generation}",
                )
            ],
        )
    return plan


def _members(robust: RobustnessSpec, tuned: Scenario) -> tuple[list[Scenario], pd.DataFrame]:
    if not robust.params:
        return [tuned], pd.DataFrame({"member": [0]})
    sweep_spec = SweepSpec(name="robustness", **robust.model_dump())
    sweep_plan = expand(sweep_spec, tuned)
    table = sweep_plan.points.rename(columns={"point": "member"})
    for p in sweep_plan.parameters:
        for address in p.target.addresses:
            if address[:2] == ("controllers", 0):
                raise TuneError(
                    "tune",
                    [
                        FieldProblem(
                            f"robustness.params.{p.name}",
                            "sets the tuned controller; members vary the plant and environment",
                            "mass, inertia_scale, seed, wind..., disturbances...",
                        )
                    ],
                )
    return sweep_plan.scenarios, table


def _check_metrics(plan: TunePlan) -> None:
    known = set(_metric_names(plan.base))
    unknown = sorted({a.metric for a in plan.aggregates} - known)
    if unknown:
        raise TuneError(
            "tune",
            [
                FieldProblem(f"metric {m!r}", "not a summary metric", ", ".join(sorted(known)))
                for m in unknown
            ],
        )


def _metric_names(scenario: Scenario) -> list[str]:
    """The metric columns :func:`~quadsim.simulation.batch.summarize` gives ``scenario``'s runs."""
    from ..plant.model import INPUT_NAMES
    from ..simulation import metrics

    t = np.linspace(0.0, 1.0, 5)
    one = np.zeros((5, 1))
    tracking = metrics.tracking_metrics(t, one, one, [], metrics.MetricSettings())
    inputs = metrics.input_metrics(t, one)
    names = [f"{s}_{m}" for s in ("x", "y", "z", "phi", "theta", "psi") for m in tracking]
    names += [f"{u}_{m}" for u in INPUT_NAMES for m in inputs]
    names += ["max_tilt_deg", "guard_fraction", "diverged", "t_diverged"]
    if scenario.rotors.enabled:
        names.append("rotor_saturation_fraction")
    return names


# -- evaluation -------------------------------------------------------------------------------

TuneProgress = Callable[[int, float], None]  # (simulations done, best feasible objective)


def _key(u: np.ndarray) -> bytes:
    return np.ascontiguousarray(u, dtype=np.float64).tobytes()


@dataclass
class _Evaluated:
    """What the optimiser gets back for one candidate."""

    objective: float
    violations: np.ndarray  # one per constraint, then the implicit "objective is finite"


class _Evaluator:
    """Evaluates candidates in batches, with a cache of what the folder already holds."""

    def __init__(
        self,
        plan: TunePlan,
        folder: Path,
        max_memory: int,
        progress: TuneProgress | None,
    ):
        self.plan, self.folder, self.max_memory = plan, folder, max_memory
        self.progress = progress
        self.cache: dict[bytes, _Evaluated] = {}
        self.candidates: list[dict[str, Any]] = []  # history rows, in evaluation order
        self.n_batches = 0
        self.sims = 0
        self.best = math.inf
        self.simulated_batches = 0
        self.wall_sim = 0.0
        self.generation = 0
        self._seen_2d = False
        self._load()

    # -- the stored batches
    def _batch_path(self, i: int) -> Path:
        return self.folder / "evaluations" / f"batch-{i:05d}.parquet"

    def _load(self) -> None:
        while self._batch_path(self.n_batches).exists():
            rows = pd.read_parquet(self._batch_path(self.n_batches))
            self._absorb(rows, self.n_batches)
            self.n_batches += 1

    def _absorb(self, rows: pd.DataFrame, batch: int) -> None:
        """Candidate rows (and cache entries) of one batch of member rows."""
        plan = self.plan
        ucols = [f"u_{i}" for i in range(len(plan.parameters))]
        aggregates = plan.aggregates
        for _, group in rows.groupby("eval", sort=True):
            group = group.sort_values("member")
            u = group[ucols].iloc[0].to_numpy(dtype=np.float64)
            metrics = {a.metric: group[a.metric].to_numpy() for a in aggregates}
            values = {**aggregate_values(aggregates, metrics), **plan.param_values(u)}
            objective = plan.objective.value(values)
            checks = [c.evaluate(values) for c in plan.constraints]
            violations = np.array(
                [v for _, _, v in checks] + [0.0 if math.isfinite(objective) else math.inf]
            )
            feasible = bool(np.all(violations == 0))
            self.sims += len(group)
            if feasible and objective < self.best:
                self.best = objective
            row: dict[str, Any] = {
                "eval": int(group["eval"].iloc[0]),
                "batch": batch,
                "generation": int(group["generation"].iloc[0]),
                **{p.column: p.value(x) for p, x in zip(plan.parameters, u, strict=True)},
                "objective": objective,
                "feasible": feasible,
                "violation": float(violations.sum()),
            }
            for k, (c, (left, right, v)) in enumerate(zip(plan.constraints, checks, strict=True)):
                row[f"constraint_{k}"] = c.text
                row[f"constraint_{k}_left"] = left
                row[f"constraint_{k}_right"] = right
                row[f"constraint_{k}_violation"] = v
            for a in aggregates:
                row[a.text()] = values[a]
            row["sims"] = self.sims
            row["best_so_far"] = self.best
            row.update({c: float(x) for c, x in zip(ucols, u, strict=True)})
            self.candidates.append(row)
            self.cache[_key(u)] = _Evaluated(objective, violations)

    # -- simulation
    def evaluate(self, U: np.ndarray) -> list[_Evaluated]:
        """Values of candidates ``U`` (rows), simulating those not yet stored as one batch."""
        missing: dict[bytes, np.ndarray] = {}
        for u in U:
            key = _key(u)
            if key not in self.cache and key not in missing:
                missing[key] = np.array(u, dtype=np.float64)
        if missing:
            self._simulate(list(missing.values()))
        return [self.cache[_key(u)] for u in U]

    def _simulate(self, candidates: list[np.ndarray]) -> None:
        from ..simulation.batch import simulate

        plan = self.plan
        start = time.perf_counter()
        first_eval = len(self.candidates)
        scenarios: list[Scenario] = []
        for u in candidates:
            scenarios += plan.scenarios(u)
        done0 = self.sims
        frames = []
        chunks = plan_chunks(scenarios, self.max_memory)
        completed = 0
        for chunk in chunks:
            batch = [scenarios[i] for i in chunk]

            def report(k: int, n: int, _done: int = completed, _size: int = len(chunk)) -> None:
                if self.progress is not None:
                    self.progress(done0 + _done + int(_size * k / n), self.best)

            summary = simulate(batch, progress=report).summary
            summary.index = chunk
            frames.append(summary)
            completed += len(batch)
        summary = pd.concat(frames).sort_index()
        m = plan.n_members
        front = pd.DataFrame(
            {
                "eval": np.repeat(np.arange(len(candidates)) + first_eval, m),
                "member": np.tile(np.arange(m), len(candidates)),
                "batch": self.n_batches,
                "generation": self.generation,
                **{
                    f"u_{i}": np.repeat([u[i] for u in candidates], m)
                    for i in range(len(plan.parameters))
                },
            }
        )
        rows = pd.concat(
            [front, summary.drop(columns=["run_index"]).reset_index(drop=True)], axis=1
        )
        write_parquet(rows, self._batch_path(self.n_batches))  # before the optimiser sees it
        self._absorb(rows, self.n_batches)
        self.n_batches += 1
        self.simulated_batches += 1
        self.wall_sim += time.perf_counter() - start
        if self.progress is not None:
            self.progress(self.sims, self.best)

    # -- the optimiser's callbacks (scipy's vectorized layout: x is (N, S) or (N,))
    def objective_fn(self, x: np.ndarray) -> np.ndarray:
        U = np.atleast_2d(x.T) if x.ndim == 2 else x[None, :]
        return np.array([e.objective for e in self.evaluate(U)])

    def violation_fn(self, x: np.ndarray) -> np.ndarray:
        if x.ndim == 2:
            if self._seen_2d:
                self.generation += 1
            self._seen_2d = True
            return np.array([e.violations for e in self.evaluate(x.T)]).T
        return self.evaluate(x[None, :])[0].violations


# -- running ----------------------------------------------------------------------------------


@dataclass
class TuneResult:
    """What :func:`run_tune` returns."""

    folder: Path
    history: pd.DataFrame
    manifest: dict[str, Any]
    best: dict[str, Any] | None
    wall_time: float
    simulated: int  # simulations run by this call (not replayed from the folder)
    replayed: int  # simulations found in the folder


def _open(plan: TunePlan, folder: Path, options: dict[str, Any]) -> dict[str, Any] | None:
    path = folder / "manifest.json"
    if not path.exists():
        return None
    manifest = json.loads(path.read_text())
    problems = []
    if manifest.get("fingerprint") != plan.fingerprint():
        problems.append(
            FieldProblem(
                "fingerprint",
                f"this folder holds a tuning run with fingerprint {manifest.get('fingerprint')}, "
                f"but the spec now gives {plan.fingerprint()}: the scenario, a preset or the "
                "spec changed since it was started. Refusing to mix evaluations",
                "remove the folder or choose another --out or --name",
            )
        )
    for key, now in options.items():
        before = manifest.get("options", {}).get(key)
        if before != now:
            problems.append(
                FieldProblem(
                    f"--{key.replace('_', '-')}",
                    f"this run was started with {before}, now {now}; the batches would be "
                    "split differently and resumed values could differ in the last bit",
                    f"the first run's value ({before})",
                )
            )
    if problems:
        raise TuneError(str(folder), problems)
    return manifest


def run_tune(
    plan: TunePlan,
    out: str | Path = "results",
    *,
    max_memory: int = DEFAULT_MAX_MEMORY,
    progress: TuneProgress | None = None,
    plot: bool = True,
) -> TuneResult:
    """Run (or resume) a tuning run and write its outputs.

    Parameters
    ----------
    plan : TunePlan
        From :func:`build_tune`.
    out : path
        Parent folder; results go to ``out/<name>-<hash>/``.
    max_memory : int
        Memory budget of one simulated batch [bytes]; a generation larger than it is simulated
        in several chunks (recorded, and a resume with another budget is refused).
    progress : callable, optional
        Called as ``progress(simulations_done, best_feasible_objective)``.
    plot : bool
        Write ``convergence.png`` (needs matplotlib; skipped without it).

    Returns
    -------
    TuneResult

    Raises
    ------
    TuneError
        If the folder holds another tuning run, was started with another ``max_memory``, or
        another process is tuning into it now.
    """
    start = time.perf_counter()
    folder = Path(out) / plan.folder_name()
    folder.mkdir(parents=True, exist_ok=True)
    lock = FolderLock(folder, LOCK_FILE)
    try:
        lock.__enter__()
    except FolderLockedError as exc:
        raise TuneError(
            str(folder),
            [FieldProblem("lock", f"another process is tuning into this folder ({exc.holder})")],
        ) from None
    try:
        options = {"max_memory": int(max_memory)}
        manifest = _open(plan, folder, options)
        remove_abandoned_temps(folder, _WRITTEN, ["evaluations", "members"])
        if manifest is None:
            manifest = _new_manifest(plan, options)
        manifest["status"] = "running"
        write_json(manifest, folder / "manifest.json")

        evaluator = _Evaluator(plan, folder, int(max_memory), progress)
        replayed = evaluator.sims
        if progress is not None:
            progress(0, math.inf)
        stopped = (
            _run_cma(plan, evaluator) if plan.spec.optimizer == "cma" else _run_de(plan, evaluator)
        )
        history = pd.DataFrame(evaluator.candidates)
        write_parquet(history, folder / "history.parquet")
        best = _best(plan, history)
        if best is not None:
            best.update(evaluate_preset(plan, best["controller"]))
            _write_best(plan, folder, best)
        figure = None
        if plot:
            figure = _plot(history, folder / "convergence.png", plan)
        manifest.update(
            status="complete",
            evaluations=len(history),
            simulations=int(evaluator.sims),
            batches=evaluator.n_batches,
            generations_run=int(history["generation"].max()) + 1 if len(history) else 0,
            stopped=stopped,
            best=None if best is None else {k: v for k, v in best.items() if k != "controller"},
            files=sorted(
                ["manifest.json", "history.parquet"]
                + (["best.yaml", "members/"] if best is not None else [])
                + ([figure.name] if figure is not None else [])
                + ["evaluations/"]
            ),
            timing={
                "wall_time_s": round(time.perf_counter() - start, 3),
                "simulation_s": round(evaluator.wall_sim, 3),
                "simulated_this_call": evaluator.sims - replayed,
                "replayed": replayed,
            },
        )
        write_json(manifest, folder / "manifest.json")
    finally:
        lock.__exit__(None, None, None)
    return TuneResult(
        folder=folder,
        history=history,
        manifest=manifest,
        best=best,
        wall_time=time.perf_counter() - start,
        simulated=evaluator.sims - replayed,
        replayed=replayed,
    )


def _run_de(plan: TunePlan, evaluator: _Evaluator) -> str:
    """Differential evolution over the plan's box; returns scipy's stopping message."""
    from scipy.optimize import NonlinearConstraint, differential_evolution
    from scipy.stats import qmc

    spec = plan.spec
    bounds = [p.search_bounds for p in plan.parameters]
    lows, highs = np.array(bounds).T
    init = lows + (highs - lows) * qmc.LatinHypercube(
        d=len(bounds), rng=np.random.default_rng(spec.seed)
    ).random(spec.population)
    n_constraints = len(plan.constraints) + 1
    constraint = NonlinearConstraint(evaluator.violation_fn, -np.inf, np.zeros(n_constraints))
    outcome = differential_evolution(
        evaluator.objective_fn,
        bounds,
        strategy="best1bin",
        maxiter=plan.generations - 1,
        popsize=1,  # the population is init's
        init=init,
        tol=spec.tol,
        mutation=spec.mutation,
        recombination=spec.recombination,
        rng=spec.seed,
        polish=False,
        updating="deferred",
        vectorized=True,
        constraints=constraint,
    )
    return str(outcome.message)


class _GlobalRandomState:
    """numpy's global random state, kept apart for ``cma`` (which draws from it).

    ``cma`` seeds and samples numpy's global generator; swapping its own state in around each
    call keeps its draws independent of anything else in the process that uses the global
    generator, so a replay asks for the same vectors.
    """

    def __init__(self) -> None:
        self.state: Any = None

    def __enter__(self) -> None:
        self.outer = np.random.get_state()  # noqa: NPY002 (cma uses the legacy generator)
        if self.state is not None:
            np.random.set_state(self.state)  # noqa: NPY002

    def __exit__(self, *exc: object) -> None:
        self.state = np.random.get_state()  # noqa: NPY002
        np.random.set_state(self.outer)  # noqa: NPY002


def _run_cma(plan: TunePlan, evaluator: _Evaluator) -> str:
    """CMA-ES (the ``cma`` package) in the unit box of the search coordinates.

    x0 is the box's centre and ``sigma0`` a fraction of its width; bounds are ``cma``'s. CMA-ES
    uses only the ranks of a generation, so the constraints rank as DE's rules do: a feasible
    candidate by its objective, any infeasible one after every feasible one of its generation,
    by its total violation.
    """
    try:
        import cma
    except ImportError:
        raise TuneError(
            "tune",
            [FieldProblem("optimizer", "cma needs the cma package", "pip install quadsim[cma]")],
        ) from None
    spec = plan.spec
    lows, highs = np.array([p.search_bounds for p in plan.parameters]).T
    rng = _GlobalRandomState()
    options = {
        "bounds": [0.0, 1.0],
        "popsize": spec.population,
        "seed": spec.seed + 1,  # cma reads 0 as "draw a seed"
        "verbose": -9,
    }
    with rng:
        es = cma.CMAEvolutionStrategy(np.full(len(lows), 0.5), spec.sigma0, options)
    for g in range(plan.generations):
        with rng:
            unit = es.ask()
        evaluator.generation = g
        values = evaluator.evaluate(lows + (highs - lows) * np.array(unit))
        feasible = [bool(np.all(e.violations == 0)) for e in values]
        ceiling = max([e.objective for e, f in zip(values, feasible, strict=True) if f] + [0.0])
        fitness = [
            e.objective if f else abs(ceiling) + 1.0 + float(np.minimum(e.violations, 1e300).sum())
            for e, f in zip(values, feasible, strict=True)
        ]
        with rng:
            es.tell(unit, fitness)
        if es.stop():
            return f"cma stopped: {dict(es.stop())}"
    return f"budget: {plan.generations} generations"


def _new_manifest(plan: TunePlan, options: dict[str, Any]) -> dict[str, Any]:
    return {
        "kind": "tune",
        "name": plan.spec.name,
        "spec": plan.spec.model_dump(mode="json"),
        "definition": plan.definition(),
        "fingerprint": plan.fingerprint(),
        "controller": plan.controller,
        "parameters": [
            {
                "name": p.name,
                "low": p.bound.low,
                "high": p.bound.high,
                "scale": p.bound.scale,
                "fields": [d for t in p.targets for d in t.dotted()],
            }
            for p in plan.parameters
        ],
        "objective": plan.objective.text,
        "constraints": [c.text for c in plan.constraints],
        "members": json.loads(plan.member_table.to_json(orient="records")),
        "member_fingerprints": [m.fingerprint() for m in plan.members],
        "base_scenario": plan.base.resolved(),
        "budget": {
            "simulations": plan.spec.budget,
            "population": plan.spec.population,
            "members": plan.n_members,
            "generations": plan.generations,
        },
        "options": options,
        "provenance": provenance(),
        "status": "running",
    }


def _best(plan: TunePlan, history: pd.DataFrame) -> dict[str, Any] | None:
    """The best feasible candidate of the history (first of equals), or None."""
    feasible = history[history["feasible"]]
    if feasible.empty:
        return None
    row = feasible.loc[feasible["objective"].idxmin()]
    values = {p.name: float(row[p.column]) for p in plan.parameters}
    controller = plan.controller_spec(values)
    controller["name"] = f"{controller['name']}_tuned"
    return {
        "eval": int(row["eval"]),
        "values": values,
        "objective_search": float(row["objective"]),
        "controller": controller,
    }


def evaluate_preset(plan: TunePlan, controller: dict[str, Any]) -> dict[str, Any]:
    """Objective and constraints of ``controller`` over the members, one simulation each.

    Each member is simulated alone, as ``quadsim run`` simulates a scenario file, so the
    values are exactly those a user gets by running the member files with the preset.
    """
    from ..simulation.batch import simulate

    rows = []
    for data in plan.member_data:
        scenario = Scenario.model_validate({**data, "controllers": [controller]})
        rows.append(simulate(scenario).summary)
    summary = pd.concat(rows, ignore_index=True)
    return score_summary(plan, summary, controller)


def score_summary(
    plan: TunePlan, summary: pd.DataFrame, controller: dict[str, Any]
) -> dict[str, Any]:
    """Objective, constraint values and feasibility of ``controller``'s summary rows.

    ``summary`` holds one row per member, in member order; ``param(name)`` terms are read
    from ``controller`` (a resolved controller mapping, e.g. a preset file's).
    """
    metrics = {a.metric: summary[a.metric].to_numpy() for a in plan.aggregates}
    params = {Param(k): v for k, v in plan.read_values(controller).items()}
    values = {**aggregate_values(plan.aggregates, metrics), **params}
    objective = plan.objective.value(values)
    checks = {c.text: c.evaluate(values) for c in plan.constraints}
    return {
        "objective": objective,
        "feasible": bool(math.isfinite(objective) and all(v == 0 for _, _, v in checks.values())),
        "constraints": {
            t: {"left": a, "right": b, "violation": v} for t, (a, b, v) in checks.items()
        },
        "aggregates": {a.text(): values[a] for a in plan.aggregates},
    }


def _write_best(plan: TunePlan, folder: Path, best: dict[str, Any]) -> None:
    controller = best["controller"]
    header = [
        f"# quadsim tune {plan.spec.name}: best feasible candidate (evaluation {best['eval']})",
        f"# objective {plan.objective.text} = {best['objective']!r}",
        f"#   over {plan.n_members} member(s) (members/member-*.yaml), one run each;",
        f"#   batched search value {best['objective_search']!r}",
    ]
    header += [
        f"# constraint {t}: violation {c['violation']!r}" for t, c in best["constraints"].items()
    ]
    header += [
        f"# tuned: {', '.join(f'{k} = {v!r}' for k, v in best['values'].items())}",
        "# A controller preset: list it in a scenario's controllers as the file's path.",
    ]
    ordered = {"type": controller["type"], "name": controller["name"], **controller}
    text = "\n".join(header) + "\n" + yaml.safe_dump(ordered, sort_keys=False)
    write_text(text, folder / "best.yaml")
    for m, data in enumerate(plan.member_data):
        member = {**data, "name": f"{data['name']}-member-{m:03d}", "controllers": ["../best.yaml"]}
        values = plan.member_table.iloc[m].to_dict()
        note = ", ".join(
            f"{k.removeprefix('param_')}={v}" for k, v in values.items() if k != "member"
        )
        text = f"# member {m} of the robustness set of {plan.spec.name}: {note or 'the base'}\n"
        write_text(
            text + yaml.safe_dump(member, sort_keys=False),
            folder / "members" / f"member-{m:03d}.yaml",
        )


def _plot(history: pd.DataFrame, path: Path, plan: TunePlan) -> Path | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    from ..foundation.storage import atomic_write

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=100)
    feasible = history[history["feasible"]]
    ax.scatter(
        feasible["sims"], feasible["objective"], s=6, alpha=0.35, color="0.5",
        label="feasible candidates",
    )  # fmt: skip
    best = history["best_so_far"].where(np.isfinite(history["best_so_far"]))
    ax.step(history["sims"], best, where="post", color="C0", label="best feasible so far")
    ax.set_xlabel("simulations (candidates x members)")
    ax.set_ylabel(plan.objective.text)
    finite = best.dropna()
    if len(finite):
        low = float(finite.min())
        high = float(np.nanpercentile(feasible["objective"], 90)) if len(feasible) else low
        high = max(high, float(finite.max()))
        if low > 0 and high / low > 20:
            ax.set_yscale("log")
            ax.set_ylim(low / 1.2, high * 1.2)
        else:
            pad = 0.05 * (high - low) or 0.05 * abs(low) or 1.0
            ax.set_ylim(low - pad, high + pad)
    ax.set_title(f"{plan.spec.name}: {plan.spec.optimizer}, population {plan.spec.population}")
    ax.legend(loc="upper right")
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png"))
    plt.close(fig)
    return path


def tune(
    source: str | Path | Scenario,
    out: str | Path = "results",
    **overrides: Any,
) -> TuneResult:
    """Load, plan and run a tuning run in one call (``overrides``: :class:`TuneSpec` fields).

    Examples
    --------
    >>> quadsim.experiments.tuning.tune("scenarios/hover.yaml", controller="fbl",
    ...     params={"kp.z": "log(10, 1000)"}, objective="mean(z_ise)")  # doctest: +SKIP
    """
    run_options = {
        k: overrides.pop(k) for k in ("max_memory", "progress", "plot") if k in overrides
    }
    if isinstance(source, Scenario):
        spec, base = TuneSpec(name=source.name), source
    else:
        spec, base = load_tune(source)
    spec = merge_spec(spec, **overrides)
    return run_tune(build_tune(spec, base), out, **run_options)
