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
from ...foundation.storage import write_parquet
from ...schema import Scenario
from ...simulation.provenance import provenance
from ..chunks import DEFAULT_MAX_MEMORY
from ..launch import Launcher, LaunchSpec
from ..run_options import CHUNK_SIMS, MEMORY
from ..runner import JobKind, open_job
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


def _option_changed(key: str, before: Any, now: Any) -> FieldProblem:
    return FieldProblem(
        OPTIONS[key],
        f"this run was started with {before}, now {now}; the batches would be split "
        "differently and resumed values could differ in the last bit",
        f"the first run's value ({before})",
    )


#: The recorded options of a tuning run, by their command-line names.
OPTIONS = {"max_memory": "--max-memory", "max_sims": "--chunk-sims"}

#: The tuning run as a kind of resumable job (:mod:`quadsim.experiments.runner`).
TUNE = JobKind(
    name="tune",
    noun="tuning run",
    unit="batch",
    lock_file=LOCK_FILE,
    written=_WRITTEN,
    subfolders=("evaluations", "members"),
    error=TuneError,
    required={"fingerprint": str},
    option_problem=_option_changed,
    option_defaults={"max_sims": None},  # before it was an option: no bound
)


def run_tune(
    plan: TunePlan,
    out: str | Path = "results",
    *,
    max_memory: int = DEFAULT_MAX_MEMORY,
    max_sims: int | None = None,
    launch: LaunchSpec | Launcher | None = None,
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
        Memory budget of one simulated chunk [bytes]; a generation larger than it is simulated
        in several chunks.
    max_sims : int, optional
        At most this many simulations per chunk (on top of the memory budget): a generation in
        several chunks runs on several workers at once. ``max_memory`` and ``max_sims`` fix
        how a generation is split, so they are recorded and a resume with others is refused;
        where the chunks run does not change a single bit.
    launch : LaunchSpec or Launcher, optional
        Where the chunks run (:mod:`quadsim.experiments.launch`; default this process). Each
        chunk is a pure function of its scenarios, so a run on a process pool or a Dask
        cluster writes the history, ``best.yaml`` and objectives of a local run, bit for bit.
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
        For a ``max_memory`` or ``max_sims`` out of their ranges
        (:mod:`quadsim.experiments.run_options`), if the
        folder holds another tuning run or a damaged manifest, was started with other ``--set``
        items or another ``max_memory`` or ``max_sims``, or another process is tuning into it
        now.
    LaunchError
        For executor options that cannot be used (a scheduler that does not answer).
    """
    start = time.perf_counter()
    problems = [MEMORY.field_problem("--max-memory", max_memory)]
    if max_sims is not None:
        problems.append(CHUNK_SIMS.field_problem("--chunk-sims", max_sims))
    if any(problems):
        raise TuneError("tune", [p for p in problems if p is not None])
    options = {"max_memory": int(max_memory), "max_sims": max_sims}
    with open_job(
        TUNE,
        Path(out) / plan.folder_name(),
        fingerprint=plan.fingerprint(),
        options=options,
        overrides=plan.overrides,
        launch=launch,
    ) as job:
        folder = job.folder
        manifest = job.stored if job.stored is not None else _new_manifest(plan, options)
        manifest["status"] = "running"
        manifest["executor"] = job.launcher.description
        job.save(manifest)

        evaluator = Evaluator(plan, folder, int(max_memory), progress, max_sims, job.launcher)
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
            best.update(evaluate_preset(plan, best["controller"], job.launcher))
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
        job.save(manifest)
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
    :func:`run_tune` (``max_memory``, ``max_sims``, ``launch``, ``progress``, ``plot``).

    Examples
    --------
    >>> quadsim.experiments.tuning.tune("scenarios/hover.yaml", controller="fbl",
    ...     params={"kp.z": "log(10, 1000)"}, objective="mean(z_ise)")  # doctest: +SKIP
    """
    run_options = {
        k: fields.pop(k)
        for k in ("max_memory", "max_sims", "launch", "progress", "plot")
        if k in fields
    }
    spec, base, applied = build_spec(source, overrides=overrides, **fields)
    return run_tune(build_tune(spec, base, applied), out, **run_options)
