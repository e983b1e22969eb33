"""The ``quadsim`` typer app and what every command shares: consoles, progress bars, the
exit-2 path for input errors, reading a scenario with its ``--set`` overrides, and the parsers
that check an option's value against the library's range for it.

An option's parser runs while typer reads the command line, before the command does anything,
so a bad value ends the command with typer's usage error (exit 2) naming the option, the value
and what is allowed. The ranges are the library's (a schema field's bounds or a table next to
the code that uses the value, :mod:`quadsim.foundation.ranges`), read when the option is given,
so that the command line's start-up imports no schema and nothing heavy.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from typer.core import TyperGroup

from .. import __version__
from ..foundation.errors import FieldProblem, InputError, ScenarioError
from ..foundation.ranges import Choices, Range

if TYPE_CHECKING:  # imported when a command needs it (start-up stays light)
    from ..experiments.launch import LaunchSpec

__all__ = [
    "FAIL_ON_DIVERGENCE",
    "SetOption",
    "app",
    "choice_of",
    "console",
    "err_console",
    "field_choice",
    "field_number",
    "main",
    "memory_size",
    "number_in",
    "parse_with",
    "progress_bar",
]


class _Commands(TyperGroup):
    """The command group: an :class:`InputError` that leaves any command is exit 2 with its
    message (a path quadsim cannot write, a missing extra, a table without its columns),
    wherever in the command it was raised."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except InputError as exc:
            fail(exc)


app = typer.Typer(
    cls=_Commands,
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="quadsim: batch experiments for quadrotor control (FOSMC, FBL and baselines).",
)


class _Console(Console):
    """A rich console that leaves a closed pipe to the entry point (:mod:`quadsim.__main__`).

    rich's own handling exits 1, like a failed command; quadsim ends quietly with the status
    of a command stopped by SIGPIPE (141) instead.
    """

    def on_broken_pipe(self) -> None:
        self.quiet = True
        raise BrokenPipeError("the reader of quadsim's output has gone")


console = _Console()


err_console = _Console(stderr=True, soft_wrap=True)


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


def check_out(out: Path, names: Sequence[str] = (), suffix: int = 0) -> None:
    """Refuse an unusable ``--out`` before any work (not after simulating): see
    :func:`quadsim.foundation.storage.check_output_folder` (``names``: the folders the command
    creates in it; ``suffix``: bytes still appended to each)."""
    from ..foundation.storage import check_output_folder

    try:
        check_output_folder(out, "--out", names, suffix)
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


#: ``--set`` of every command that reads a scenario.
SetOption = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        "-s",
        help="PATH=VALUE override of the (base) scenario in the sweep target grammar, e.g. "
        "plant.mass=3.5, controllers.fosmc.beta=0.7, beta.z=0.6 (repeatable; validated like "
        "the file).",
    ),
]


def parse_with(read: Callable[[Any], Any]) -> Callable[[Any], Any]:
    """Parser of an option read by the library's ``read``: its ValueError becomes typer's
    usage error (exit 2, no traceback), so its message should say the value and what is
    allowed."""

    def parse(value: Any) -> Any:
        try:
            return read(value)
        except ValueError as exc:
            raise typer.BadParameter(str(exc)) from None

    return parse


def number_in(limits: Callable[[], Range]) -> Callable[[Any], int | float]:
    """Parser of a number option within ``limits()`` (read when the option is parsed)."""
    return parse_with(lambda value: limits().parse(value))


def choice_of(choices: Callable[[], Choices]) -> Callable[[Any], str]:
    """Parser of an option with one of ``choices()`` (read when the option is parsed)."""
    return parse_with(lambda value: choices().parse(value))


def field_number(model: Callable[[], type], name: str) -> Callable[[Any], int | float]:
    """Parser of a number option within the bounds of field ``name`` of ``model()``."""
    return number_in(lambda: Range.of_field(model(), name))


def field_choice(model: Callable[[], type], name: str) -> Callable[[Any], str]:
    """Parser of an option with one of the ``Literal`` values of field ``name`` of ``model()``."""
    return choice_of(lambda: Choices.of_field(model(), name))


def _memory(value: Any) -> int:
    from ..experiments.run_options import parse_memory

    return parse_memory(value)


#: Parser of ``--max-memory``: a size within
#: :data:`~quadsim.experiments.run_options.MEMORY`.
memory_size = parse_with(_memory)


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


# -- where chunks run: the executor options of sweep and tune -----------------------------------


def _executors() -> Choices:
    from ..experiments.run_options import EXECUTORS

    return EXECUTORS


def _workers() -> Range:
    from ..experiments.run_options import WORKERS

    return WORKERS


def _scheduler_timeout() -> Range:
    from ..experiments.run_options import SCHEDULER_TIMEOUT

    return SCHEDULER_TIMEOUT


ExecutorOption = Annotated[
    str,
    typer.Option(
        parser=choice_of(_executors),
        help="local (this process, or --workers processes) or dask.",
    ),
]
WorkersOption = Annotated[
    int,
    typer.Option(parser=number_in(_workers), help="Local worker processes (1: in-process)."),
]
SchedulerOption = Annotated[
    str | None, typer.Option(help="Dask scheduler address, e.g. tcp://127.0.0.1:8786.")
]
SchedulerFileOption = Annotated[
    str | None, typer.Option(help="Dask scheduler file (dask scheduler --scheduler-file).")
]
SchedulerTimeoutOption = Annotated[
    float,
    typer.Option(
        parser=number_in(_scheduler_timeout),
        metavar="SECONDS",
        help="Seconds to wait for the Dask scheduler and its first worker.",
    ),
]


def launch_spec(
    executor: str,
    workers: int,
    scheduler: str | None,
    scheduler_file: str | None,
    timeout: float,
) -> LaunchSpec:
    """The checked :class:`~quadsim.experiments.launch.LaunchSpec` of the executor options."""
    from ..experiments.launch import LaunchError, LaunchSpec

    # executor: a str (ExecutorOption), one of EXECUTORS by its parser; LaunchSpec checks it too
    spec = LaunchSpec(executor, workers, scheduler, scheduler_file, timeout)  # type: ignore[arg-type]
    problems = spec.problems()
    if problems:
        fail(LaunchError("executor", problems))
    return spec
