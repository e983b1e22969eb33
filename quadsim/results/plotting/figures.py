"""Which figures a set of results folders gets, their names, and writing them."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib
import pandas as pd
from matplotlib.figure import Figure

from ...foundation.errors import FieldProblem
from ..tables import RunData, load_run
from .runs import errors_figure, inputs_figure, path_figure, position_figure
from .style import SWEEP_METRICS, PlotError
from .sweeps import (
    distribution_figure,
    map_figure,
    paired_figure,
    scatter_figure,
    sweep_figure,
    trend_figure,
)

__all__ = ["make_figures", "plot_results", "save_figures"]


def _chosen_metrics(summary: pd.DataFrame, metrics: Sequence[str] | None) -> list[str]:
    from ...experiments.statistics import metric_columns

    available = metric_columns(summary)
    if metrics is None:
        wanted = list(SWEEP_METRICS)
    elif list(metrics) == ["all"]:
        wanted = available
    else:
        unknown = [m for m in metrics if m not in available]
        if unknown:
            raise PlotError(
                "--metrics",
                [FieldProblem(", ".join(unknown), "not a metric of the results",
                              ", ".join(available))],
            )  # fmt: skip
        wanted = list(metrics)
    return [m for m in wanted if m in summary and summary[m].notna().any()]


def _sweep_figures(run: RunData, metrics: Sequence[str] | None) -> dict[str, Figure]:
    figures: dict[str, Figure] = {}
    chosen = _chosen_metrics(run.summary, metrics)
    by = [p for p in run.group_columns if run.summary[p].nunique() > 1]
    drawn = run.drawn_columns
    prefix = run.name
    if len(by) == 1:
        for metric in chosen:
            figures[f"{prefix}_{metric}_vs_{by[0].removeprefix('param_')}"] = trend_figure(
                run, metric, by[0]
            )
    elif len(by) == 2:
        for metric in chosen:
            figures[f"{prefix}_map_{metric}"] = map_figure(run, metric, by[0], by[1])
    elif len(by) > 2:
        for param in by:
            for metric in chosen:
                name = f"{prefix}_{metric}_vs_{param.removeprefix('param_')}"
                figures[name] = sweep_figure(run.summary, metric, param)
    if not by:
        for metric in chosen:
            figures[f"{prefix}_distribution_{metric}"] = distribution_figure(run, metric)
            for param in drawn:
                name = f"{prefix}_{metric}_vs_{param.removeprefix('param_')}"
                figures[name] = scatter_figure(run, metric, param)
        if run.paired is not None and len(run.paired):
            figures[f"{prefix}_paired"] = paired_figure(run, chosen)
    return figures


def study_name(runs: Sequence[RunData]) -> str:
    """The file-name prefix of the run figures: the scenario names joined by ``_vs_``."""
    return "_vs_".join(dict.fromkeys(r.name for r in runs))


def make_figures(
    runs: Sequence[RunData], metrics: Sequence[str] | None = None, name: str | None = None
) -> dict[str, Figure]:
    """Every figure that the runs support, by file stem ``<study>_<figure>``.

    Parameters
    ----------
    runs : sequence of RunData
        Runs (their time series are overlaid) and sweeps (each gets its own figures).
    metrics : sequence of str, optional
        Metrics of the sweep figures (default :data:`SWEEP_METRICS`; ``["all"]``: every one).
    name : str, optional
        Study name of the run figures (default :func:`study_name`).
    """
    figures: dict[str, Figure] = {}
    plain = [r for r in runs if r.timeseries is not None and not r.is_sweep]
    if plain:
        prefix = name or study_name(plain)
        for axis in ("z", "x", "y"):
            figures[f"{prefix}_position_{axis}"] = position_figure(plain, axis)
        figures[f"{prefix}_tracking_error"] = errors_figure(plain)
        figures[f"{prefix}_path_3d"] = path_figure(plain, "3d")
        figures[f"{prefix}_path_top"] = path_figure(plain, "top")
        figures[f"{prefix}_inputs"] = inputs_figure(plain)
    for run in runs:
        if run.is_sweep:
            figures.update(_sweep_figures(run, metrics))
    if not figures:
        raise PlotError(
            ", ".join(str(r.folder) for r in runs),
            [FieldProblem("", "nothing to plot", "a run with timeseries.parquet or a sweep")],
        )
    return figures


def save_figures(
    figures: dict[str, Figure], out: str | Path, formats: Sequence[str] = ("png",), dpi: int = 100
) -> list[Path]:
    """Write each figure as ``out/<name>.<format>`` (atomically); returns the paths."""
    from ...foundation.storage import atomic_write

    allowed = ("png", "svg", "pdf")
    bad = [f for f in formats if f not in allowed]
    if bad:
        raise PlotError("--format", [FieldProblem(", ".join(bad), "unknown", ", ".join(allowed))])
    out = Path(out)
    written = []
    # A fixed hash salt and no creation date keep SVG/PDF output reproducible byte for byte.
    with matplotlib.rc_context({"svg.hashsalt": "quadsim"}):
        for name, fig in figures.items():
            for fmt in formats:
                path = out / f"{name}.{fmt}"
                metadata = {"Date": None} if fmt in ("svg", "pdf") else {"Software": None}
                atomic_write(
                    path,
                    lambda tmp, fig=fig, fmt=fmt, metadata=metadata: fig.savefig(
                        tmp, format=fmt, dpi=dpi, metadata=metadata
                    ),
                )
                written.append(path)
    return written


def plot_results(
    folders: Sequence[str | Path],
    out: str | Path,
    formats: Sequence[str] = ("png",),
    dpi: int = 100,
    metrics: Sequence[str] | None = None,
    name: str | None = None,
) -> list[Path]:
    """Load results folders, build their figures and save them to ``out``."""
    runs = [load_run(f) for f in folders]
    return save_figures(make_figures(runs, metrics, name), out, formats, dpi)
