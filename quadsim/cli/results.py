"""``quadsim compare``, ``plot`` and ``report``: commands over results folders."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ..foundation.errors import InputError
from ..foundation.extras import require_extra
from ..results.figure_files import DPI, FORMATS, parse_formats
from ..simulation.columns import SWEEP_METRICS
from .app import app, console, fail, number_in, parse_with
from .render import print_comparison

__all__ = ["compare", "plot", "report"]


#: ``--overwrite`` of plot and report: the one way to replace an existing output file.
OverwriteOption = Annotated[
    bool,
    typer.Option(
        "--overwrite", help="Replace output files that exist (refused without it: exit 2)."
    ),
]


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
    """Gate RESULTS on a baseline and relation rules.

    Exit status: 0 when every check passes; 1 when the gate fails (a metric moved beyond its
    tolerance, a rule does not hold, a baseline case is missing from RESULTS); 2 for bad
    input (a missing results folder, an unreadable Parquet file, a table without the columns
    quadsim writes, a bad baseline or rule, an unknown metric or controller), with one
    message and nothing written.
    """
    import json

    from ..foundation.errors import FieldProblem
    from ..gate.baseline import check_baseline_output, load_baseline, update_baseline
    from ..gate.cases import CompareError
    from ..gate.comparison import compare as run_compare
    from ..results.tables import load_summaries

    try:
        if update:
            if baseline is None:
                raise CompareError(
                    "--update-baseline", [FieldProblem("--baseline", "missing", "a file")]
                )
            check_baseline_output(baseline)
        summary = load_summaries(results)
        if update:
            assert baseline is not None  # refused above, before the summaries are read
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
        str,
        typer.Option(
            "--format",
            "-f",
            parser=parse_with(parse_formats),
            metavar="FORMATS",
            help=f"Comma-separated: {', '.join(FORMATS.values)}.",
        ),
    ] = "png",  # str for typer (a list would make the option repeatable); parsed into a list
    dpi: Annotated[
        int,
        typer.Option(
            "--dpi",
            parser=number_in(lambda: DPI),
            help=f"Resolution of raster formats, {DPI.describe().removeprefix('an integer ')}.",
        ),
    ] = 100,
    metrics: Annotated[
        str | None,
        typer.Option(
            "--metrics",
            "-m",
            help="Comma-separated metrics of the sweep figures, or 'all' "
            f"(default: {', '.join(SWEEP_METRICS)}).",
        ),
    ] = None,
    name: Annotated[
        str | None,
        typer.Option("--name", help="Study name that prefixes the run figures' file names."),
    ] = None,
    overwrite: OverwriteOption = False,
) -> None:
    """Plot publication figures from RESULTS: runs overlaid per controller, sweep statistics.

    Figures go to OUT as <study>_<figure>.<format>; a figure file that exists is refused
    unless --overwrite.
    """
    require_extra("plot", "quadsim plot")
    from ..results.plotting import plot_results

    files = plot_results(
        results,
        out,
        formats=formats,
        dpi=dpi,
        metrics=[m.strip() for m in metrics.split(",") if m.strip()] if metrics else None,
        name=name,
        replace=overwrite,
    )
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
    overwrite: OverwriteOption = False,
) -> None:
    """Write one self-contained HTML report: what ran, metrics, statistics, figures, provenance.

    A report file that exists is refused unless --overwrite.
    """
    require_extra("plot", "quadsim report")
    from ..results.report import write_report

    chosen = [m.strip() for m in metrics.split(",") if m.strip()] if metrics else None
    path = write_report(results, out, chosen, replace=overwrite)
    console.print(f"report: {path}")
