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

The held-out members must be members the tuning does not fly: a held-out set that shares a
member with the tuning set is refused before anything runs (:func:`check_holdout`). The study
folder is a resumable job (:mod:`.runner`) holding a tuning folder per controller.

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

from ..foundation.digests import digest
from ..foundation.errors import FieldProblem
from ..foundation.fields import StrictModel
from ..foundation.files import load_yaml_file
from ..foundation.storage import write_parquet, write_text
from ..schema import Scenario, scenario_from_dict
from ..schema.loading import problems_from_validation
from ..schema.overrides import Override, apply_overrides, effects
from ..simulation.provenance import provenance
from .chunks import DEFAULT_MAX_MEMORY
from .launch import Launcher, LaunchSpec
from .runner import JobKind, open_job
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
from .tuning.evaluate import fly_members
from .tuning.plan import _members, _on_tuned
from .tuning.run import TUNE

__all__ = [
    "StudySpec",
    "build_study",
    "check_holdout",
    "load_study",
    "merge_study",
    "plan_study",
    "run_study",
]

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


#: Lock file of a study folder (held by the one process running or resuming the study).
LOCK_FILE = ".quadsim-study.lock"


def _fingerprint_problem(manifest: dict[str, Any]) -> str | None:
    # Studies recorded no fingerprint before the format field; every formatted one has it.
    if "format" in manifest and not isinstance(manifest.get("fingerprint"), str):
        return "lacks fingerprint"
    return None


#: The tuning study as a kind of resumable job (:mod:`.runner`); its tuning runs are jobs of
#: their own, in subfolders.
STUDY = JobKind(
    name="study",
    noun="tuning study",
    unit="tuning run",
    lock_file=LOCK_FILE,
    written=r"comparison\.parquet|comparison\.md|manifest\.json",
    subfolders=(),
    error=TuneError,
    legacy_kinds=("tune_study",),
    elsewhere="another --out (or another study name)",
    option_problem=TUNE.option_problem,
    option_defaults=TUNE.option_defaults,
    check=_fingerprint_problem,
)


def _label(table: pd.DataFrame, index: int) -> str:
    """A member's parameter values, e.g. ``mass=2.5, seed=4``."""
    row = table.iloc[index]
    values = [f"{c.removeprefix('param_')}={row[c]:.6g}" for c in table if c.startswith("param_")]
    return ", ".join(values) or "the base scenario"


def check_holdout(plan: TunePlan, holdout: list[Scenario], holdout_table: pd.DataFrame) -> None:
    """Refuse a held-out set that shares a member with the tuning set.

    The held-out members are, by the study's definition, members the tuning never flew: a
    score on a tuning member measures the search, not how the tuned gains generalise. Members
    are compared as whole scenarios (their fingerprints: plant, environment, seed, ...).

    Raises
    ------
    TuneError
        Naming ``study.holdout`` and ``study.tune.robustness`` and the shared members.
    """
    tuning = {m.fingerprint(): i for i, m in enumerate(plan.members)}
    shared = [
        (h, tuning[m.fingerprint()]) for h, m in enumerate(holdout) if m.fingerprint() in tuning
    ]
    if not shared:
        return
    if len(shared) == len(holdout) == len(tuning):
        problem = (
            f"the held-out set is the tuning set (study.tune.robustness): the same "
            f"{len(holdout)} member(s), so the held-out scores would be tuning scores"
        )
    else:
        pairs = "; ".join(
            f"held-out member {h} ({_label(holdout_table, h)}) is tuning member {t}"
            for h, t in shared[:3]
        )
        more = f" and {len(shared) - 3} more" if len(shared) > 3 else ""
        problem = (
            f"{len(shared)} of the {len(holdout)} held-out member(s) are in the tuning set "
            f"(study.tune.robustness): {pairs}{more}"
        )
    raise TuneError(
        "study",
        [
            FieldProblem(
                "study.holdout",
                problem,
                "held-out members the tuning does not fly: other draws (another seed), other "
                "values, or another range than study.tune.robustness",
            )
        ],
    )


def plan_study(
    spec: StudySpec, base: Scenario, overrides: Sequence[Override] = ()
) -> tuple[TuneSpec, dict[str, tuple[TunePlan, list[Scenario]]]]:
    """The shared tuning spec, and every controller's tuning plan and held-out members.

    Raises
    ------
    TuneError
        For a tuning spec or controller parameters the schema refuses, ``--set`` items that
        set what a tuned, robustness or holdout parameter sets, and a held-out set that shares
        members with the tuning set (:func:`check_holdout`).
    """
    shared = _shared(spec)
    plans = {}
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
        holdout, table = _members(spec.holdout, plan.base, on_tuned, "holdout")
        check_holdout(plan, holdout, table)
        plans[preset] = plan, holdout
    return shared, plans


def study_fingerprint(spec: StudySpec, base: Scenario, overrides: Sequence[Override] = ()) -> str:
    """Of the study block, the base scenario and the ``--set`` items: a study folder holds one
    study."""
    data: dict[str, Any] = {"study": spec.model_dump(mode="json"), "base": base.fingerprint()}
    if overrides:
        data["overrides"] = effects(overrides)
    return digest(data)


def run_study(
    spec: StudySpec,
    base: Scenario,
    out: str | Path = "results",
    *,
    max_memory: int = DEFAULT_MAX_MEMORY,
    max_sims: int | None = None,
    launch: LaunchSpec | Launcher | None = None,
    progress: Callable[[str, TunePlan], Callable[[int, float], None] | None] | None = None,
    announce: Callable[[str], None] | None = None,
    overrides: Sequence[Override] = (),
) -> pd.DataFrame:
    """Tune every controller of the study alike, evaluate presets and tuned controllers.

    Parameters
    ----------
    spec, base
        From :func:`load_study`.
    out : path
        Parent folder; the study goes to ``out/<study name>/`` (one tuning folder per
        controller inside, each resumable as ``quadsim tune`` runs are). The study folder is
        a resumable job of its own (:mod:`.runner`): locked while it runs, its manifest holds
        the study's fingerprint and recorded options.
    max_memory, max_sims
        Passed to :func:`quadsim.experiments.tuning.run_tune`.
    launch : LaunchSpec or Launcher, optional
        Where the chunks of every generation, and the flights of the comparison, run (one
        launcher for the whole study; default this process).
    progress : callable, optional
        ``progress(controller, plan)`` returns the progress callback of that tuning run.
    announce : callable, optional
        Called with a line as each controller starts.
    overrides : sequence of Override
        The ``--set`` items applied to ``base`` (:func:`build_study`): recorded in the study's
        manifest and in every tuning folder, and refused where a tuned, a robustness or a
        holdout parameter sets the same field.

    Returns
    -------
    pandas.DataFrame
        The comparison table (also written as ``comparison.parquet`` and ``comparison.md``).

    Raises
    ------
    TuneError
        See :func:`plan_study`; and a study folder that holds another study, a damaged
        manifest, or is being run by another process.
    """
    shared, plans = plan_study(spec, base, overrides)
    options = {"max_memory": int(max_memory), "max_sims": max_sims}
    fingerprint = study_fingerprint(spec, base, overrides)
    with open_job(
        STUDY,
        Path(out) / spec.name,
        fingerprint=fingerprint,
        options=options,
        overrides=overrides,
        launch=launch,
    ) as job:
        manifest = {
            **(job.stored or {}),
            "name": spec.name,
            "study": spec.model_dump(mode="json"),
            "overrides": [o.record() for o in overrides],
            "base_scenario": base.resolved(),
            "fingerprint": fingerprint,
            "options": options,
            "executor": job.launcher.description,
            "provenance": provenance(),
            "status": "running",
        }
        job.save(manifest)
        rows: list[dict[str, Any]] = []
        tuned_runs: dict[str, TuneResult] = {}
        for preset, (plan, holdout) in plans.items():
            if announce is not None:
                announce(
                    f"{preset}: {len(plan.parameters)} parameter(s), "
                    f"{plan.generations} generation(s) of {plan.sims_per_generation} simulations"
                )
            callback = progress(preset, plan) if progress is not None else None
            result = run_tune(
                plan,
                job.folder,
                max_memory=max_memory,
                max_sims=max_sims,
                launch=job.launcher,
                progress=callback,
            )
            tuned_runs[preset] = result
            rows += _compare(preset, plan, holdout, result, job.launcher)
        table = pd.DataFrame(rows)
        write_parquet(table, job.folder / "comparison.parquet")
        write_text(markdown_table(table, spec, shared), job.folder / "comparison.md")
        manifest.update(
            status="complete",
            tuning_folders={k: str(v.folder) for k, v in tuned_runs.items()},
            best={k: (v.best or {}).get("values") for k, v in tuned_runs.items()},
        )
        job.save(manifest)
    return table


def _compare(
    preset: str, plan: TunePlan, holdout: list[Scenario], result: TuneResult, launcher: Launcher
) -> list[dict[str, Any]]:
    """The comparison rows of one controller: preset and tuned, on tuning and held-out members."""
    variants = {"preset": plan.controller}
    tuned_values = ""  # the tuned row's parameter values (JSON); the preset row has none
    if result.best is not None:
        variants["tuned"] = result.best["controller"]
        tuned_values = json.dumps(result.best["values"])
    table_plan = _table_plan(plan)
    rows = []
    for variant, controller in variants.items():
        for set_name, members in (("tuning", plan.members), ("holdout", holdout)):
            summary = fly_members([m.resolved() for m in members], controller, launcher)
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
            values = score_summary(table_plan, summary, controller)["aggregates"]
            row.update({column: values[agg] for column, agg in TABLE})
            if variant == "tuned":
                row["tuned"] = tuned_values
            rows.append(row)
    return rows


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
