"""Command-line interface: a thin typer layer over the library API of :mod:`quadsim`."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer
import yaml
from rich.console import Console
from rich.progress import (
    BarColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Table

from . import __version__
from .errors import ScenarioError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="quadsim: batch experiments for quadrotor control (FOSMC, FBL and baselines).",
)
console = Console()
err_console = Console(stderr=True, soft_wrap=True)

#: Metrics shown side by side after a run (all are in summary.parquet).
HEADLINE_METRICS = (
    "z_ss_error_abs",
    "z_ss_error_pct",
    "x_ss_error_abs",
    "y_ss_error_abs",
    "x_rmse",
    "y_rmse",
    "z_rmse",
    "x_overshoot_pct",
    "y_overshoot_pct",
    "z_overshoot_pct",
    "z_settling_time",
    "u1_effort",
    "u1_chattering",
    "u_phi_chattering",
    "u_theta_chattering",
    "u_psi_chattering",
    "max_tilt_deg",
    "diverged",
)


def _version(value: bool) -> None:
    if value:
        console.print(f"quadsim {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print version.")
    ] = False,
) -> None:
    """quadsim command line."""


def _fail(exc: ScenarioError) -> None:
    err_console.print(exc.format(), markup=False, highlight=False)
    raise typer.Exit(code=2)


def _load(path: Path):
    from .schema import load_scenario

    try:
        return load_scenario(path)
    except ScenarioError as exc:
        _fail(exc)


def _format(value) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        return f"{value:.4g}"
    return str(value)


def metrics_table(summary, title: str) -> Table:
    """Headline metrics, one column per controller (and run)."""
    table = Table(title=title)
    table.add_column("metric")
    labels = (
        summary["controller"].tolist()
        if summary["run_id"].nunique() == 1
        else (summary["controller"] + "@" + summary["run_id"]).tolist()
    )
    for label in labels:
        table.add_column(label, justify="right")
    for metric in HEADLINE_METRICS:
        if metric in summary:
            table.add_row(metric, *(_format(v) for v in summary[metric].tolist()))
    return table


@app.command()
def run(
    scenario: Annotated[Path, typer.Argument(help="Scenario YAML file.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("results"),
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Simulate every controller of SCENARIO and write Parquet results to OUT."""
    from .io import write_run
    from .simulation import simulate

    spec = _load(scenario)
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>5.1f}%"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console,
        disable=quiet,
        transient=True,
    ) as bar:
        task = bar.add_task(f"{spec.name}", total=spec.n_steps)
        result = simulate(spec, progress=lambda k, n: bar.update(task, completed=k))
    folder = write_run(result, out)
    console.print(metrics_table(result.summary, f"{spec.name}  ({result.wall_time:.2f} s)"))
    console.print(f"results: {folder}")


@app.command()
def validate(scenario: Annotated[Path, typer.Argument(help="Scenario YAML file.")]) -> None:
    """Check SCENARIO and print it fully resolved (presets expanded, defaults filled)."""
    spec = _load(scenario)
    console.print(yaml.safe_dump(spec.resolved(), sort_keys=False), markup=False, end="")
    console.print(f"# valid: {spec.n_steps} steps, fingerprint {spec.fingerprint()}")


# -- sweep ------------------------------------------------------------------------------------

#: Metrics of the final sweep table (all metric columns are in summary.parquet).
SWEEP_METRICS = ("z_ss_error_abs", "x_rmse", "z_settling_time", "u1_chattering")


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
    mode: Annotated[str | None, typer.Option(help="grid (cartesian, default) or zip.")] = None,
    samples: Annotated[int | None, typer.Option(help="Monte Carlo draws of distributions.")] = None,
    seed: Annotated[int | None, typer.Option(help="Seed of the draws.")] = None,
    lhs: Annotated[bool, typer.Option("--lhs", help="Latin hypercube draws.")] = False,
    name: Annotated[str | None, typer.Option(help="Sweep name (output folder).")] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("results"),
    max_memory: Annotated[
        str, typer.Option(help="Memory budget of the chunks in flight, e.g. 2GiB.")
    ] = "2GiB",
    chunk_points: Annotated[
        int | None, typer.Option(help="At most this many points per chunk.")
    ] = None,
    executor: Annotated[str, typer.Option(help="local or dask.")] = "local",
    workers: Annotated[int, typer.Option(help="Local worker processes (1: in-process).")] = 1,
    scheduler: Annotated[str | None, typer.Option(help="Dask scheduler address.")] = None,
    scheduler_file: Annotated[str | None, typer.Option(help="Dask scheduler file.")] = None,
    timeseries: Annotated[
        bool, typer.Option("--timeseries", help="Also write decimated time series.")
    ] = False,
    decimation: Annotated[
        int | None, typer.Option(help="Time-series decimation (default: the scenario's).")
    ] = None,
    dry_run: Annotated[
        bool, typer.Option("--dry-run", help="Print the expanded points; write nothing.")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Run SOURCE over a grid, zip or random sample of parameter values, resumably."""
    import pandas as pd
    from rich.progress import ProgressColumn
    from rich.text import Text

    from .sweep import (
        build_spec,
        chunk_plan_summary,
        expand,
        headline,
        parse_memory,
        parse_param_option,
        run_sweep,
    )

    try:
        params = dict(parse_param_option(p) for p in param or [])
        spec, base = build_spec(
            source, params, mode=mode, samples=samples, seed=seed, lhs=lhs or None, name=name
        )
        plan = expand(spec, base)
        budget = parse_memory(max_memory)
    except ScenarioError as exc:
        _fail(exc)
    except ValueError as exc:
        err_console.print(f"error: {exc}", markup=False)
        raise typer.Exit(code=2) from None
    if executor not in ("local", "dask"):
        err_console.print(f"error: unknown --executor {executor!r}; choose local or dask")
        raise typer.Exit(code=2)
    line = chunk_plan_summary(plan, budget // max(1, workers), chunk_points)
    if dry_run:
        table = Table(title=f"{spec.name}: {plan.n_points} points")
        for column in plan.points.columns:
            table.add_column(column, justify="right")
        shown = plan.points
        if plan.n_points > 40:  # first and last 20 points
            shown = pd.concat([plan.points.head(20), plan.points.tail(20)])
        for row in shown.itertuples(index=False):
            table.add_row(*(_format(v) for v in row))
        console.print(table)
        console.print(line)
        console.print(f"folder: {out / plan.folder_name()} (dry run: nothing written)")
        return

    class StepsPerSecond(ProgressColumn):
        def render(self, task) -> Text:
            elapsed = task.elapsed or 0.0
            steps = task.fields.get("steps", 0) - (task.fields.get("steps0") or 0)
            rate = steps / elapsed if elapsed > 0 else 0.0
            return Text(f"{rate:,.0f} vehicle-steps/s")

    err_console.print(line)
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:.0f}/{task.total:.0f} points"),
        StepsPerSecond(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console,
        disable=quiet,
        transient=True,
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
                max_memory=budget,
                max_points=chunk_points,
                executor=executor,  # type: ignore[arg-type]
                workers=workers,
                scheduler=scheduler,
                scheduler_file=scheduler_file,
                timeseries=timeseries,
                decimation=decimation,
                progress=progress,
            )
        except ScenarioError as exc:
            _fail(exc)
    metrics = [m for m in SWEEP_METRICS if m in result.summary]
    table = headline(result.summary, metrics)
    view = Table(title=f"{spec.name}: {plan.n_points} points, {result.wall_time:.1f} s")
    for column in table.columns:
        view.add_column(column.removeprefix("param_"), justify="right")
    for row in table.itertuples(index=False):
        view.add_row(*(_format(v) for v in row))
    console.print(view)
    diverged = int(result.summary["diverged"].sum())
    console.print(
        f"{result.chunks_run} chunk(s) run, {result.chunks_reused} reused; "
        f"{diverged} diverged run(s); results: {result.folder}"
    )


if __name__ == "__main__":  # pragma: no cover
    app()
