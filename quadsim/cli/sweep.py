"""``quadsim sweep``: a parameter study, resumably."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal, TypedDict, cast

import typer
from rich.progress import (
    TextColumn,
)
from rich.table import Table

from ..experiments.launch import DEFAULT_CONNECT_TIMEOUT
from ..foundation.errors import ScenarioError
from ..foundation.extras import require_extra
from ..foundation.ranges import Range
from ..simulation.columns import SWEEP_METRICS
from .app import (
    FAIL_ON_DIVERGENCE,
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
from .render import format_value, headline, print_statistics, report_divergence

__all__ = ["sweep"]


class _RunOptions(TypedDict):
    """The keyword arguments the sweep command gives both run_options_problems and run_sweep."""

    max_memory: int
    max_points: int | None
    executor: Literal["local", "dask"]
    workers: int
    timeseries: bool
    decimation: int | None


def _sweep_spec() -> type:
    from ..experiments.sweep import SweepSpec

    return SweepSpec


def _decimation() -> Range:
    from ..experiments.run_options import decimation_range

    return decimation_range()


def _chunk_points() -> Range:
    from ..experiments.run_options import CHUNK_POINTS

    return CHUNK_POINTS


@app.command()
def sweep(
    source: Annotated[
        Path, typer.Argument(help="Sweep file, or scenario file (with or without a sweep: block).")
    ],
    param: Annotated[
        list[str] | None,
        typer.Option(
            "--param",
            "-p",
            help="NAME=VALUES, e.g. beta=linspace(0.1,0.9,9), mass=2,3,4, mass=uniform(1,6).",
        ),
    ] = None,
    mode: Annotated[
        str | None,
        typer.Option(
            parser=field_choice(_sweep_spec, "mode"), help="grid (cartesian, default) or zip."
        ),
    ] = None,
    samples: Annotated[
        int | None,
        typer.Option(
            parser=field_number(_sweep_spec, "samples"), help="Monte Carlo draws of distributions."
        ),
    ] = None,
    seed: Annotated[
        int | None,
        typer.Option(parser=field_number(_sweep_spec, "seed"), help="Seed of the draws."),
    ] = None,
    lhs: Annotated[bool, typer.Option("--lhs", help="Latin hypercube draws.")] = False,
    replicates: Annotated[
        int | None,
        typer.Option(
            parser=field_number(_sweep_spec, "replicates"),
            help="Seeds per point (s0..s0+N-1): every point sees the same N winds.",
        ),
    ] = None,
    sample_seeds: Annotated[
        bool, typer.Option("--sample-seeds", help="Monte Carlo: draw i flies seed s0 + i.")
    ] = False,
    paired: Annotated[
        list[str] | None,
        typer.Option(
            "--paired", help="Paired comparison A-B, e.g. fosmc-fbl (default: each vs the first)."
        ),
    ] = None,
    name: Annotated[str | None, typer.Option(help="Sweep name (output folder).")] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("results"),
    max_memory: Annotated[
        int,
        typer.Option(
            parser=memory_size,
            metavar="SIZE",
            help="Memory budget of the chunks in flight, e.g. 2GiB, 512MiB.",
        ),
    ] = "2GiB",  # type: ignore[assignment]  # the parser reads it into bytes
    chunk_points: Annotated[
        int | None,
        typer.Option(parser=number_in(_chunk_points), help="At most this many points per chunk."),
    ] = None,
    executor: ExecutorOption = "local",
    workers: WorkersOption = 1,
    scheduler: SchedulerOption = None,
    scheduler_file: SchedulerFileOption = None,
    scheduler_timeout: SchedulerTimeoutOption = DEFAULT_CONNECT_TIMEOUT,
    timeseries: Annotated[
        bool, typer.Option("--timeseries", help="Also write decimated time series.")
    ] = False,
    decimation: Annotated[
        int | None,
        typer.Option(
            parser=number_in(_decimation),
            help="Time-series decimation, with --timeseries (default: the scenario's "
            "output.decimation, and the same range).",
        ),
    ] = None,
    dry_run: Annotated[
        bool, typer.Option("--dry-run", help="Print the expanded points; write nothing.")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    fail_on_divergence: Annotated[bool, FAIL_ON_DIVERGENCE] = False,
    overrides: SetOption = None,
) -> None:
    """Run SOURCE over a grid, zip or random sample of parameter values, resumably."""
    import pandas as pd
    from rich.progress import ProgressColumn
    from rich.text import Text

    from ..experiments.run_options import run_options_problems
    from ..experiments.sweep import expand
    from ..experiments.sweep_run import build_spec, plan_line, run_sweep

    check_out(out)
    run_options: _RunOptions = {
        "max_memory": max_memory,
        "max_points": chunk_points,
        # str for typer (a Literal would change the option's help); the parser admits these only
        "executor": cast(Literal["local", "dask"], executor),
        "workers": workers,
        "timeseries": timeseries,
        "decimation": decimation,
    }
    try:
        problems = run_options_problems(**run_options)
        if problems:
            raise ScenarioError("sweep", problems)
        params = dict(parse_param_option(p) for p in param or [])
        spec, base, applied = build_spec(
            source,
            params,
            overrides=overrides or [],
            mode=mode,
            samples=samples,
            seed=seed,
            lhs=lhs or None,
            name=name,
            replicates=replicates,
            sample_seeds=sample_seeds or None,
            paired=paired or None,
        )
        plan = expand(spec, base, applied)
    except ScenarioError as exc:
        fail(exc)
    if executor == "dask":
        require_extra("distributed", "quadsim sweep --executor dask")
    check_out(out, [plan.folder_name()])
    if dry_run:
        every = (decimation or plan.base.output.decimation) if timeseries else None
        line = plan_line(plan, max_memory, chunk_points, executor, workers, every)
        table = Table(title=f"{spec.name}: {plan.n_points} points")
        for column in plan.points.columns:
            table.add_column(column, justify="right")
        shown = plan.points
        if plan.n_points > 40:  # first and last 20 points
            shown = pd.concat([plan.points.head(20), plan.points.tail(20)])
        for row in shown.itertuples(index=False):
            table.add_row(*(format_value(v) for v in row))
        console.print(table)
        console.print(line)
        console.print(f"folder: {out / plan.folder_name()} (dry run: nothing written)")
        return
    launch = launch_spec(executor, workers, scheduler, scheduler_file, scheduler_timeout)

    class StepsPerSecond(ProgressColumn):
        def render(self, task) -> Text:
            elapsed = task.elapsed or 0.0
            steps = task.fields.get("steps", 0) - (task.fields.get("steps0") or 0)
            rate = steps / elapsed if elapsed > 0 else 0.0
            return Text(f"{rate:,.0f} vehicle-steps/s")

    with progress_bar(
        TextColumn("{task.completed:.0f}/{task.total:.0f} points"), StepsPerSecond(), quiet=quiet
    ) as bar:
        task = bar.add_task(spec.name, total=plan.n_points, steps=0, steps0=None)

        def progress(points: float, steps: int) -> None:
            fields = bar.tasks[task].fields
            if fields.get("steps0") is None:  # resumed work is not part of the rate
                bar.update(task, steps0=steps)
            bar.update(task, completed=points, steps=steps)

        try:
            result = run_sweep(
                plan,
                out,
                **run_options,
                launch=launch,
                progress=progress,
                # the plan that runs, which on resume is the manifest's done chunks + the rest
                announce=lambda text: err_console.print(text, markup=False, highlight=False),
            )
        except ScenarioError as exc:
            fail(exc)
    metrics = [m for m in SWEEP_METRICS if m in result.summary]
    # One table per controller keeps the columns readable: the parameters, then the metrics.
    for controller, rows in headline(result.summary, metrics).groupby("controller", sort=False):
        view = Table(title=f"{spec.name} / {controller}: {plan.n_points} points")
        for column in rows.columns.drop("controller"):
            view.add_column(column.removeprefix("param_"), justify="right")
        for row in rows.drop(columns="controller").itertuples(index=False):
            view.add_row(*(format_value(v) for v in row))
        console.print(view)
    statistics = result.extra.get("statistics")
    if statistics is not None:
        print_statistics(spec.name, statistics, metrics)
    diverged = int(result.summary["diverged"].sum())
    console.print(
        f"{result.chunks_run} chunk(s) run, {result.chunks_reused} reused; "
        f"{diverged} diverged run(s); results: {result.folder}"
    )
    param_columns = [c for c in result.summary.columns if c.startswith("param_")]

    def label(row: dict) -> str:
        values = ", ".join(
            f"{c.removeprefix('param_')}={format_value(row[c])}" for c in param_columns
        )
        return f"point {row['point']} ({values}) / {row['controller']}"

    report_divergence(result.summary, label, fail_on_divergence)
