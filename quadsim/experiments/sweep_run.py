"""Running a sweep into its folder, resumably: chunks, the manifest, statistics.

See :mod:`quadsim.experiments.sweep` for what a sweep is and the folder it writes. The module
is longer than most (about 600 lines) because the folder's life is one protocol here: the
resume checks, the manifest and the chunk plan read one another; the entry points that build a
sweep from a file and the caller's options (:func:`build_spec`, :func:`sweep`) come last.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from concurrent.futures import as_completed
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
from pydantic import ValidationError

from ..foundation.errors import FieldProblem, ScenarioError
from ..foundation.storage import (
    FolderLock,
    FolderLockedError,
    make_folder,
    remove_abandoned_temps,
    write_json,
    write_parquet,
)
from ..schema import Scenario
from ..schema.loading import problems_from_validation
from ..schema.overrides import Override, apply_overrides, describe, effects
from ..simulation.batch import bytes_per_lane
from ..simulation.provenance import provenance
from .chunks import DEFAULT_MAX_MEMORY, plan_chunks, run_chunk
from .launch import executor_for
from .run_options import chunk_budget, run_options_problems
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
    before = manifest.get("overrides", [])
    if effects(before) != effects(plan.overrides):
        raise SweepFolderError(
            str(folder),
            [
                FieldProblem(
                    "--set",
                    f"this sweep was started with {describe(before)}, now "
                    f"{describe(plan.overrides)}; resuming would mix results of both",
                    f"the first run's ({describe(before)}), or another --out or --name for a "
                    "new sweep",
                )
            ],
        )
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


def _chunk_bytes(plan: SweepPlan, points: Sequence[int]) -> int:
    return sum(
        bytes_per_lane(plan.scenarios[i], c.type)
        for i in points
        for c in plan.scenarios[i].controllers
    )


def chunk_line(plan: SweepPlan, chunks: dict[int, list[int]], done: set[int], budget: int) -> str:
    """The plan that runs: points, runs, chunks (done / to run) and the largest chunk."""
    biggest = max(
        (_chunk_bytes(plan, pts) for i, pts in chunks.items() if i not in done), default=0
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
) -> str:
    """One line for a plan not yet run: points, runs, chunks and the largest chunk's memory."""
    budget = chunk_budget(max_memory, executor, workers)
    chunks = dict(enumerate(plan_chunks(plan.scenarios, budget, max_points)))
    return chunk_line(plan, chunks, set(), budget)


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
    ScenarioError
        For options out of their ranges
        (:func:`~quadsim.experiments.run_options.run_options_problems`), before anything is
        written.
    SweepFolderError
        If the folder holds a sweep of another fingerprint, was started with other ``--set``
        items, another ``timeseries`` or ``decimation``, or another process is running this
        sweep now.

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
    problems = run_options_problems(
        max_memory=max_memory, max_points=max_points, executor=executor, workers=workers,
        timeseries=timeseries, decimation=decimation,
    )  # fmt: skip
    if problems:
        raise ScenarioError("sweep", problems)
    budget = chunk_budget(max_memory, executor, workers)
    if not timeseries:
        every = None
    else:
        every = plan.base.output.decimation if decimation is None else decimation
    options = _output_options(timeseries, every)
    folder = make_folder(Path(out) / plan.folder_name())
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
        for chunk in plan_chunks([plan.scenarios[p] for p in pending], budget, max_points)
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
        line = chunk_line(plan, chunks, set(frames), budget)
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
        pool, owned, client = executor_for(executor, workers, scheduler, scheduler_file)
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
