"""Which figures a set of results folders gets, their names, and writing them."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path

import matplotlib
import pandas as pd
from matplotlib.figure import Figure

from ...foundation.errors import FieldProblem
from ...plant.model import INPUT_NAMES
from ...simulation.columns import SWEEP_METRICS
from ..figure_files import figure_problems
from ..tables import RunData, check_results_folder, load_run
from .runs import errors_figure, inputs_figure, path_figure, position_figure
from .style import PlotError, run_scenario
from .sweeps import (
    distribution_figure,
    map_figure,
    paired_figure,
    scatter_figure,
    sweep_figure,
    trend_figure,
)

__all__ = [
    "RUN_FIGURES",
    "check_figure_files",
    "figure_plan",
    "make_figures",
    "plot_results",
    "save_figures",
]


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


Draw = Callable[[], Figure]


def _sweep_figures(run: RunData, metrics: Sequence[str] | None) -> dict[str, Draw]:
    figures: dict[str, Draw] = {}
    chosen = _chosen_metrics(run.summary, metrics)
    by = [p for p in run.group_columns if run.summary[p].nunique() > 1]
    drawn = run.drawn_columns
    prefix = run.name
    if len(by) == 1:
        for metric in chosen:
            figures[f"{prefix}_{metric}_vs_{by[0].removeprefix('param_')}"] = partial(
                trend_figure, run, metric, by[0]
            )
    elif len(by) == 2:
        for metric in chosen:
            figures[f"{prefix}_map_{metric}"] = partial(map_figure, run, metric, by[0], by[1])
    elif len(by) > 2:
        for param in by:
            for metric in chosen:
                name = f"{prefix}_{metric}_vs_{param.removeprefix('param_')}"
                figures[name] = partial(sweep_figure, run.summary, metric, param, run_scenario(run))
    if not by:
        for metric in chosen:
            figures[f"{prefix}_distribution_{metric}"] = partial(distribution_figure, run, metric)
            for param in drawn:
                name = f"{prefix}_{metric}_vs_{param.removeprefix('param_')}"
                figures[name] = partial(scatter_figure, run, metric, param)
        if run.paired is not None and len(run.paired):
            figures[f"{prefix}_paired"] = partial(paired_figure, run, chosen)
    return figures


def study_name(runs: Sequence[RunData]) -> str:
    """The file-name prefix of the run figures: the scenario names joined by ``_vs_``."""
    return "_vs_".join(dict.fromkeys(r.name for r in runs))


#: The run figures, by file-name suffix: how each is drawn, and the time-series columns it
#: reads (alternatives: any one set will do). A run whose ``output.signals`` leave columns
#: out gets the figures it has the columns for.
RUN_FIGURES: dict[str, tuple[Callable[[Sequence[RunData]], Figure], tuple[tuple[str, ...], ...]]]
RUN_FIGURES = {
    **{
        f"position_{axis}": (partial(position_figure, axis=axis), (("t", axis, f"{axis}_ref"),))
        for axis in ("z", "x", "y")
    },
    "tracking_error": (
        errors_figure,
        (("t", "e_x", "e_y", "e_z"), ("t", "x", "y", "z", "x_ref", "y_ref", "z_ref")),
    ),
    "path_3d": (partial(path_figure, view="3d"), (("x", "y", "z", "x_ref", "y_ref", "z_ref"),)),
    "path_top": (partial(path_figure, view="top"), (("x", "y", "x_ref", "y_ref"),)),
    "inputs": (inputs_figure, (("t", *INPUT_NAMES),)),
}


def figure_plan(
    runs: Sequence[RunData], metrics: Sequence[str] | None = None, name: str | None = None
) -> dict[str, Draw]:
    """Every figure that the runs support, by file stem ``<study>_<figure>``, not yet drawn.

    Parameters
    ----------
    runs : sequence of RunData
        Runs (their time series are overlaid) and sweeps (each gets its own figures).
    metrics : sequence of str, optional
        Metrics of the sweep figures (default
        :data:`~quadsim.simulation.columns.SWEEP_METRICS`; ``["all"]``: every one).
    name : str, optional
        Study name of the run figures (default :func:`study_name`).

    Returns
    -------
    dict
        File stem -> a function of no arguments that draws the figure.

    Raises
    ------
    PlotError
        If no figure can be drawn: naming the folders, and for time series without the
        columns of any run figure, those columns.
    """
    figures: dict[str, Draw] = {}
    plain = [r for r in runs if r.timeseries is not None and not r.is_sweep]
    if plain:
        prefix = name or study_name(plain)
        shared = set.intersection(
            *(set(r.timeseries.columns) for r in plain if r.timeseries is not None)
        )
        for suffix, (draw, needs) in RUN_FIGURES.items():
            if any(set(columns) <= shared for columns in needs):
                figures[f"{prefix}_{suffix}"] = partial(draw, plain)
        if not figures:
            needed = sorted({c for _, needs in RUN_FIGURES.values() for c in needs[0]})
            raise PlotError(
                ", ".join(str(r.folder / "timeseries.parquet") for r in plain),
                [
                    FieldProblem(
                        "columns",
                        "none of the columns of a run figure",
                        ", ".join(needed) + " (output.signals: state, reference, input)",
                    )
                ],
            )
    for run in runs:
        if run.is_sweep:
            figures.update(_sweep_figures(run, metrics))
    if not figures:
        raise PlotError(
            ", ".join(str(r.folder) for r in runs),
            [FieldProblem("", "nothing to plot", "a run with timeseries.parquet or a sweep")],
        )
    return figures


def make_figures(
    runs: Sequence[RunData], metrics: Sequence[str] | None = None, name: str | None = None
) -> dict[str, Figure]:
    """Every figure that the runs support, drawn, by file stem (see :func:`figure_plan`)."""
    return {stem: draw() for stem, draw in figure_plan(runs, metrics, name).items()}


def _listed(formats: str | Sequence[str]) -> list[str]:
    """``formats`` as a list: one format given as a string is that format, not its letters."""
    return [formats] if isinstance(formats, str) else list(formats)


def _check_formats(formats: Sequence[str], dpi: int) -> None:
    """The formats and resolution of :mod:`quadsim.results.figure_files`, or PlotError."""
    problems = figure_problems(formats, dpi)
    if problems:
        raise PlotError("plot", problems)


def _save(fig: Figure, path: Path, fmt: str, dpi: int, replace: bool) -> None:
    from ...foundation.storage import atomic_write

    metadata = {"Date": None} if fmt in ("svg", "pdf") else {"Software": None}
    # A fixed hash salt and no creation date keep SVG/PDF output reproducible byte for byte.
    with matplotlib.rc_context({"svg.hashsalt": "quadsim"}):
        atomic_write(
            path,
            lambda tmp: fig.savefig(tmp, format=fmt, dpi=dpi, metadata=metadata),
            replace=replace,
        )


def save_figures(
    figures: dict[str, Figure],
    out: str | Path,
    formats: str | Sequence[str] = ("png",),
    dpi: int = 100,
    *,
    replace: bool = False,
) -> list[Path]:
    """Write each figure as ``out/<name>.<format>`` (atomically); returns the paths.

    ``formats`` is one format (``"svg"``) or several. Every path is checked before the first
    is written (:func:`check_figure_files`).
    """
    formats = _listed(formats)
    _check_formats(formats, dpi)
    paths = check_figure_files(out, list(figures), formats, replace=replace)
    for (fig, fmt), path in zip(
        ((fig, fmt) for fig in figures.values() for fmt in formats), paths, strict=True
    ):
        _save(fig, path, fmt, dpi, replace)
    return paths


def check_figure_files(
    out: str | Path, stems: Sequence[str], formats: Sequence[str], *, replace: bool = False
) -> list[Path]:
    """The figure files ``out/<stem>.<format>``, checked before any is drawn or written.

    A stem is built from the study name (``--name``, else the scenario or sweep names), so a
    stem that is no single file name, or too long, is refused naming ``--name``; an existing
    file is refused unless ``replace`` (``--overwrite``).

    Raises
    ------
    StorageError
    """
    from ...foundation.paths import StorageError, check_output_files, name_problems

    out = Path(out)
    names = [f"{stem}.{fmt}" for stem in stems for fmt in formats]
    problems = [p for n in dict.fromkeys(names) for p in name_problems(n, "--name", out)]
    if problems:  # the first few: every figure of a long name is too long alike
        raise StorageError(f"figure names in {out}", problems[:6])
    return check_output_files(out, names, "--out", replace=replace, how_to_replace="--overwrite")


def plot_results(
    folders: Sequence[str | Path],
    out: str | Path,
    formats: str | Sequence[str] = ("png",),
    dpi: int = 100,
    metrics: Sequence[str] | None = None,
    name: str | None = None,
    *,
    replace: bool = False,
) -> list[Path]:
    """Load results folders, draw their figures and save them to ``out``; returns the paths.

    Every output is checked before anything is loaded or drawn (the folder, ``--name``,
    ``--format``, ``--dpi``) and every figure's file before the first is drawn: a bad path
    costs nothing and leaves nothing behind. Figures are drawn and written one at a time.

    Parameters
    ----------
    formats : str or sequence of str
        One format (``"svg"``) or several, of :data:`quadsim.results.figure_files.FORMATS`.
    replace : bool
        Replace figure files that exist (``--overwrite``); without it they are refused.
    """
    from ...foundation.paths import check_name, check_output_folder

    formats = _listed(formats)
    _check_formats(formats, dpi)
    check_output_folder(out)
    if name is not None:
        check_name(name, "--name", Path(out))
    for folder in folders:
        check_results_folder(Path(folder))
    runs = [load_run(f) for f in folders]
    plan = figure_plan(runs, metrics, name)
    paths = iter(check_figure_files(out, list(plan), formats, replace=replace))
    written = []
    for draw in plan.values():
        fig = draw()
        for fmt in formats:
            path = next(paths)
            _save(fig, path, fmt, dpi, replace)
            written.append(path)
    return written
