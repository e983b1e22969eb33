"""Running a sweep into its folder, resumably: chunks, the manifest, statistics.

See :mod:`quadsim.experiments.sweep` for what a sweep is and the folder it writes. The folder's
lifecycle (lock, manifest, resume checks) is :mod:`.runner`'s and where the chunks run
:mod:`.launch`'s. The module is still longer than most (about 550 lines) because what is left
is one protocol: the chunk plan, which the manifest's plan, the memory budget and the workers
read one another for, the chunk files that prove a chunk done, and the summary and statistics
they are assembled into; the entry points that build a sweep from a file and the caller's
options (:func:`build_spec`, :func:`sweep`) come last.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
from pydantic import ValidationError

from ..foundation.errors import FieldProblem, ScenarioError
from ..foundation.storage import write_parquet
from ..schema import Scenario
from ..schema.loading import problems_from_validation
from ..schema.overrides import Override, apply_overrides
from ..simulation.memory import batch_bytes
from ..simulation.provenance import provenance
from .chunks import DEFAULT_MAX_MEMORY, plan_chunks, run_chunk
from .launch import DEFAULT_CONNECT_TIMEOUT, Launcher, LaunchSpec
from .run_options import chunk_budget, run_options_problems
from .runner import Job, JobKind, open_job
from .sweep import SweepPlan, SweepResult, SweepSpec, expand, load_sweep

__all__ = ["build_spec", "run_sweep", "sweep"]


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


def _output_options(timeseries: bool, every: int | None) -> dict[str, Any]:
    """The run options that change what a sweep writes (recorded, and checked on resume)."""
    return {"timeseries": bool(timeseries), "decimation": every if timeseries else None}


def _option_changed(key: str, before: Any, now: Any) -> FieldProblem:
    if key == "timeseries":
        text = f"started {'with' if before else 'without'} --timeseries, now "
        text += "with it" if now else "without it"
    else:
        text = f"started with --decimation {before}, now {now}"
    return FieldProblem(
        f"--{key}",
        f"this sweep was {text}; resuming would mix outputs of both",
        f"the first run's value ({before}), or another --out or --name for a new sweep",
    )


def _chunks_problem(manifest: dict[str, Any]) -> str | None:
    """What is wrong with a manifest's chunk list (each entry: an index and its points)."""
    for entry in manifest["chunks"]:
        index = entry.get("index") if isinstance(entry, dict) else None
        points = entry.get("points") if isinstance(entry, dict) else None
        if (
            not isinstance(index, int)
            or not isinstance(points, list)
            or not all(isinstance(p, int) and not isinstance(p, bool) for p in points)
        ):
            return f"has a chunk entry that is not an index with its points: {entry!r:.80}"
    return None


#: The sweep as a kind of resumable job (:mod:`.runner`).
SWEEP = JobKind(
    name="sweep",
    noun="sweep",
    unit="chunk",
    lock_file=LOCK_FILE,
    written=r"chunk-\d{5}\.parquet|summary\.parquet|statistics\.parquet|paired\.parquet"
    r"|manifest\.json",
    subfolders=("chunks", "timeseries/controller=*"),
    error=SweepFolderError,
    required={"fingerprint": str, "chunks": list},
    option_problem=_option_changed,
    # Written before options were recorded: what the files show.
    legacy_options=lambda folder: {"timeseries": (folder / "timeseries").is_dir()},
    check=_chunks_problem,
)


def _chunk_bytes(plan: SweepPlan, points: Sequence[int], every: int | None) -> int:
    return batch_bytes([plan.scenarios[i] for i in points], every)


def chunk_line(
    plan: SweepPlan,
    chunks: dict[int, list[int]],
    done: set[int],
    budget: int,
    every: int | None = None,
) -> str:
    """The plan that runs: points, runs, chunks (done / to run) and the largest chunk (with
    time series every ``every`` samples, or none)."""
    biggest = max(
        (_chunk_bytes(plan, pts, every) for i, pts in chunks.items() if i not in done), default=0
    )
    state = f", {len(done)} done, {len(chunks) - len(done)} to run" if done else ""
    return (
        f"{plan.n_points} points x controllers = {plan.n_lanes} runs in {len(chunks)} "
        f"chunk(s){state}, largest ~{biggest / 2**20:.0f} MiB (budget {budget / 2**20:.0f} MiB)"
    )


def plan_line(
    plan: SweepPlan,
    max_memory: int,
    max_points: int | None = None,
    executor: str = "local",
    workers: int = 1,
    every: int | None = None,
) -> str:
    """One line for a plan not yet run: points, runs, chunks and the largest chunk's memory
    (with time series every ``every`` samples, or none; on a Dask cluster, whose size is not
    asked for this, as if on one worker)."""
    budget = chunk_budget(max_memory, executor, workers)
    slots = workers if executor == "local" else 1
    chunks = _plan_remaining(plan, {}, set(), budget, max_points, every, slots)
    return chunk_line(plan, chunks, set(), budget, every)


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
    scheduler_timeout: float = DEFAULT_CONNECT_TIMEOUT,
    launch: LaunchSpec | Launcher | None = None,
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
        distributed cluster at ``scheduler`` (address) or ``scheduler_file``, waiting at most
        ``scheduler_timeout`` seconds for it (:mod:`.launch`). Only this process writes files.
    launch : LaunchSpec or Launcher, optional
        Where the chunks run, given whole (the four executor options are then ignored); an
        open launcher is left open.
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
    ScenarioError
        For options out of their ranges
        (:func:`~quadsim.experiments.run_options.run_options_problems`), before anything is
        written.
    SweepFolderError
        If the folder holds a sweep of another fingerprint or a damaged manifest, was started
        with other ``--set`` items, another ``timeseries`` or ``decimation``, or another
        process is running this sweep now.
    LaunchError
        For executor options that cannot be used (a scheduler that does not answer).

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
    if launch is None:
        launch = LaunchSpec(executor, workers, scheduler, scheduler_file, scheduler_timeout)
    if isinstance(launch, LaunchSpec):
        executor, workers = launch.executor, launch.workers
    problems = run_options_problems(
        max_memory=max_memory, max_points=max_points, executor=executor, workers=workers,
        timeseries=timeseries, decimation=decimation,
    )  # fmt: skip
    if problems:
        raise ScenarioError("sweep", problems)
    if not timeseries:
        every = None
    else:
        every = plan.base.output.decimation if decimation is None else decimation
    with open_job(
        SWEEP,
        Path(out) / plan.folder_name(),
        fingerprint=plan.fingerprint(),
        options=_output_options(timeseries, every),
        overrides=plan.overrides,
        launch=launch,
    ) as job:
        where = job.launcher.description  # the launcher opened: its executor and workers
        budget = chunk_budget(max_memory, where["executor"], where["workers"])
        return _run(plan, job, budget, max_points, every, progress, announce, start)


def _new_manifest(plan: SweepPlan, options: dict[str, Any]) -> dict[str, Any]:
    return {
        "name": plan.spec.name,
        "spec": plan.spec.model_dump(mode="json"),
        "definition": plan.definition(),
        "fingerprint": plan.fingerprint(),
        "overrides": [o.record() for o in plan.overrides],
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


#: Chunks per parallel slot of a launcher when ``max_points`` is not given: a sweep that fits
#: the memory budget in one chunk is still split so that every worker has work, and in more
#: chunks than workers so that one slow chunk at the end keeps the others idle only briefly.
CHUNKS_PER_SLOT = 4


def _plan_remaining(
    plan: SweepPlan,
    stored: dict[int, list[int]],
    done: set[int],
    budget: int,
    max_points: int | None,
    every: int | None = None,
    slots: int = 1,
) -> dict[int, list[int]]:
    """The chunks of this call: the done ones, and the points still to run under ``budget``
    with time series every ``every`` samples or none (and, with several ``slots`` and no
    ``max_points``, in at least ``CHUNKS_PER_SLOT`` chunks per slot).

    The plan of the manifest is kept where it is the same, so an unchanged resume writes the
    chunks of an uninterrupted run.
    """
    done_points = {p for i in done for p in stored[i]}
    pending = [p for p in range(plan.n_points) if p not in done_points]
    if max_points is None and slots > 1 and pending:
        max_points = -(-len(pending) // (CHUNKS_PER_SLOT * slots))
    fresh = [
        [pending[k] for k in chunk]
        for chunk in plan_chunks([plan.scenarios[p] for p in pending], budget, max_points, every)
    ]
    unfinished = {i: pts for i, pts in stored.items() if i not in done}
    if sorted(unfinished.values()) == sorted(fresh):
        return dict(stored)
    next_index = max(stored, default=-1) + 1
    chunks = {i: stored[i] for i in sorted(done)}
    chunks.update({next_index + k: pts for k, pts in enumerate(fresh)})
    return chunks


def _run(
    plan: SweepPlan,
    job: Job,
    budget: int,
    max_points: int | None,
    every: int | None,
    progress: SweepProgress | None,
    announce: Callable[[str], None] | None,
    start: float,
) -> SweepResult:
    """Run the sweep in its open job folder (see :func:`run_sweep`)."""
    folder = job.folder
    options = _output_options(every is not None, every)
    manifest = job.stored if job.stored is not None else _new_manifest(plan, options)
    stored = {int(c["index"]): list(c["points"]) for c in manifest["chunks"]}

    frames: dict[int, pd.DataFrame] = {}
    for i, pts in stored.items():
        frame = _completed(folder, i, pts)
        if frame is not None:
            frames[i] = frame
    slots = job.launcher.slots
    chunks = _plan_remaining(plan, stored, set(frames), budget, max_points, every, slots)
    for i in {*stored, *chunks} - set(frames):
        _discard_chunk_files(folder, i)
    manifest["chunks"] = [
        {"index": i, "points": pts, "status": "done" if i in frames else "pending"}
        for i, pts in sorted(chunks.items())
    ]
    manifest["chunking"] = {
        "max_memory_per_chunk": budget,
        "max_points": max_points,
        **job.launcher.description,
    }
    manifest["status"] = "running"
    job.save(manifest)
    entry = {c["index"]: c for c in manifest["chunks"]}
    if announce is not None:
        line = chunk_line(plan, chunks, set(frames), budget, every)
        if job.freed:
            line += f"; removed {job.freed / 2**20:.1f} MiB of temporary files a killed run left"
        announce(line)

    steps_of = [s.n_steps * len(s.controllers) for s in plan.scenarios]
    todo = [i for i in sorted(chunks) if i not in frames]
    reused = len(frames)
    done = {"points": float(sum(len(chunks[i]) for i in frames))}
    done["steps"] = sum(steps_of[p] for i in frames for p in chunks[i])
    if progress is not None:
        progress(done["points"], int(done["steps"]))

    def chunk_progress(i: int) -> Callable[[int, int], None] | None:
        """In-process chunks report within the chunk (``k`` of ``n`` steps)."""
        if progress is None:
            return None
        points0, steps0 = done["points"], done["steps"]
        n_pts, n_steps = len(chunks[i]), sum(steps_of[p] for p in chunks[i])
        return lambda k, n: progress(points0 + n_pts * k / n, int(steps0 + n_steps * k / n))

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
        job.save(manifest)

    jobs = {i: ([plan.scenarios[p] for p in chunks[i]], every) for i in todo}
    for i, result in job.results(run_chunk, jobs, chunk_progress):
        finish(i, result)
        done["points"] += len(chunks[i])
        done["steps"] += sum(steps_of[p] for p in chunks[i])
        if progress is not None:
            progress(done["points"], int(done["steps"]))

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
    job.save(manifest)
    return SweepResult(
        folder,
        summary,
        manifest,
        wall,
        len(todo),
        reused,
        vehicle_steps=int(done["steps"]),
        extra={"statistics": statistics, "temp_bytes_removed": job.freed},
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


def sweep(
    source: str | Path | Scenario,
    params: dict[str, Any] | None = None,
    *,
    out: str | Path = "results",
    overrides: Sequence[str] = (),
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
    overrides : sequence of str
        ``PATH=VALUE`` items (``--set``) applied to the base scenario before expansion.
    mode, samples, seed, lhs, name
        Override the file's sweep settings when given.
    **options
        Passed to :func:`run_sweep` (``max_memory``, ``executor``, ``timeseries``, ...).

    Examples
    --------
    >>> result = quadsim.sweep("scenarios/hover.yaml", {"beta": "linspace(0.1,0.9,9)"})
    ... # doctest: +SKIP
    """
    spec, base, applied = build_spec(
        source, params, overrides=overrides, mode=mode, samples=samples, seed=seed, lhs=lhs,
        name=name,
    )  # fmt: skip
    return run_sweep(expand(spec, base, applied), out, **options)


def build_spec(
    source: str | Path | Scenario,
    params: dict[str, Any] | None = None,
    *,
    overrides: Sequence[str] = (),
    **fields: Any,
) -> tuple[SweepSpec, Scenario, list[Override]]:
    """The sweep spec and base scenario of ``source``, with the caller's options merged.

    Parameters
    ----------
    source : path or Scenario
        A sweep file, a scenario file (with or without a ``sweep:`` block) or a scenario.
    params : dict, optional
        Parameter name -> values, added to (and overriding) the file's ``params``.
    overrides : sequence of str
        ``PATH=VALUE`` items (``--set``, :mod:`quadsim.schema.overrides`) applied to the base
        scenario in order and validated like the file.
    **fields
        :class:`~quadsim.experiments.sweep.SweepSpec` fields; ``None`` keeps the file's.

    Returns
    -------
    spec, base, applied
        The merged spec, the base scenario with the overrides applied, and what each override
        changed (for :func:`~quadsim.experiments.sweep.expand`).

    Raises
    ------
    ScenarioError
        For an unreadable file, a bad override or a spec field the schema rejects.
    """
    if isinstance(source, Scenario):
        spec, base, where = SweepSpec(name=source.name), source, source.name
    else:
        (spec, base), where = load_sweep(source), str(source)
    base, applied = apply_overrides(base, overrides, source=where)
    update = {k: v for k, v in fields.items() if v is not None}
    update["params"] = {**spec.params, **(params or {})}
    try:
        spec = SweepSpec.model_validate({**spec.model_dump(), **update})
    except ValidationError as exc:
        raise ScenarioError("sweep", problems_from_validation(exc, SweepSpec)) from None
    return spec, base, applied
