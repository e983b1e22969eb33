"""The plan of a tuning run (:class:`TunePlan`): the tuned parameters resolved to scenario
fields, the robustness set drawn once, the aggregates to record, and the fingerprint.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from pydantic import ValidationError

from ...foundation.digests import DIGEST_LENGTH, digest
from ...foundation.errors import FieldProblem
from ...foundation.extras import require_extra
from ...schema import Scenario
from ...schema.loading import problems_from_validation
from ...schema.overrides import Override, conflicts, effects
from ...schema.targets import Target, TargetError, resolve_target, set_path
from ..objectives import (
    Aggregate,
    Constraint,
    Objective,
    ObjectiveError,
    Param,
    parse_constraint,
    parse_objective,
)
from ..sweep import SweepSpec, expand
from .spec import Bound, RobustnessSpec, TuneError, TuneSpec, parse_bound

__all__ = ["TunePlan", "build_tune"]


#: Aggregates always recorded in the history (besides those of the objective and constraints).
REPORTED = (
    "mean(z_ss_error_abs)",
    "mean(z_overshoot_pct)",
    "mean(u1_chattering)",
    "max(max_tilt_deg)",
    "count(diverged)",
)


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
    #: The ``--set`` items applied to the base scenario before planning.
    overrides: list[Override] = field(default_factory=list)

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
        """``<name>-<hash>``: :data:`FOLDER_SUFFIX_BYTES` more than the tuning's name."""
        return f"{self.spec.name}-{digest(self.definition())}"

    def fingerprint(self) -> str:
        """Hash of the spec, the ``--set`` items, the tuned controller and every member
        (changes if a preset does)."""
        data: dict[str, Any] = {
            "definition": self.definition(),
            "controller": self.controller,
            "members": [m.fingerprint() for m in self.members],
        }
        if self.overrides:  # left out when there are none: older folders keep theirs
            data["overrides"] = effects(self.overrides)
        return digest(data)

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


#: Bytes a tuning folder's name adds to the tuning's name: ``-`` and the 10-character hash.
FOLDER_SUFFIX_BYTES = 1 + DIGEST_LENGTH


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
        from ...schema.presets import available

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


def _on_tuned(
    overrides: Sequence[Override], base: Scenario, controller: dict[str, Any]
) -> list[Override]:
    """``overrides`` with their addresses as in the tuned scenario, which flies only the tuned
    controller (as ``controllers[0]``); addresses of the other controllers are left out."""
    names = [c["name"] for c in base.resolved()["controllers"]]
    index = names.index(controller["name"]) if controller["name"] in names else None
    out = []
    for o in overrides:
        pairs = []
        for key, dotted in zip(o.keys, o.addresses, strict=True):
            if key[:1] == ("controllers",) and len(key) > 1:
                if key[1] != index:
                    continue
                key = ("controllers", 0, *key[2:])
            pairs.append((key, dotted))
        out.append(
            Override(
                o.text, o.path, o.value, tuple(d for _, d in pairs), tuple(k for k, _ in pairs)
            )
        )
    return out


def build_tune(spec: TuneSpec, base: Scenario, overrides: Sequence[Override] = ()) -> TunePlan:
    """Resolve the controller, parameters, robustness set and objective of a tuning run.

    Parameters
    ----------
    spec : TuneSpec
        What to tune.
    base : Scenario
        The base scenario, with ``overrides`` already applied
        (:func:`~quadsim.experiments.tuning.spec.build_spec` applies them).
    overrides : sequence of Override
        The ``--set`` items applied to ``base``: recorded in the plan (manifest, fingerprint,
        member files), and refused where a tuned or a robustness parameter sets the same field.

    Raises
    ------
    TuneError
        Naming the field for an unknown controller or parameter, bad bounds, bounds the schema
        rejects, a parameter that the robustness set also sets, a ``--set`` of a tuned or
        robustness field, an unparsable objective or constraint, and a budget smaller than one
        generation.
    MissingExtraError
        For ``optimizer: cma`` without the ``cma`` extra (before any work, not when the
        optimiser starts).
    """
    if spec.optimizer == "cma":
        require_extra("cma", "quadsim tune (optimizer: cma)")
    controller = _pick_controller(base, spec.controller)
    tuned_overrides = _on_tuned(overrides, base, controller)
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
    varied = {
        f"the tuned parameter {p.name!r}": [a for t in p.targets for a in t.addresses]
        for p in parameters
    }
    clashes = conflicts(tuned_overrides, varied)
    if clashes:
        raise TuneError("tune", clashes)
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
    expressions: list[Objective | Constraint] = [objective, *constraints]
    unknown = [q.name for e in expressions for q in e.params if q.name not in names]
    if unknown:
        raise TuneError(
            "tune",
            [
                FieldProblem(f"param({n})", "not a tuned parameter", ", ".join(names))
                for n in unknown
            ],
        )
    members, table = _members(spec.robustness, tuned, tuned_overrides)
    plan = TunePlan(spec, tuned, controller, parameters, members, table, objective, constraints)
    plan.member_data = [m.resolved() for m in members]
    plan.overrides = list(overrides)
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


def _members(
    robust: RobustnessSpec,
    tuned: Scenario,
    overrides: Sequence[Override] = (),
    where: str = "robustness",
) -> tuple[list[Scenario], pd.DataFrame]:
    """The member scenarios of a robustness set (``where``: its block, for messages) and
    their table; ``overrides`` (addressed as in ``tuned``) may not set what a member
    parameter sets."""
    if not robust.params:
        return [tuned], pd.DataFrame({"member": [0]})
    sweep_spec = SweepSpec(name="robustness", **robust.model_dump())
    sweep_plan = expand(sweep_spec, tuned)
    varied = {
        f"the {where} parameter {p.name!r}": p.target.addresses for p in sweep_plan.parameters
    }
    clashes = conflicts(overrides, varied)
    if clashes:
        raise TuneError("tune", clashes)
    table = sweep_plan.points.rename(columns={"point": "member"})
    for p in sweep_plan.parameters:
        for address in p.target.addresses:
            if address[:2] == ("controllers", 0):
                raise TuneError(
                    "tune",
                    [
                        FieldProblem(
                            f"{where}.params.{p.name}",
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
    from ...plant.model import INPUT_NAMES
    from ...simulation import metrics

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
