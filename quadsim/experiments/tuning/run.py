"""Running (or resuming) a tuning run into its folder."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from ...foundation.errors import FieldProblem
from ...foundation.storage import (
    FolderLock,
    FolderLockedError,
    make_folder,
    remove_abandoned_temps,
    write_json,
    write_parquet,
)
from ...schema import Scenario
from ...schema.overrides import describe, effects
from ...simulation.provenance import provenance
from ..chunks import DEFAULT_MAX_MEMORY
from ..run_options import MEMORY
from .evaluate import Evaluator, TuneProgress
from .optimizers import run_cma, run_de
from .outputs import best_candidate, evaluate_preset, plot_convergence, write_best
from .plan import TunePlan, build_tune
from .spec import TuneError, build_spec

__all__ = ["TuneResult", "run_tune", "tune"]


#: Files written with atomic_write in a tuning folder.
_WRITTEN = r"batch-\d{5}\.parquet|history\.parquet|manifest\.json|best\.yaml|member-\d{3,}\.yaml"


LOCK_FILE = ".quadsim-tune.lock"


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
    before = manifest.get("overrides", [])
    if effects(before) != effects(plan.overrides):
        problems.append(
            FieldProblem(
                "--set",
                f"this run was started with {describe(before)}, now {describe(plan.overrides)}"
                "; resuming would mix evaluations of both",
                f"the first run's ({describe(before)}), or another --out or --name",
            )
        )
    elif manifest.get("fingerprint") != plan.fingerprint():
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
        For a ``max_memory`` out of :data:`~quadsim.experiments.run_options.MEMORY`, if the folder
        holds another tuning run, was started with other ``--set`` items or another
        ``max_memory``, or another process is tuning into it now.
    """
    start = time.perf_counter()
    problem = MEMORY.field_problem("--max-memory", max_memory)
    if problem is not None:
        raise TuneError("tune", [problem])
    folder = make_folder(Path(out) / plan.folder_name())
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

        evaluator = Evaluator(plan, folder, int(max_memory), progress)
        replayed = evaluator.sims
        if progress is not None:
            progress(0, math.inf)
        stopped = (
            run_cma(plan, evaluator) if plan.spec.optimizer == "cma" else run_de(plan, evaluator)
        )
        history = pd.DataFrame(evaluator.candidates)
        write_parquet(history, folder / "history.parquet")
        best = best_candidate(plan, history)
        if best is not None:
            best.update(evaluate_preset(plan, best["controller"]))
            write_best(plan, folder, best)
        figure = None
        if plot:
            figure = plot_convergence(history, folder / "convergence.png", plan)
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
        "overrides": [o.record() for o in plan.overrides],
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


def tune(
    source: str | Path | Scenario,
    out: str | Path = "results",
    *,
    overrides: Sequence[str] = (),
    **fields: Any,
) -> TuneResult:
    """Load, plan and run a tuning run in one call.

    ``overrides`` are ``--set`` items applied to the base scenario; ``fields`` are
    :class:`~.spec.TuneSpec` fields (merged by :func:`~.spec.merge_spec`) and the options of
    :func:`run_tune` (``max_memory``, ``progress``, ``plot``).

    Examples
    --------
    >>> quadsim.experiments.tuning.tune("scenarios/hover.yaml", controller="fbl",
    ...     params={"kp.z": "log(10, 1000)"}, objective="mean(z_ise)")  # doctest: +SKIP
    """
    run_options = {k: fields.pop(k) for k in ("max_memory", "progress", "plot") if k in fields}
    spec, base, applied = build_spec(source, overrides=overrides, **fields)
    return run_tune(build_tune(spec, base, applied), out, **run_options)
