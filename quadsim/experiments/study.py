r"""A fair tuning comparison: several controllers tuned alike, then flown on held-out members.

A study file is a scenario with a ``study:`` block (``quadsim tune STUDY.yaml`` runs it)::

    study:
      name: tuned_comparison
      tune:                      # one TuneSpec shared by every controller (all but params)
        objective: mean(z_itae) + 0.05 * mean(u1_chattering)
        constraints: [count(diverged) == 0]
        robustness: {params: {mass: uniform(1.5, 5)}, samples: 8, seed: 1}
        population: 24
        budget: 4800
      controllers:               # preset name -> its tuned parameters and bounds
        fbl_paper: {kp: log(10, 1000), kd: log(2, 100)}
        fosmc_paper: {beta: linear(0.05, 0.95), lambda: log(0.5, 50)}
      holdout:                   # members not in the tuning set (a robustness spec)
        params: {mass: uniform(1.5, 5), seed: range(100, 116)}
        mode: zip
        samples: 16
        seed: 99

``quadsim tune STUDY.yaml`` may change the shared tuning spec (``--objective``,
``--constraint``, ``--robust...``, ``--optimizer``, ``--population``, ``--budget``, ``--seed``,
``--tol``), the study's name (``--name``) and its base scenario (``--set``):
:func:`build_study`. The controllers and their parameters are the study's own, so
``--controller`` and ``--param`` are refused.

Each controller is tuned by :func:`quadsim.experiments.tuning.run_tune` with the same objective,
constraints, robustness set, population, budget and seed, so none gets more search than
another. Every preset and its tuned controller are then flown on the tuning members and on the
held-out members, one simulation per member (as ``quadsim run`` flies them), and the table
``comparison.parquet`` / ``comparison.md`` reports per controller, variant (preset, tuned) and
set (tuning, holdout) the objective and the mean altitude error, overshoot and chattering.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
from pydantic import Field, ValidationError

from ..foundation.errors import FieldProblem
from ..foundation.fields import StrictModel
from ..foundation.files import load_yaml_file
from ..foundation.storage import write_json, write_parquet, write_text
from ..schema import Scenario, scenario_from_dict
from ..schema.loading import problems_from_validation
from ..schema.overrides import Override, apply_overrides
from ..simulation.provenance import provenance
from .tuning import (
    RobustnessSpec,
    TuneError,
    TunePlan,
    TuneResult,
    TuneSpec,
    build_tune,
    merge_spec,
    run_tune,
    score_summary,
)
from .tuning.plan import _members, _on_tuned

__all__ = ["StudySpec", "build_study", "load_study", "merge_study", "run_study"]

#: Columns of the comparison table: (column, aggregate) over the members of a set.
TABLE = (
    ("altitude_error_m", "mean(z_ss_error_abs)"),
    ("z_overshoot_pct", "mean(z_overshoot_pct)"),
    ("u1_chattering", "mean(u1_chattering)"),
    ("z_itae", "mean(z_itae)"),
    ("max_tilt_deg", "max(max_tilt_deg)"),
    ("diverged", "count(diverged)"),
)


class StudySpec(StrictModel):
    """The ``study:`` block of a study file."""

    name: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$", description="study name")
    tune: dict[str, Any] = Field(description="the tuning spec shared by every controller")
    controllers: dict[str, dict[str, Any]] = Field(
        min_length=1, description="controller preset -> parameters and bounds"
    )
    holdout: RobustnessSpec = Field(description="held-out members (not in the tuning set)")


def load_study(path: str | Path) -> tuple[StudySpec, Scenario] | None:
    """The study of a file with a ``study:`` block, or None for any other file.

    Raises
    ------
    TuneError
        For a file the reader refuses (:mod:`quadsim.foundation.files`) or an invalid study.
    """
    path = Path(path)
    data = load_yaml_file(path, TuneError)  # unreadable, duplicate keys, too deep: TuneError
    if not isinstance(data, dict) or "study" not in data:
        return None
    block = data.pop("study")
    try:
        spec = StudySpec.model_validate(block)
    except ValidationError as exc:
        problems = problems_from_validation(exc, StudySpec)
        raise TuneError(
            str(path), [FieldProblem(f"study.{p.location}", p.problem, p.allowed) for p in problems]
        ) from None
    base = scenario_from_dict(data, source=str(path), folder=path.parent)
    return spec, base


#: Options of ``quadsim tune`` that a study does not take: it names its own controllers and
#: their parameters (``study.controllers``).
NOT_FOR_STUDIES = {"controller": "--controller", "params": "--param"}


def merge_study(spec: StudySpec, *, name: str | None = None, **fields: Any) -> StudySpec:
    """The study with the caller's options merged (a new StudySpec; ``spec`` is left as is).

    Parameters
    ----------
    spec : StudySpec
        The study as read.
    name : str, optional
        A new study name (its folder).
    **fields
        Fields of the shared tuning spec, merged by
        :func:`~quadsim.experiments.tuning.merge_spec` (``None`` keeps the study's).

    Raises
    ------
    TuneError
        For ``controller`` or ``params`` (a study's own), and for values the schema rejects.
    """
    refused = [
        FieldProblem(option, "a study tunes the controllers and parameters of its "
                     "study.controllers block", "no " + option)
        for key, option in NOT_FOR_STUDIES.items()
        if fields.get(key)
    ]  # fmt: skip
    if refused:
        raise TuneError("study", refused)
    # Validated as run_study reads it, so a bad value is refused before any tuning starts.
    merged = merge_spec(_shared(spec), **fields)
    # Only what was given: the study's tune block stays as written, with these changes.
    given = {
        k
        for k, v in fields.items()
        if v is not None and not (isinstance(v, dict) and all(x is None for x in v.values()))
    }
    tune = {**spec.tune, **merged.model_dump(mode="json", include=given)}
    data = {**spec.model_dump(), "tune": tune}
    if name is not None:
        data["name"] = name
    try:
        return StudySpec.model_validate(data)
    except ValidationError as exc:
        problems = problems_from_validation(exc, StudySpec)
        raise TuneError(
            "study", [FieldProblem(f"study.{p.location}", p.problem, p.allowed) for p in problems]
        ) from None


def build_study(
    source: str | Path, *, overrides: Sequence[str] = (), **fields: Any
) -> tuple[StudySpec, Scenario, list[Override]] | None:
    """The study of ``source`` with the caller's options merged, or None if it is no study.

    Parameters
    ----------
    source : path
        A file; a study is a file with a ``study:`` block (:func:`load_study`).
    overrides : sequence of str
        ``PATH=VALUE`` items (``--set``) applied to the base scenario, validated like the file.
    **fields
        Merged by :func:`merge_study`.

    Returns
    -------
    (spec, base, applied) or None
        The merged study, its base scenario with the overrides applied and what each override
        changed (for :func:`run_study`).
    """
    study = load_study(source)
    if study is None:
        return None
    spec, base = study
    base, applied = apply_overrides(base, overrides, source=str(source))
    return merge_study(spec, **fields), base, applied


def _shared(spec: StudySpec) -> TuneSpec:
    """The tuning spec every controller of the study shares (without parameters)."""
    try:
        return TuneSpec.model_validate({**spec.tune, "params": {}})
    except ValidationError as exc:
        problems = problems_from_validation(exc, TuneSpec)
        raise TuneError(
            "study.tune", [FieldProblem(p.location, p.problem, p.allowed) for p in problems]
        ) from None


def _flights(plan: TunePlan, controller: dict[str, Any], members: list[Scenario]) -> pd.DataFrame:
    """One ``simulate()`` per member, as ``quadsim run`` flies a scenario file."""
    from ..simulation.batch import simulate

    rows = [
        simulate(Scenario.model_validate({**m.resolved(), "controllers": [controller]})).summary
        for m in members
    ]
    return pd.concat(rows, ignore_index=True)


def run_study(
    spec: StudySpec,
    base: Scenario,
    out: str | Path = "results",
    *,
    progress: Callable[[str, TunePlan], Callable[[int, float], None] | None] | None = None,
    announce: Callable[[str], None] | None = None,
    overrides: Sequence[Override] = (),
    **options: Any,
) -> pd.DataFrame:
    """Tune every controller of the study alike, evaluate presets and tuned controllers.

    Parameters
    ----------
    spec, base
        From :func:`load_study` or :func:`build_study`.
    out : path
        Parent folder; the study goes to ``out/<study name>/`` (one tuning folder per
        controller inside, each resumable as ``quadsim tune`` runs are).
    progress : callable, optional
        ``progress(controller, plan)`` returns the progress callback of that tuning run.
    announce : callable, optional
        Called with a line as each controller starts.
    overrides : sequence of Override
        The ``--set`` items applied to ``base`` (:func:`build_study`): recorded in the study's
        manifest and in every tuning folder, and refused where a tuned, a robustness or a
        holdout parameter sets the same field.
    **options
        Passed to :func:`quadsim.experiments.tuning.run_tune` (``max_memory``).

    Returns
    -------
    pandas.DataFrame
        The comparison table (also written as ``comparison.parquet`` and ``comparison.md``).
    """
    folder = Path(out) / spec.name
    rows: list[dict[str, Any]] = []
    tuned_runs: dict[str, TuneResult] = {}
    shared = _shared(spec)
    # Every controller's plan and holdout set first: a bad spec is refused before any tuning.
    plans: dict[str, tuple[TunePlan, list[Scenario]]] = {}
    for preset, params in spec.controllers.items():
        tune_spec = merge_spec(shared, name=f"{spec.name}-{preset}", controller=preset)
        try:
            tune_spec = TuneSpec.model_validate({**tune_spec.model_dump(), "params": params})
        except ValidationError as exc:
            problems = problems_from_validation(exc, TuneSpec)
            raise TuneError(
                f"study.controllers.{preset}",
                [FieldProblem(p.location, p.problem, p.allowed) for p in problems],
            ) from None
        plan = build_tune(tune_spec, base, overrides)
        on_tuned = _on_tuned(overrides, base, plan.controller)
        holdout, _ = _members(spec.holdout, plan.base, on_tuned, "holdout")
        plans[preset] = plan, holdout
    for preset, (plan, holdout) in plans.items():
        if announce is not None:
            announce(
                f"{preset}: {len(plan.parameters)} parameter(s), "
                f"{plan.generations} generation(s) of {plan.sims_per_generation} simulations"
            )
        callback = progress(preset, plan) if progress is not None else None
        result = run_tune(plan, folder, progress=callback, **options)
        tuned_runs[preset] = result
        variants = {"preset": plan.controller}
        if result.best is not None:
            variants["tuned"] = result.best["controller"]
        for variant, controller in variants.items():
            for set_name, members in (("tuning", plan.members), ("holdout", holdout)):
                summary = _flights(plan, controller, members)
                score = score_summary(plan, summary, controller)
                row = {
                    "controller": preset,
                    "type": controller["type"],
                    "variant": variant,
                    "set": set_name,
                    "members": len(members),
                    "objective": score["objective"],
                    "feasible": score["feasible"],
                }
                table_plan = _table_plan(plan)
                values = score_summary(table_plan, summary, controller)["aggregates"]
                row.update({column: values[agg] for column, agg in TABLE})
                if variant == "tuned":
                    row["tuned"] = json.dumps(result.best["values"])
                rows.append(row)
    table = pd.DataFrame(rows)
    write_parquet(table, folder / "comparison.parquet")
    write_text(markdown_table(table, spec, shared), folder / "comparison.md")
    write_json(
        {
            "kind": "tune_study",
            "name": spec.name,
            "study": spec.model_dump(mode="json"),
            "overrides": [o.record() for o in overrides],
            "base_scenario": base.resolved(),
            "tuning_folders": {k: str(v.folder) for k, v in tuned_runs.items()},
            "best": {k: (v.best or {}).get("values") for k, v in tuned_runs.items()},
            "provenance": provenance(),
        },
        folder / "manifest.json",
    )
    return table


def _table_plan(plan: TunePlan) -> TunePlan:
    """``plan`` with the table's aggregates as objective (to reuse :func:`score_summary`)."""
    from .objectives import parse_objective

    text = " + ".join(agg for _, agg in TABLE)
    return TunePlan(
        plan.spec, plan.base, plan.controller, plan.parameters, plan.members,
        plan.member_table, parse_objective(text), [],
    )  # fmt: skip


def _cell(value: Any, digits: int = 4) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        return f"{value:.{digits}g}"
    return str(value)


def markdown_table(table: pd.DataFrame, spec: StudySpec, shared: TuneSpec) -> str:
    """The comparison as a Markdown table (held-out set first: that is the fair number)."""
    lines = [
        f"Objective `{shared.objective}`; constraints "
        + (", ".join(f"`{c}`" for c in shared.constraints) or "none")
        + f"; budget {shared.budget} simulations each, population {shared.population}, "
        f"seed {shared.seed}.",
        "",
        "| controller | variant | set | objective | altitude error [m] | z overshoot [%] "
        "| u1 chattering | diverged |",
        "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    order = {"holdout": 0, "tuning": 1}
    ordered = table.assign(_o=table["set"].map(order)).sort_values(
        ["_o", "controller", "variant"], kind="stable"
    )
    for r in ordered.to_dict("records"):
        objective = _cell(r["objective"]) + ("" if r["feasible"] else " (infeasible)")
        lines.append(
            f"| {r['controller']} | {r['variant']} | {r['set']} ({r['members']}) | {objective} "
            f"| {_cell(r['altitude_error_m'])} | {_cell(r['z_overshoot_pct'])} "
            f"| {_cell(r['u1_chattering'])} | {int(r['diverged'])} |"
        )
    tuned = table[(table["variant"] == "tuned") & (table["set"] == "tuning")]
    if "tuned" in tuned:
        lines += ["", "Tuned values:", ""]
        lines += [f"- {r['controller']}: {r['tuned']}" for r in tuned.to_dict("records")]
    return "\n".join(lines) + "\n"
