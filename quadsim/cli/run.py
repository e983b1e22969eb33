"""``quadsim run`` and ``quadsim validate``: one scenario."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
import yaml
from rich.progress import (
    TextColumn,
)

from ..foundation.errors import ControllerError, ScenarioError
from .app import (
    FAIL_ON_DIVERGENCE,
    SetOption,
    app,
    check_out,
    console,
    fail,
    load_with_overrides,
    progress_bar,
)
from .render import metrics_table, report_divergence

__all__ = ["run", "validate"]


@app.command()
def run(
    scenario: Annotated[Path, typer.Argument(help="Scenario YAML file.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("results"),
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    fail_on_divergence: Annotated[bool, FAIL_ON_DIVERGENCE] = False,
    overrides: SetOption = None,
) -> None:
    """Simulate every controller of SCENARIO and write Parquet results to OUT."""
    from ..results.folders import run_folder_name, write_run
    from ..simulation.batch import simulate

    spec, applied = load_with_overrides(scenario, overrides)
    check_out(out, [run_folder_name(spec)])
    with progress_bar(TextColumn("{task.percentage:>5.1f}%"), quiet=quiet) as bar:
        task = bar.add_task(f"{spec.name}", total=spec.n_steps)
        try:
            result = simulate(spec, progress=lambda k, n: bar.update(task, completed=k))
        except ControllerError as exc:  # a controller's law breaks the contract
            fail(exc)
        except ScenarioError as exc:  # a combination only the simulation can judge
            fail(ScenarioError(str(scenario), exc.problems))
    folder = write_run(result, out, overrides=[o.record() for o in applied])
    console.print(
        metrics_table(
            result.summary_columns, f"{spec.name}  ({result.wall_time:.2f} s, {result.backend})"
        )
    )
    console.print(f"results: {folder}")
    report_divergence(
        result.summary_columns,
        lambda row: f"{spec.name} / {row['controller']}",
        fail_on_divergence,
    )


@app.command()
def validate(
    scenario: Annotated[Path, typer.Argument(help="Scenario YAML file.")],
    overrides: SetOption = None,
) -> None:
    """Check SCENARIO and print it fully resolved (presets expanded, defaults filled)."""
    spec, _ = load_with_overrides(scenario, overrides)
    # Plain text: rich's highlighter takes time quadratic in the length of one long token (a
    # 100 kB description took 90 s), and wrapping would break the YAML.
    resolved = yaml.safe_dump(spec.resolved(), sort_keys=False)
    console.print(resolved, markup=False, highlight=False, soft_wrap=True, end="")
    console.print(f"# valid: {spec.n_steps} steps, fingerprint {spec.fingerprint()}")
