"""The ``quadsim`` typer app and what every command shares: consoles, progress bars, the
exit-2 path for input errors, and reading a scenario with its ``--set`` overrides.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from .. import __version__
from ..foundation.errors import FieldProblem, InputError, ScenarioError

__all__ = [
    "FAIL_ON_DIVERGENCE",
    "SetOption",
    "app",
    "console",
    "err_console",
    "main",
    "progress_bar",
]


app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="quadsim: batch experiments for quadrotor control (FOSMC, FBL and baselines).",
)


console = Console()


err_console = Console(stderr=True, soft_wrap=True)


def progress_bar(*columns, quiet: bool) -> Progress:
    """A transient progress bar on stderr: name, bar, ``columns``, elapsed and remaining time."""
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        *columns,
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console,
        disable=quiet,
        transient=True,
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


def fail(exc: InputError) -> None:
    err_console.print(exc.format(), markup=False, highlight=False)
    raise typer.Exit(code=2)


def check_out(out: Path) -> None:
    """Refuse an unusable output folder before any work (not after simulating)."""
    from ..foundation.storage import check_output_folder

    try:
        check_output_folder(out)
    except InputError as exc:
        fail(exc)


def load_scenario_file(path: Path):
    from ..schema import load_scenario

    try:
        return load_scenario(path)
    except ScenarioError as exc:
        fail(exc)


FAIL_ON_DIVERGENCE = typer.Option(
    "--fail-on-divergence", help="Exit 1 if any run diverged (results are written first)."
)


#: ``--set`` of run and validate.
SetOption = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        "-s",
        help="PATH=VALUE override in the sweep target grammar, e.g. plant.mass=3.5, "
        "controllers.fosmc.beta=0.7, beta.z=0.6 (repeatable; validated like the file).",
    ),
]


def load_with_overrides(path: Path, overrides: list[str] | None):
    """Load a scenario and apply ``--set`` overrides: (scenario, what was applied)."""
    from ..schema.overrides import apply_overrides

    spec = load_scenario_file(path)
    try:
        return apply_overrides(spec, overrides or [], source=str(path))
    except ScenarioError as exc:
        fail(exc)


def parse_param_option(text: str) -> tuple[str, str]:
    """``NAME=VALUES`` from the command line -> (name, values text)."""
    name, sep, values = text.partition("=")
    if not sep or not name.strip() or not values.strip():
        raise ScenarioError(
            "sweep", [FieldProblem(f"--param {text}", "expected NAME=VALUES, e.g. beta=0.3,0.5")]
        )
    return name.strip(), values.strip()
