"""Figures of results folders: the source paper's Figures 2-9 and sweep summaries.

Every figure is built with matplotlib's object-oriented API on a :class:`~matplotlib.figure.Figure`
(no pyplot, no global state, rendered by the Agg canvas), so it works headless and in threads.
This module imports matplotlib at import time; the rest of quadsim imports it only when a
figure is asked for, so quadsim runs without matplotlib installed.

Figures and their stable file names
------------------------------------
``position_z``, ``position_x``, ``position_y``
    Position vs reference over time, one panel per controller: the paper's Figures 2-3 and
    8-9 (z), 4-5 (x) and 6-7 (y). With two runs (e.g. exact and uncertain mass) both are drawn
    in each panel.
``path_3d``, ``path_top``
    The flown path in 3-D and seen from above (x-y), every controller and run.
``inputs``
    The control inputs :math:`u_1` [N], :math:`u_\\phi, u_\\theta, u_\\psi` [N m] over time.
``sweep_<metric>``
    For a sweep: the metric vs the swept parameter, one line per controller (the median over
    rows sharing a parameter value) with the min-max spread as a band.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pandas as pd
import yaml
from matplotlib.figure import Figure

from .compare import CompareError, param_columns
from .errors import FieldProblem
from .metrics import metric_unit

__all__ = [
    "RunData",
    "inputs_figure",
    "load_run",
    "make_figures",
    "path_figure",
    "plot_results",
    "position_figure",
    "save_figures",
    "sweep_figure",
]

#: Metrics drawn against a sweep parameter (those present in the summary).
SWEEP_METRICS = ("z_ss_error_pct", "z_ss_error_abs", "x_rmse", "x_overshoot_pct", "u1_chattering")

_INPUTS = (
    ("u1", r"$u_1$ [N]"),
    ("u_phi", r"$u_\phi$ [N m]"),
    ("u_theta", r"$u_\theta$ [N m]"),
    ("u_psi", r"$u_\psi$ [N m]"),
)
_RUN_STYLES = ("-", "--", ":", "-.")


@dataclass
class RunData:
    """The tables of one results folder.

    Attributes
    ----------
    folder : Path
    name : str
        Scenario name.
    label : str
        Short legend text, e.g. ``m = 4 kg (design 2 kg)``.
    summary, timeseries : pandas.DataFrame
        ``timeseries`` is None when the run wrote none (or for a sweep).
    scenario : dict
        The resolved scenario (``scenario.yaml``), empty if absent.
    """

    folder: Path
    name: str
    label: str
    summary: pd.DataFrame
    timeseries: pd.DataFrame | None
    scenario: dict[str, Any]

    @property
    def is_sweep(self) -> bool:
        return bool(param_columns(self.summary))

    @property
    def controllers(self) -> list[str]:
        return list(dict.fromkeys(self.summary["controller"].astype(str)))


def load_run(folder: str | Path) -> RunData:
    """Read one results folder (a run or a sweep) written by quadsim."""
    folder = Path(folder)
    summary_path = folder / "summary.parquet"
    if not summary_path.is_file():
        raise CompareError(
            str(folder), [FieldProblem("", "no summary.parquet", "a quadsim results folder")]
        )
    summary = pd.read_parquet(summary_path)
    ts_path = folder / "timeseries.parquet"
    timeseries = pd.read_parquet(ts_path) if ts_path.is_file() else None
    scenario_path = folder / "scenario.yaml"
    scenario = yaml.safe_load(scenario_path.read_text()) if scenario_path.is_file() else {}
    name = str(summary["scenario"].iloc[0]) if "scenario" in summary else folder.name
    return RunData(folder, name, _mass_label(summary, name), summary, timeseries, scenario or {})


def _mass_label(summary: pd.DataFrame, name: str) -> str:
    if {"plant_mass", "design_mass"} <= set(summary.columns) and summary[
        "plant_mass"
    ].nunique() == 1:
        plant, design = float(summary["plant_mass"].iloc[0]), float(summary["design_mass"].iloc[0])
        if np.isclose(plant, design):
            return f"m = {plant:g} kg (exact)"
        return f"m = {plant:g} kg (design {design:g} kg)"
    return name


def _runs_with_timeseries(runs: Sequence[RunData]) -> list[RunData]:
    with_ts = [r for r in runs if r.timeseries is not None and not r.is_sweep]
    if not with_ts:
        raise CompareError(
            ", ".join(str(r.folder) for r in runs),
            [FieldProblem("timeseries.parquet", "missing", "a run with output.timeseries: true")],
        )
    return with_ts


def _lane(run: RunData, controller: str) -> pd.DataFrame:
    ts = run.timeseries
    return ts[ts["controller"] == controller].sort_values("t")


def position_figure(runs: Sequence[RunData], axis: str) -> Figure:
    """Position ``axis`` (x, y or z) [m] vs its reference over time, a panel per controller."""
    runs = _runs_with_timeseries(runs)
    controllers = list(dict.fromkeys(c for r in runs for c in r.controllers))
    fig = Figure(figsize=(5.0 * len(controllers), 3.6), layout="constrained")
    axes = fig.subplots(1, len(controllers), squeeze=False, sharey=True)[0]
    for ax, controller in zip(axes, controllers, strict=True):
        reference_drawn = False
        for i, run in enumerate(runs):
            if controller not in run.controllers:
                continue
            lane = _lane(run, controller)
            if not reference_drawn:
                (ref,) = ax.plot(lane["t"], lane[f"{axis}_ref"], color="0.5", lw=1.0)
                ref.set_label("reference")
                ref.set_gid(f"{run.name}/{controller}/{axis}_ref")
                reference_drawn = True
            (line,) = ax.plot(lane["t"], lane[axis], ls=_RUN_STYLES[i % len(_RUN_STYLES)], lw=1.4)
            line.set_label(f"{axis} {run.label}" if len(runs) > 1 else axis)
            line.set_gid(f"{run.name}/{controller}/{axis}")
        ax.set_title(f"Position {axis.upper()} of {controller.upper()}")
        ax.set_xlabel("time t [s]")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    axes[0].set_ylabel(f"{axis} [m]")
    return fig


def path_figure(runs: Sequence[RunData], view: str = "3d") -> Figure:
    """The flown path and the reference path, in 3-D (``view="3d"``) or from above ("top")."""
    runs = _runs_with_timeseries(runs)
    fig = Figure(figsize=(6.0, 5.0), layout="constrained")
    ax = fig.add_subplot(projection="3d" if view == "3d" else None)
    first = runs[0]
    lane = _lane(first, first.controllers[0])
    ref_xyz = [lane["x_ref"], lane["y_ref"]] + ([lane["z_ref"]] if view == "3d" else [])
    (ref,) = ax.plot(*ref_xyz, color="0.5", lw=1.0, label="reference")
    ref.set_gid(f"{first.name}/reference/path")
    for i, run in enumerate(runs):
        for controller in run.controllers:
            lane = _lane(run, controller)
            xyz = [lane["x"], lane["y"]] + ([lane["z"]] if view == "3d" else [])
            label = controller if len(runs) == 1 else f"{controller}, {run.label}"
            (line,) = ax.plot(*xyz, ls=_RUN_STYLES[i % len(_RUN_STYLES)], lw=1.2, label=label)
            line.set_gid(f"{run.name}/{controller}/path")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if view == "3d":
        ax.set_zlabel("z [m]")
        ax.set_title("Flown path (3-D)")
    else:
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.set_title("Flown path, top view (x-y)")
    ax.legend(loc="best", fontsize="small")
    return fig


def inputs_figure(runs: Sequence[RunData]) -> Figure:
    r"""Control inputs :math:`u_1, u_\phi, u_\theta, u_\psi` over time, every controller.

    The line is the kept sample; the shaded band, where the table has ``<input>_min`` and
    ``<input>_max``, is the input's range over the samples between two kept ones.
    """
    runs = _runs_with_timeseries(runs)
    fig = Figure(figsize=(8.0, 7.0), layout="constrained")
    axes = fig.subplots(len(_INPUTS), 1, sharex=True)
    for ax, (signal, ylabel) in zip(axes, _INPUTS, strict=True):
        for i, run in enumerate(runs):
            for controller in run.controllers:
                lane = _lane(run, controller)
                label = controller if len(runs) == 1 else f"{controller}, {run.label}"
                (line,) = ax.plot(
                    lane["t"], lane[signal], ls=_RUN_STYLES[i % len(_RUN_STYLES)], lw=0.8
                )
                line.set_label(label)
                line.set_gid(f"{run.name}/{controller}/{signal}")
                if f"{signal}_min" in lane:
                    # The input's range between kept samples: chattering shows as a band.
                    band = ax.fill_between(
                        lane["t"], lane[f"{signal}_min"], lane[f"{signal}_max"],
                        color=line.get_color(), alpha=0.25, lw=0,
                    )  # fmt: skip
                    band.set_gid(f"{run.name}/{controller}/{signal}/range")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize="small")
    axes[0].set_title("Control inputs")
    axes[-1].set_xlabel("time t [s]")
    return fig


#: Units of the common sweep parameters, by short name or last path element.
PARAMETER_UNITS = {
    "beta": "-",
    "mass": "kg",
    "design_mass": "kg",
    "mass_scale": "-",
    "inertia_scale": "-",
    "drag_scale": "-",
    "altitude": "m",
    "lambda": "1/s",
    "eta": "1/s",
    "kp": "1/s^2",
    "kd": "1/s",
    "ki": "1/s^3",
    "magnitude": "N or N m",
}


def _with_unit(label: str, unit: str) -> str:
    return f"{label} [{unit}]" if unit else label


def sweep_figure(summary: pd.DataFrame, metric: str, param: str) -> Figure:
    """``metric`` vs sweep parameter ``param`` per controller: median line, min-max band.

    Rows whose ``status`` is not ``ok`` (failed points) are left out.
    """
    rows = summary
    if "status" in rows:
        rows = rows[rows["status"].astype(str) == "ok"]
    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    for controller, group in rows.groupby("controller", sort=False):
        stats = group.groupby(param)[metric].agg(["median", "min", "max", "count"]).sort_index()
        x = stats.index.to_numpy(dtype=float)
        (line,) = ax.plot(x, stats["median"], marker="o", ms=3, label=str(controller))
        line.set_gid(f"{controller}/{metric}/median")
        if (stats["count"] > 1).any():
            ax.fill_between(x, stats["min"], stats["max"], color=line.get_color(), alpha=0.2, lw=0)
    name = param[len("param_") :]
    ax.set_xlabel(_with_unit(name, PARAMETER_UNITS.get(name.split(".")[-1], "")))
    ax.set_ylabel(_with_unit(metric, metric_unit(metric)))
    ax.set_title(f"{metric} vs {name} (median, min-max band)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return fig


def make_figures(runs: Sequence[RunData]) -> dict[str, Figure]:
    """Every figure that the runs support, by stable name (the file stem)."""
    figures: dict[str, Figure] = {}
    plain = [r for r in runs if r.timeseries is not None and not r.is_sweep]
    if plain:
        for axis in ("z", "x", "y"):
            figures[f"position_{axis}"] = position_figure(plain, axis)
        figures["path_3d"] = path_figure(plain, "3d")
        figures["path_top"] = path_figure(plain, "top")
        figures["inputs"] = inputs_figure(plain)
    for run in runs:
        if not run.is_sweep:
            continue
        params = [p for p in param_columns(run.summary) if run.summary[p].nunique() > 1]
        prefix = "sweep" if len([r for r in runs if r.is_sweep]) == 1 else f"sweep_{run.name}"
        for param in params:
            suffix = "" if len(params) == 1 else f"_{param[len('param_') :]}"
            for metric in SWEEP_METRICS:
                if metric in run.summary and run.summary[metric].notna().any():
                    figures[f"{prefix}_{metric}{suffix}"] = sweep_figure(run.summary, metric, param)
    if not figures:
        raise CompareError(
            ", ".join(str(r.folder) for r in runs),
            [FieldProblem("", "nothing to plot", "a run with timeseries.parquet or a sweep")],
        )
    return figures


def save_figures(
    figures: dict[str, Figure], out: str | Path, formats: Sequence[str] = ("png",), dpi: int = 100
) -> list[Path]:
    """Write each figure as ``out/<name>.<format>`` (atomically); returns the paths."""
    from .io import atomic_write

    allowed = ("png", "svg", "pdf")
    bad = [f for f in formats if f not in allowed]
    if bad:
        raise CompareError(
            "--format", [FieldProblem(", ".join(bad), "unknown", ", ".join(allowed))]
        )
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
) -> list[Path]:
    """Load results folders, build their figures and save them to ``out``."""
    runs = [load_run(f) for f in folders]
    return save_figures(make_figures(runs), out, formats, dpi)
