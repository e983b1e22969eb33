"""``quadsim tune``: gain tuning, and tuning studies (files with a ``study:`` block)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer
from rich.progress import (
    TextColumn,
)
from rich.table import Table

from ..experiments.launch import DEFAULT_CONNECT_TIMEOUT
from ..foundation.errors import InputError, ScenarioError
from ..foundation.extras import require_extra
from ..foundation.ranges import Range
from .app import (
    ExecutorOption,
    SchedulerFileOption,
    SchedulerOption,
    SchedulerTimeoutOption,
    SetOption,
    WorkersOption,
    app,
    check_out,
    console,
    err_console,
    fail,
    field_choice,
    field_number,
    launch_spec,
    memory_size,
    number_in,
    parse_param_option,
    progress_bar,
)
from .render import format_value

__all__ = ["tune"]


def _chunk_sims() -> Range:
    from ..experiments.run_options import CHUNK_SIMS

    return CHUNK_SIMS


def _tune_spec() -> type:
    from ..experiments.tuning.spec import TuneSpec

    return TuneSpec


def _robustness_spec() -> type:
    from ..experiments.tuning.spec import RobustnessSpec

    return RobustnessSpec


@app.command()
def tune(
    source: Annotated[
        Path, typer.Argument(help="Scenario file, or tuning file (with a tune: block).")
    ],
    controller: Annotated[
        str | None,
        typer.Option(help="Controller to tune: its name in the scenario, or a preset name."),
    ] = None,
    param: Annotated[
        list[str] | None,
        typer.Option(
            "--param", "-p", help="NAME=BOUNDS, e.g. kp.z=log(10,1000), beta=linear(0.1,0.95)."
        ),
    ] = None,
    objective: Annotated[
        str | None, typer.Option(help="To minimise, e.g. 'mean(z_itae) + mean(z_ise)'.")
    ] = None,
    constraint: Annotated[
        list[str] | None,
        typer.Option("--constraint", "-c", help="e.g. 'count(diverged) == 0'."),
    ] = None,
    robust: Annotated[
        list[str] | None,
        typer.Option(
            "--robust", "-r", help="Robustness set member parameter, e.g. mass=1.5,2,3,4,5."
        ),
    ] = None,
    robust_samples: Annotated[
        int | None,
        typer.Option(
            parser=field_number(_robustness_spec, "samples"),
            help="Draws of the robustness set's distributions.",
        ),
    ] = None,
    robust_seed: Annotated[
        int | None,
        typer.Option(parser=field_number(_robustness_spec, "seed"), help="Seed of those draws."),
    ] = None,
    robust_mode: Annotated[
        str | None,
        typer.Option(parser=field_choice(_robustness_spec, "mode"), help="grid or zip."),
    ] = None,
    optimizer: Annotated[
        str | None,
        typer.Option(
            parser=field_choice(_tune_spec, "optimizer"),
            help="de (differential evolution) or cma (CMA-ES, cma extra).",
        ),
    ] = None,
    population: Annotated[
        int | None,
        typer.Option(
            parser=field_number(_tune_spec, "population"), help="Candidates per generation."
        ),
    ] = None,
    budget: Annotated[
        int | None,
        typer.Option(
            parser=field_number(_tune_spec, "budget"),
            help="Simulations (candidates x members) at most.",
        ),
    ] = None,
    seed: Annotated[
        int | None,
        typer.Option(parser=field_number(_tune_spec, "seed"), help="Seed of the optimiser."),
    ] = None,
    tol: Annotated[
        float | None,
        typer.Option(
            parser=field_number(_tune_spec, "tol"),
            help="DE convergence tolerance (0: whole budget).",
        ),
    ] = None,
    name: Annotated[str | None, typer.Option(help="Tuning name (output folder).")] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("results"),
    max_memory: Annotated[
        int,
        typer.Option(
            parser=memory_size,
            metavar="SIZE",
            help="Memory budget of one simulated batch, e.g. 2GiB, 512MiB.",
        ),
    ] = "2GiB",  # type: ignore[assignment]  # the parser reads it into bytes
    chunk_sims: Annotated[
        int | None,
        typer.Option(
            parser=number_in(_chunk_sims),
            help="At most this many simulations per chunk: a generation on several workers.",
        ),
    ] = None,
    executor: ExecutorOption = "local",
    workers: WorkersOption = 1,
    scheduler: SchedulerOption = None,
    scheduler_file: SchedulerFileOption = None,
    scheduler_timeout: SchedulerTimeoutOption = DEFAULT_CONNECT_TIMEOUT,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    overrides: SetOption = None,
) -> None:
    """Tune a controller's gains over a robustness set (batched DE), resumably.

    A file with a study: block tunes several controllers alike and compares them on held-out
    members (scenarios/studies/tuned_comparison.yaml).
    """
    from ..experiments.study import build_study
    from ..experiments.tuning import build_spec, build_tune, run_tune
    from ..experiments.tuning.evaluate import generation_chunks

    check_out(out)
    if executor == "dask":
        require_extra("distributed", "quadsim tune --executor dask")
    launch = launch_spec(executor, workers, scheduler, scheduler_file, scheduler_timeout)
    try:
        fields = {
            "controller": controller,
            "params": dict(parse_param_option(p) for p in param or []) or None,
            "objective": objective,
            "constraints": list(constraint) if constraint else None,
            "robustness": {
                "params": dict(parse_param_option(r) for r in robust or []) or None,
                "samples": robust_samples,
                "seed": robust_seed,
                "mode": robust_mode,
            },
            "optimizer": optimizer,
            "population": population,
            "budget": budget,
            "seed": seed,
            "tol": tol,
            "name": name,
        }
        study = build_study(source, overrides=overrides or [], **fields)
        if study is not None:
            _check_study_outputs(study[0], out)
            _run_study(study, out, max_memory, chunk_sims, launch, quiet)
            return
        spec, base, applied = build_spec(source, overrides=overrides or [], **fields)
        plan = build_tune(spec, base, applied)
    except InputError as exc:  # a scenario or spec, or a missing extra (optimizer: cma)
        fail(exc)
    check_out(out, [plan.folder_name()])
    err_console.print(
        f"{spec.name}: {len(plan.parameters)} parameter(s), population {spec.population} x "
        f"{plan.n_members} member(s) = {plan.sims_per_generation} simulations per generation, "
        f"{plan.generations} generation(s) in a budget of {spec.budget}; "
        f"{generation_chunks(plan, max_memory, chunk_sims)} chunk(s) per generation",
        markup=False,
        highlight=False,
    )
    with progress_bar(
        TextColumn("{task.completed:.0f}/{task.total:.0f} sims"),
        TextColumn("best {task.fields[best]}"),
        quiet=quiet,
    ) as bar:
        task = bar.add_task(spec.name, total=plan.generations * plan.sims_per_generation, best="-")

        def progress(done: int, best: float) -> None:
            bar.update(
                task, completed=done, best=format_value(best) if math.isfinite(best) else "-"
            )

        try:
            result = run_tune(
                plan,
                out,
                max_memory=max_memory,
                max_sims=chunk_sims,
                launch=launch,
                progress=progress,
            )
        except ScenarioError as exc:
            fail(exc)
    view = Table(title=f"{spec.name}: {plan.objective.text}")
    view.add_column("")
    view.add_column("value", justify="right")
    manifest = result.manifest
    view.add_row("evaluations", str(manifest["evaluations"]))
    view.add_row("simulations", f"{manifest['simulations']} ({result.replayed} from the folder)")
    view.add_row("stopped", str(manifest["stopped"]))
    if result.best is None:
        console.print(view)
        console.print(f"[red]no feasible candidate[/]; history: {result.folder}")
        raise typer.Exit(code=1)
    for key, value in result.best["values"].items():
        view.add_row(key, f"{value:.6g}")
    view.add_row("objective", f"{result.best['objective']:.6g}")
    for text, c in result.best["constraints"].items():
        view.add_row(text, f"{c['left']:.4g} (violation {c['violation']:.3g})")
    for text, value in result.best["aggregates"].items():
        view.add_row(text, format_value(value))
    console.print(view)
    console.print(f"best: {result.folder / 'best.yaml'}; results: {result.folder}")


def _check_study_outputs(spec, out: Path) -> None:
    """A study's folder, and one tuning folder per controller inside it, before any work."""
    from ..experiments.tuning.plan import FOLDER_SUFFIX_BYTES

    check_out(out, [spec.name])
    tunings = [f"{spec.name}-{preset}" for preset in spec.controllers]
    check_out(out / spec.name, tunings, FOLDER_SUFFIX_BYTES)


def _run_study(study, out: Path, memory: int, chunk_sims: int | None, launch, quiet: bool) -> None:
    from ..experiments.study import run_study

    spec, base, applied = study
    with progress_bar(
        TextColumn("{task.completed:.0f}/{task.total:.0f} sims"),
        TextColumn("best {task.fields[best]}"),
        quiet=quiet,
    ) as bar:

        def progress(controller, plan):
            task = bar.add_task(
                controller, total=plan.generations * plan.sims_per_generation, best="-"
            )

            def update(done: int, best: float) -> None:
                shown = format_value(best) if math.isfinite(best) else "-"
                bar.update(task, completed=done, best=shown)

            return update

        table = run_study(
            spec,
            base,
            out,
            progress=progress,
            announce=lambda line: err_console.print(line, markup=False, highlight=False),
            overrides=applied,
            max_memory=memory,
            max_sims=chunk_sims,
            launch=launch,
        )
    view = Table(title=f"{spec.name}: preset vs tuned")
    columns = ["controller", "variant", "set", "objective", "altitude_error_m"]
    columns += ["z_overshoot_pct", "u1_chattering", "diverged"]
    for column in columns:
        view.add_column(column, justify="left" if column in columns[:3] else "right")
    for row in table.to_dict("records"):
        view.add_row(*(format_value(row[c]) for c in columns))
    console.print(view)
    console.print(f"results: {out / spec.name} (comparison.md, comparison.parquet)")
