"""``quadsim compare``, ``plot`` and ``report``: commands over results folders."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..foundation.errors import InputError
from .app import app, check_out, console, err_console, fail
from .render import print_comparison

__all__ = ["compare", "plot", "report"]


@app.command()
def compare(
    results: Annotated[Path, typer.Argument(help="Results folder, or a folder holding several.")],
    baseline: Annotated[
        Path | None, typer.Option("--baseline", "-b", help="Baseline JSON (values, rules).")
    ] = None,
    rule: Annotated[
        list[str] | None,
        typer.Option("--rule", "-r", help="Relation rule, e.g. 'fosmc.z_rmse <= fbl.z_rmse'."),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the outcome as JSON.")] = False,
    update: Annotated[
        bool, typer.Option("--update-baseline", help="Rewrite the baseline with these results.")
    ] = False,
) -> None:
    """Gate RESULTS on a baseline and relation rules: exit 0 pass, 1 fail, 2 bad input."""
    import json

    from ..foundation.errors import FieldProblem
    from ..gate.baseline import load_baseline, update_baseline
    from ..gate.cases import CompareError
    from ..gate.comparison import compare as run_compare
    from ..results.tables import load_summaries

    try:
        summary = load_summaries(results)
        if update:
            if baseline is None:
                raise CompareError(
                    "--update-baseline", [FieldProblem("--baseline", "missing", "a file")]
                )
            written = update_baseline(summary, baseline)
            console.print(f"baseline written: {baseline} ({len(written.values)} case(s))")
            return
        base = load_baseline(baseline) if baseline is not None else None
        if base is None and not rule:
            raise CompareError(
                "compare", [FieldProblem("", "nothing to check", "--baseline and/or --rule")]
            )
        outcome = run_compare(summary, base, rule or [])
    except InputError as exc:
        fail(exc)
    if as_json:
        console.print_json(json.dumps(outcome.to_json()))
    else:
        print_comparison(outcome)
    raise typer.Exit(code=0 if outcome.ok else 1)


@app.command()
def plot(
    results: Annotated[
        list[Path], typer.Argument(help="Results folder(s); two runs = exact vs uncertain mass.")
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for the figures.")] = Path(
        "figures"
    ),
    formats: Annotated[
        str, typer.Option("--format", "-f", help="Comma-separated: png, svg, pdf.")
    ] = "png",
    dpi: Annotated[int, typer.Option("--dpi", help="Resolution of raster formats.")] = 100,
    metrics: Annotated[
        str | None,
        typer.Option(
            "--metrics",
            "-m",
            help="Comma-separated metrics of the sweep figures, or 'all' "
            "(default: z_ss_error_abs, z_rmse, z_settling_time, z_overshoot_pct, x_rmse, "
            "u1_chattering).",
        ),
    ] = None,
    name: Annotated[
        str | None,
        typer.Option("--name", help="Study name that prefixes the run figures' file names."),
    ] = None,
) -> None:
    """Plot publication figures from RESULTS: runs overlaid per controller, sweep statistics."""

    try:
        from ..results.plotting import plot_results
    except ImportError as exc:  # matplotlib missing: a clear message, not a traceback
        err_console.print(f"quadsim plot needs matplotlib: {exc}")
        raise typer.Exit(code=2) from None
    check_out(out)
    try:
        files = plot_results(
            results,
            out,
            formats=[f.strip() for f in formats.split(",")],
            dpi=dpi,
            metrics=[m.strip() for m in metrics.split(",") if m.strip()] if metrics else None,
            name=name,
        )
    except InputError as exc:
        fail(exc)
    for f in files:
        console.print(str(f))


@app.command()
def report(
    results: Annotated[list[Path], typer.Argument(help="Results folder(s) to report on.")],
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="HTML file (default RESULTS/report.html).")
    ] = None,
    metrics: Annotated[
        str | None,
        typer.Option("--metrics", "-m", help="Comma-separated metrics of the sweep figures."),
    ] = None,
) -> None:
    """Write one self-contained HTML report: what ran, metrics, statistics, figures, provenance."""

    try:
        from ..results.report import write_report
    except ImportError as exc:
        err_console.print(f"quadsim report needs matplotlib: {exc}")
        raise typer.Exit(code=2) from None
    try:
        chosen = [m.strip() for m in metrics.split(",") if m.strip()] if metrics else None
        path = write_report(results, out, chosen)
    except InputError as exc:
        fail(exc)
    console.print(f"report: {path}")
