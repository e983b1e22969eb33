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


if __name__ == "__main__":  # pragma: no cover
    app()
