r"""Figures of results folders, drawn from their Parquet tables for publication.

Every figure is built with matplotlib's object-oriented API on a :class:`~matplotlib.figure.Figure`
(no pyplot, no global state, rendered by the Agg canvas), so it works headless and in threads.
This module imports matplotlib at import time; the rest of quadsim imports it only when a
figure is asked for, so quadsim runs without matplotlib installed.

Conventions of every figure
---------------------------
* **One colour per controller, in every figure**: :func:`controller_color` (the Okabe-Ito
  colour-blind-safe palette for the shipped controller names, a stable hash of the name for
  others). Several runs in one figure differ by line style.
* **Controllers share their axes**: they are overlaid, never split into panels of their own
  (the one exception is a heat map, one panel per controller with one shared colour scale).
* **Units on every axis** (:func:`quadsim.simulation.metrics.metric_unit`); a logarithmic axis or
  colour scale is used when the data span two decades or more, and it is said in the label.
* **Legends sit outside the data** (above the axes).
* **File names carry the study name**: ``<study>_<figure>``; the study of a sweep is its own
  name (``manifest.json``), of runs their scenario names (joined by ``_vs_``) unless given.
* Every drawn artist carries a ``gid`` naming its data, and the tests compare the drawn values
  with the tables.

Figures of runs (``timeseries.parquet``)
----------------------------------------
``position_x|y|z``
    Position and its reference over time, every controller overlaid (paper Figs. 2-9).
``tracking_error``
    :math:`|e_x|, |e_y|, |e_z|` [m] over time, one panel per axis, log scale where the
    controllers' errors differ by decades (e.g. 1e-5 m against 0.1 m).
``inputs``
    :math:`u_1` [N], :math:`u_\phi, u_\theta, u_\psi` [N m]. The light band of each
    controller's colour, behind every line, is the input's range over each decimation window
    (``<input>_min``/``_max``), so sample-rate chattering shows as a band; the line is the
    band's centre, the level the switching chatters about (a kept sample alone would alias the
    switching onto one edge of the band).
``path_3d``, ``path_top``
    The flown paths and the reference path.

Figures of sweeps (``summary``, ``statistics`` and ``paired.parquet``)
----------------------------------------------------------------------
``<metric>_vs_<param>``
    One non-random parameter: the mean over a point's repeats with its 95 % t interval as a
    band (from ``statistics.parquet``), or the value itself when there is one run per point.
``map_<metric>``
    Two non-random parameters (e.g. beta x mass): heat maps, one panel per controller, with one
    colour scale shared by all panels and stated on the colour bar.
``distribution_<metric>``
    Monte Carlo (repeats, no non-random parameter): a box plot per controller over the draws
    (box: quartiles, whiskers: 5-95 % percentiles, white dot: mean) on a violin of the same
    colour; the sample size and diverged runs are in the title.
``<metric>_vs_<drawn>``
    Monte Carlo: each draw's value against the drawn parameter (e.g. the plant mass).
``paired``
    Paired differences A - B (``paired.parquet``) as intervals: the mean difference and its
    95 % t interval per pair, one panel per metric, a zero line for reference.

``quadsim plot --metrics a,b`` chooses the metrics (default :data:`SWEEP_METRICS`; ``all``:
every metric with data).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..foundation.errors import FieldProblem, InputError
from ..foundation.files import load_yaml_file
from ..simulation.columns import param_columns
from ..simulation.metrics import metric_unit
from .tables import ResultsError, check_results_folder, read_parquet

__all__ = [
    "PlotError",
    "SWEEP_METRICS",
    "RunData",
    "controller_color",
    "distribution_figure",
    "errors_figure",
    "inputs_figure",
    "load_run",
    "make_figures",
    "map_figure",
    "paired_figure",
    "path_figure",
    "plot_results",
    "position_figure",
    "save_figures",
    "sweep_figure",
    "trend_figure",
]


class PlotError(InputError):
    """Figures that cannot be drawn from the given results or options."""

    heading = "cannot plot"


#: Metrics drawn for a sweep unless ``--metrics`` says otherwise.
SWEEP_METRICS = (
    "z_ss_error_abs",
    "z_rmse",
    "z_settling_time",
    "z_overshoot_pct",
    "x_rmse",
    "u1_chattering",
)

#: Okabe & Ito (2008) colour-blind-safe colours of the shipped controllers.
CONTROLLER_COLORS = {
    "fbl": "#0072B2",  # blue
    "fosmc": "#D55E00",  # vermillion
    "robust_fosmc": "#009E73",  # bluish green
    "smc": "#CC79A7",  # reddish purple
    "pid": "#E69F00",  # orange
    "adaptive_fosmc": "#56B4E9",  # sky blue
}
#: Colours for other controller names, picked by a stable hash of the name.
_EXTRA_COLORS = ("#000000", "#F0E442", "#7F3C8D", "#11A579", "#3969AC", "#E73F74", "#80BA5A")

_INPUTS = (
    ("u1", r"$u_1$ [N]"),
    ("u_phi", r"$u_\phi$ [N m]"),
    ("u_theta", r"$u_\theta$ [N m]"),
    ("u_psi", r"$u_\psi$ [N m]"),
)
_RUN_STYLES = ("-", "--", ":", "-.")
#: The reference: a wide light line under the flown ones (runs differ by line style).
_REFERENCE_STYLE = {"color": "0.75", "lw": 3.0, "ls": "-", "zorder": 1}
#: Ratio max/min of the positive data from which an axis or colour scale is logarithmic.
LOG_RATIO = 100.0


def controller_color(name: str) -> str:
    """The colour of controller ``name`` in every figure (stable across runs and processes)."""
    if name in CONTROLLER_COLORS:
        return CONTROLLER_COLORS[name]
    digest = int.from_bytes(hashlib.sha256(name.encode()).digest()[:4], "big")
    return _EXTRA_COLORS[digest % len(_EXTRA_COLORS)]


@dataclass
class RunData:
    """The tables of one results folder (a run or a sweep).

    Attributes
    ----------
    folder : Path
    name : str
        The study's name: the scenario of a run, the sweep's own name for a sweep.
    label : str
        Short legend text, e.g. ``m = 4 kg (design 2 kg)``.
    summary, timeseries : pandas.DataFrame
        ``timeseries`` is None when the run wrote none (or for a sweep).
    scenario : dict
        The resolved scenario (``scenario.yaml``), empty if absent.
    manifest : dict
        ``manifest.json``, empty if absent.
    statistics, paired : pandas.DataFrame or None
        A sweep's ``statistics.parquet`` and ``paired.parquet``.
    """

    folder: Path
    name: str
    label: str
    summary: pd.DataFrame
    timeseries: pd.DataFrame | None
    scenario: dict[str, Any]
    manifest: dict[str, Any] = field(default_factory=dict)
    statistics: pd.DataFrame | None = None
    paired: pd.DataFrame | None = None

    @property
    def is_sweep(self) -> bool:
        return self.manifest.get("kind") == "sweep" or bool(param_columns(self.summary))

    @property
    def controllers(self) -> list[str]:
        return list(dict.fromkeys(self.summary["controller"].astype(str)))

    @property
    def group_columns(self) -> list[str]:
        """Non-random parameters of a sweep: from the manifest, else every varying param."""
        by = self.manifest.get("statistics", {}).get("by")
        if by is not None:
            return list(by)
        return [
            p
            for p in param_columns(self.summary)
            if p != "param_seed" and self.summary[p].nunique() > 1
        ]

    @property
    def drawn_columns(self) -> list[str]:
        """Parameters that vary within a group: Monte Carlo draws (the seed left out)."""
        fixed = set(self.group_columns)
        return [
            p
            for p in param_columns(self.summary)
            if p not in fixed and p != "param_seed" and self.summary[p].nunique() > 1
        ]


def _read_parquet(path: Path) -> pd.DataFrame | None:
    return read_parquet(path) if path.is_file() else None


def load_run(folder: str | Path) -> RunData:
    """Read one results folder (a run or a sweep) written by quadsim."""
    folder = Path(folder)
    check_results_folder(folder)
    summary_path = folder / "summary.parquet"
    if not summary_path.is_file():
        raise ResultsError(
            str(folder), [FieldProblem("", "no summary.parquet", "a quadsim results folder")]
        )
    summary = read_parquet(summary_path)
    timeseries = _read_parquet(folder / "timeseries.parquet")
    scenario_path = folder / "scenario.yaml"
    scenario = load_yaml_file(scenario_path, ResultsError) if scenario_path.is_file() else {}
    manifest_path = folder / "manifest.json"
    manifest = json.loads(manifest_path.read_text()) if manifest_path.is_file() else {}
    if manifest.get("kind") == "sweep" and manifest.get("name"):
        name = str(manifest["name"])  # a sweep is named after itself, not its base scenario
    else:
        name = str(summary["scenario"].iloc[0]) if "scenario" in summary else folder.name
    return RunData(
        folder,
        name,
        _mass_label(summary, name),
        summary,
        timeseries,
        scenario or {},
        manifest,
        _read_parquet(folder / "statistics.parquet"),
        _read_parquet(folder / "paired.parquet"),
    )


def _mass_label(summary: pd.DataFrame, name: str) -> str:
    if {"plant_mass", "design_mass"} <= set(summary.columns) and summary[
        "plant_mass"
    ].nunique() == 1:
        plant, design = float(summary["plant_mass"].iloc[0]), float(summary["design_mass"].iloc[0])
        if np.isclose(plant, design):
            return f"m = {plant:g} kg (exact)"
        return f"m = {plant:g} kg (design {design:g} kg)"
    return name


# -- helpers --------------------------------------------------------------------------------


def _spans_decades(values: Any) -> bool:
    """True when the positive finite values span at least :data:`LOG_RATIO`."""
    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v) & (v > 0)]
    return v.size >= 2 and v.max() / v.min() >= LOG_RATIO


def _with_unit(label: str, unit: str) -> str:
    return f"{label} [{unit}]" if unit else label


def _metric_label(metric: str, log: bool = False) -> str:
    unit = metric_unit(metric)
    text = _with_unit(metric, unit if unit != "-" else "-")
    return f"{text}, log scale" if log else text


def _legend_above(fig: Figure, handles: list, ncols: int | None = None) -> None:
    """One legend for the figure, above the axes (outside the data)."""
    if handles:
        fig.legend(
            handles=handles,
            loc="outside upper center",
            ncols=ncols or min(len(handles), 6),
            fontsize="small",
            frameon=False,
        )


def _controller_handles(controllers: Sequence[str]) -> list[Line2D]:
    return [Line2D([], [], color=controller_color(c), lw=2, label=c) for c in controllers]


def _run_handles(runs: Sequence[RunData]) -> list[Line2D]:
    if len(runs) < 2:
        return []
    return [
        Line2D([], [], color="0.2", ls=_RUN_STYLES[i % len(_RUN_STYLES)], label=run.label)
        for i, run in enumerate(runs)
    ]


def _runs_with_timeseries(runs: Sequence[RunData]) -> list[RunData]:
    with_ts = [r for r in runs if r.timeseries is not None and not r.is_sweep]
    if not with_ts:
        raise PlotError(
            ", ".join(str(r.folder) for r in runs),
            [FieldProblem("timeseries.parquet", "missing", "a run with output.timeseries: true")],
        )
    return with_ts


def _lane(run: RunData, controller: str) -> pd.DataFrame:
    ts = run.timeseries
    assert ts is not None
    return ts[ts["controller"] == controller].sort_values("t")


def _all_controllers(runs: Sequence[RunData]) -> list[str]:
    return list(dict.fromkeys(c for r in runs for c in r.controllers))


# -- runs -----------------------------------------------------------------------------------


def position_figure(runs: Sequence[RunData], axis: str) -> Figure:
    """Position ``axis`` (x, y or z) [m] and its reference over time, controllers overlaid."""
    runs = _runs_with_timeseries(runs)
    fig = Figure(figsize=(8.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    reference_drawn = False
    for i, run in enumerate(runs):
        for controller in run.controllers:
            lane = _lane(run, controller)
            if not reference_drawn:
                (ref,) = ax.plot(lane["t"], lane[f"{axis}_ref"], **_REFERENCE_STYLE)
                ref.set_gid(f"{run.name}/{controller}/{axis}_ref")
                reference_drawn = True
            (line,) = ax.plot(
                lane["t"],
                lane[axis],
                color=controller_color(controller),
                ls=_RUN_STYLES[i % len(_RUN_STYLES)],
                lw=1.3,
            )
            line.set_gid(f"{run.name}/{controller}/{axis}")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(f"{axis} [m]")
    ax.grid(alpha=0.3)
    ax.set_title(f"Position {axis} and reference")
    reference = Line2D([], [], **_REFERENCE_STYLE, label="reference")
    _legend_above(
        fig, [reference, *_controller_handles(_all_controllers(runs)), *_run_handles(runs)]
    )
    return fig


def _error(lane: pd.DataFrame, axis: str) -> np.ndarray:
    column = f"e_{axis}"
    if column in lane:
        return np.abs(lane[column].to_numpy(dtype=float))
    return np.abs(lane[axis].to_numpy(dtype=float) - lane[f"{axis}_ref"].to_numpy(dtype=float))


def errors_figure(runs: Sequence[RunData]) -> Figure:
    """Tracking errors |e_x|, |e_y|, |e_z| [m] over time, controllers overlaid, per axis.

    An axis is logarithmic when its errors span two decades or more (zeros are then not
    drawn, which the log scale cannot show).
    """
    runs = _runs_with_timeseries(runs)
    fig = Figure(figsize=(8.0, 7.0), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    for ax, axis in zip(axes, "xyz", strict=True):
        values = []
        for i, run in enumerate(runs):
            for controller in run.controllers:
                lane = _lane(run, controller)
                error = _error(lane, axis)
                values.append(error)
                (line,) = ax.plot(
                    lane["t"],
                    error,
                    color=controller_color(controller),
                    ls=_RUN_STYLES[i % len(_RUN_STYLES)],
                    lw=1.0,
                )
                line.set_gid(f"{run.name}/{controller}/e_{axis}")
        log = _spans_decades(np.concatenate(values)) if values else False
        if log:
            ax.set_yscale("log")
        ax.set_ylabel(f"|e_{axis}| [m]" + (", log" if log else ""))
        ax.grid(alpha=0.3, which="both" if log else "major")
    axes[0].set_title("Tracking error |position - reference|")
    axes[-1].set_xlabel("time t [s]")
    _legend_above(fig, [*_controller_handles(_all_controllers(runs)), *_run_handles(runs)])
    return fig


def path_figure(runs: Sequence[RunData], view: str = "3d") -> Figure:
    """The flown path and the reference path, in 3-D (``view="3d"``) or from above ("top")."""
    runs = _runs_with_timeseries(runs)
    fig = Figure(figsize=(6.0, 5.4), layout="constrained")
    ax = fig.add_subplot(projection="3d" if view == "3d" else None)
    first = runs[0]
    lane = _lane(first, first.controllers[0])
    ref_xyz = [lane["x_ref"], lane["y_ref"]] + ([lane["z_ref"]] if view == "3d" else [])
    (ref,) = ax.plot(*ref_xyz, **_REFERENCE_STYLE)
    ref.set_gid(f"{first.name}/reference/path")
    for i, run in enumerate(runs):
        for controller in run.controllers:
            lane = _lane(run, controller)
            xyz = [lane["x"], lane["y"]] + ([lane["z"]] if view == "3d" else [])
            (line,) = ax.plot(
                *xyz,
                color=controller_color(controller),
                ls=_RUN_STYLES[i % len(_RUN_STYLES)],
                lw=1.2,
            )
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
    reference = Line2D([], [], **_REFERENCE_STYLE, label="reference")
    _legend_above(
        fig, [reference, *_controller_handles(_all_controllers(runs)), *_run_handles(runs)], 3
    )
    return fig


def inputs_figure(runs: Sequence[RunData]) -> Figure:
    r"""Control inputs :math:`u_1, u_\phi, u_\theta, u_\psi` over time, controllers overlaid.

    Where the table has the range of each decimation window (``<input>_min``, ``_max``), the
    light band is that range and the line its centre :math:`(\min + \max)/2`: sample-rate
    switching aliases the kept samples onto one side of the band (the FOSMC yaw torque's
    +-0.056 N m shows as a constant +0.056 or -0.056), while the centre stays at the level the
    switching chatters about. Without a range the line is the kept sample. Bands are drawn
    first, lines on top, so no band hides a signal; the y range covers both.
    """
    runs = _runs_with_timeseries(runs)
    fig = Figure(figsize=(8.0, 8.0), layout="constrained")
    axes = fig.subplots(len(_INPUTS), 1, sharex=True)
    centred = False
    for ax, (signal, ylabel) in zip(axes, _INPUTS, strict=True):
        for i, run in enumerate(runs):
            for controller in run.controllers:
                lane = _lane(run, controller)
                color = controller_color(controller)
                y = lane[signal].to_numpy(dtype=float)
                if f"{signal}_min" in lane:
                    low, high = lane[f"{signal}_min"], lane[f"{signal}_max"]
                    band = ax.fill_between(
                        lane["t"], low, high, color=color, alpha=0.18, lw=0, zorder=1
                    )
                    band.set_gid(f"{run.name}/{controller}/{signal}/range")
                    y = 0.5 * (low.to_numpy(dtype=float) + high.to_numpy(dtype=float))
                    centred = True
                (line,) = ax.plot(
                    lane["t"],
                    y,
                    color=color,
                    ls=_RUN_STYLES[i % len(_RUN_STYLES)],
                    lw=0.9,
                    zorder=3,
                )
                line.set_gid(f"{run.name}/{controller}/{signal}")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    what = "band: range over each decimation window, line: its centre" if centred else "samples"
    axes[0].set_title(f"Control inputs ({what})")
    axes[-1].set_xlabel("time t [s]")
    _legend_above(fig, [*_controller_handles(_all_controllers(runs)), *_run_handles(runs)])
    return fig


# -- sweeps ---------------------------------------------------------------------------------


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
    "seed": "-",
}


def _param_label(param: str) -> str:
    name = param.removeprefix("param_")
    return _with_unit(name, PARAMETER_UNITS.get(name.split(".")[-1], ""))


def sweep_figure(summary: pd.DataFrame, metric: str, param: str) -> Figure:
    """``metric`` vs ``param`` per controller, aggregating every other parameter.

    The line is the median over the rows sharing a value of ``param`` and the band their
    min-max range; rows whose ``status`` is not ``ok`` are left out. Used when more than two
    parameters vary (no map or interval figure applies).
    """
    rows = summary
    if "status" in rows:
        rows = rows[rows["status"].astype(str) == "ok"]
    fig = Figure(figsize=(6.5, 4.4), layout="constrained")
    ax = fig.add_subplot()
    for controller, group in rows.groupby("controller", sort=False):
        stats = group.groupby(param)[metric].agg(["median", "min", "max", "count"]).sort_index()
        x = stats.index.to_numpy(dtype=float)
        color = controller_color(str(controller))
        (line,) = ax.plot(x, stats["median"], marker="o", ms=3, color=color)
        line.set_gid(f"{controller}/{metric}/median")
        if (stats["count"] > 1).any():
            ax.fill_between(x, stats["min"], stats["max"], color=color, alpha=0.2, lw=0)
    log = _spans_decades(rows[metric])
    if log:
        ax.set_yscale("log")
    ax.set_xlabel(_param_label(param))
    ax.set_ylabel(_metric_label(metric, log))
    ax.set_title(f"{metric} vs {param.removeprefix('param_')} (median, min-max band)")
    ax.grid(alpha=0.3)
    _legend_above(fig, _controller_handles([str(c) for c in rows["controller"].unique()]))
    return fig


def _statistics_of(run: RunData) -> pd.DataFrame:
    """``statistics.parquet``, or the same table computed from the summary if absent."""
    if run.statistics is not None:
        return run.statistics
    from ..experiments.statistics import describe

    return describe(run.summary, run.group_columns)


def trend_figure(run: RunData, metric: str, param: str) -> Figure:
    """Mean of ``metric`` [unit] per value of ``param`` per controller, with its 95 % interval.

    Drawn from ``statistics.parquet``; with one run per point the mean is the value and no
    interval exists.
    """
    stats = _statistics_of(run)
    rows = stats[stats["metric"] == metric]
    fig = Figure(figsize=(6.5, 4.4), layout="constrained")
    ax = fig.add_subplot()
    repeats = int(rows["n_runs"].max()) if len(rows) else 0
    for controller in run.controllers:
        group = rows[rows["controller"] == controller].sort_values(param)
        if group.empty:
            continue
        x = group[param].to_numpy(dtype=float)
        color = controller_color(controller)
        (line,) = ax.plot(x, group["mean"], marker="o", ms=3, color=color, lw=1.3)
        line.set_gid(f"{controller}/{metric}/mean")
        if repeats > 1:
            band = ax.fill_between(
                x, group["ci_low"], group["ci_high"], color=color, alpha=0.2, lw=0
            )
            band.set_gid(f"{controller}/{metric}/ci")
    values = pd.concat([rows["mean"], rows["ci_low"], rows["ci_high"]])
    log = _spans_decades(values)
    if log:
        ax.set_yscale("log")
    ax.set_xlabel(_param_label(param))
    ax.set_ylabel(_metric_label(metric, log))
    what = f"mean of {repeats} runs, 95 % t interval" if repeats > 1 else "one run per point"
    ax.set_title(f"{run.name}: {metric} vs {param.removeprefix('param_')} ({what})")
    ax.grid(alpha=0.3, which="both" if log else "major")
    _legend_above(fig, _controller_handles(run.controllers))
    return fig


def map_figure(run: RunData, metric: str, row_param: str, col_param: str) -> Figure:
    """Heat maps of ``metric`` over two parameters, one panel per controller, shared scale.

    Each cell is the mean over a point's repeats (``statistics.parquet``); cells without a
    value (diverged or not finite) are hatched grey. The colour scale is logarithmic when the
    values span two decades or more; it is the same for every panel and says so.
    """
    stats = _statistics_of(run)
    rows = stats[stats["metric"] == metric]
    controllers = [c for c in run.controllers if c in set(rows["controller"])]
    y_values = np.sort(rows[row_param].unique().astype(float))
    x_values = np.sort(rows[col_param].unique().astype(float))
    grids = {}
    for controller in controllers:
        table = rows[rows["controller"] == controller].pivot_table(
            index=row_param, columns=col_param, values="mean", dropna=False, aggfunc="first"
        )
        grids[controller] = table.reindex(index=y_values, columns=x_values).to_numpy(dtype=float)
    every = np.concatenate([g.ravel() for g in grids.values()]) if grids else np.array([])
    finite = every[np.isfinite(every)]
    log = _spans_decades(finite) and finite.min() > 0
    if log:
        norm: Normalize = LogNorm(vmin=finite.min(), vmax=finite.max())
    else:
        low, high = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
        norm = Normalize(vmin=low, vmax=high if high > low else low + 1.0)
    n = max(1, len(controllers))
    fig = Figure(figsize=(min(4.3 * n + 1.2, 12.0), 4.4), layout="constrained")
    axes = fig.subplots(1, n, squeeze=False, sharey=True)[0]
    mesh = None
    for ax, controller in zip(axes, controllers, strict=True):
        grid = grids[controller]
        ax.set_facecolor("0.85")  # cells without a value show the background, hatched
        ax.add_patch(
            matplotlib.patches.Rectangle(
                (0, 0), 1, 1, transform=ax.transAxes, hatch="//", fill=False, color="0.6", lw=0
            )
        )
        mesh = ax.pcolormesh(
            _edges(x_values), _edges(y_values), np.ma.masked_invalid(grid), norm=norm,
            cmap="viridis", shading="flat",
        )  # fmt: skip
        mesh.set_gid(f"{controller}/{metric}/map")
        missing = int(np.sum(~np.isfinite(grid)))
        title = controller + (f" ({missing} cells without a value)" if missing else "")
        ax.set_title(title, color=controller_color(controller))
        ax.set_xlabel(_param_label(col_param))
    axes[0].set_ylabel(_param_label(row_param))
    if mesh is not None:
        bar = fig.colorbar(mesh, ax=list(axes), shrink=0.95)
        scale = "log scale" if log else "linear scale"
        bar.set_label(f"{_with_unit(metric, metric_unit(metric))}, {scale} shared by all panels")
    fig.suptitle(f"{run.name}: {metric} over {row_param.removeprefix('param_')} x "
                 f"{col_param.removeprefix('param_')}")  # fmt: skip
    return fig


def _edges(centres: np.ndarray) -> np.ndarray:
    """Cell edges around sorted centres (midpoints; the ends mirrored)."""
    if centres.size == 1:
        return np.array([centres[0] - 0.5, centres[0] + 0.5])
    mid = 0.5 * (centres[1:] + centres[:-1])
    return np.concatenate([[2 * centres[0] - mid[0]], mid, [2 * centres[-1] - mid[-1]]])


def distribution_figure(run: RunData, metric: str) -> Figure:
    """Distribution of ``metric`` over the Monte Carlo draws, one box and violin per controller.

    Box: quartiles and median; whiskers: the 5 and 95 % percentiles; white dot: the mean.
    Values of diverged runs and non-finite values are left out and counted in the title.
    """
    summary = run.summary
    diverged = summary["diverged"].to_numpy(dtype=bool) if "diverged" in summary else None
    data, labels, excluded = [], [], []
    for controller in run.controllers:
        rows = summary["controller"].astype(str) == controller
        values = summary.loc[rows, metric].to_numpy(dtype=float)
        keep = np.isfinite(values)
        if diverged is not None:
            keep &= ~diverged[rows.to_numpy()]
        data.append(values[keep])
        labels.append(controller)
        excluded.append(int((~keep).sum()))
    log = _spans_decades(np.concatenate(data)) and all(np.all(d > 0) for d in data if d.size)
    fig = Figure(figsize=(max(4.5, 1.6 * len(labels) + 2.0), 4.6), layout="constrained")
    ax = fig.add_subplot()
    shown = [d if not log else np.log10(d) for d in data]
    positions = np.arange(1, len(labels) + 1)
    present = [i for i, d in enumerate(shown) if d.size]
    if present:
        violins = ax.violinplot(
            [shown[i] for i in present], positions=positions[present], showextrema=False,
            widths=0.8,
        )  # fmt: skip
        for i, body in zip(present, violins["bodies"], strict=True):
            body.set_facecolor(controller_color(labels[i]))
            body.set_alpha(0.25)
        boxes = ax.boxplot(
            [shown[i] for i in present], positions=positions[present], whis=(5, 95),
            widths=0.25, showfliers=False, patch_artist=True, showmeans=True,
            meanprops={"marker": "o", "markerfacecolor": "white", "markeredgecolor": "black"},
            medianprops={"color": "black"},
        )  # fmt: skip
        for i, box, median in zip(present, boxes["boxes"], boxes["medians"], strict=True):
            box.set_facecolor(controller_color(labels[i]))
            box.set_gid(f"{labels[i]}/{metric}/box")
            median.set_gid(f"{labels[i]}/{metric}/median")
        for i, mean in zip(present, boxes["means"], strict=True):
            mean.set_gid(f"{labels[i]}/{metric}/mean")
    ax.set_xticks(positions, labels)
    for tick, label in zip(ax.get_xticklabels(), labels, strict=True):
        tick.set_color(controller_color(label))
    unit = metric_unit(metric)
    ax.set_ylabel(f"log10({_with_unit(metric, unit)})" if log else _metric_label(metric))
    n = [d.size for d in data]
    counts = ", ".join(
        f"{label}: n = {k}" + (f", {e} left out" if e else "")
        for label, k, e in zip(labels, n, excluded, strict=True)
    )
    ax.set_title(f"{run.name}: {metric}\n{counts}", fontsize="medium")
    ax.grid(alpha=0.3, axis="y")
    return fig


def scatter_figure(run: RunData, metric: str, param: str) -> Figure:
    """Each draw's ``metric`` against the drawn parameter ``param``, controllers overlaid."""
    summary = run.summary
    fig = Figure(figsize=(6.5, 4.4), layout="constrained")
    ax = fig.add_subplot()
    for controller in run.controllers:
        rows = summary[summary["controller"].astype(str) == controller]
        points = ax.scatter(
            rows[param], rows[metric], s=6, alpha=0.5, color=controller_color(controller), lw=0
        )
        points.set_gid(f"{controller}/{metric}/{param}")
    log = _spans_decades(summary[metric])
    if log:
        ax.set_yscale("log")
    ax.set_xlabel(_param_label(param))
    ax.set_ylabel(_metric_label(metric, log))
    ax.set_title(f"{run.name}: {metric} of each draw vs {param.removeprefix('param_')}")
    ax.grid(alpha=0.3, which="both" if log else "major")
    _legend_above(fig, _controller_handles(run.controllers))
    return fig


def paired_figure(run: RunData, metrics: Sequence[str]) -> Figure:
    """Paired differences A - B: mean and 95 % t interval per pair, one panel per metric."""
    assert run.paired is not None
    table = run.paired[run.paired["metric"].isin(metrics)]
    metrics = [m for m in metrics if m in set(table["metric"])]
    pairs = list(dict.fromkeys(table["pair"]))
    fig = Figure(figsize=(8.0, 1.0 + 0.45 * len(pairs) * len(metrics) + 0.6 * len(metrics)),
                 layout="constrained")  # fmt: skip
    axes = fig.subplots(len(metrics), 1, squeeze=False)[:, 0]
    for ax, metric in zip(axes, metrics, strict=True):
        rows = table[table["metric"] == metric].set_index("pair").reindex(pairs)
        y = np.arange(len(pairs))[::-1]
        mean = rows["mean_diff"].to_numpy(dtype=float)
        low = rows["ci_low"].to_numpy(dtype=float)
        high = rows["ci_high"].to_numpy(dtype=float)
        for k, pair in enumerate(pairs):
            color = controller_color(str(rows["a"].iloc[k]))
            bars = ax.errorbar(
                mean[k], y[k], xerr=[[mean[k] - low[k]], [high[k] - mean[k]]], fmt="o",
                color=color, capsize=4, ms=5,
            )  # fmt: skip
            bars.lines[0].set_gid(f"{pair}/{metric}/mean")
            bars.lines[2][0].set_gid(f"{pair}/{metric}/ci")
            n, total = rows["n"].iloc[k], rows["n_pairs"].iloc[k]
            note = f"n = {n}" + (f" of {total}" if n != total else "")
            ax.annotate(
                note, (1.0, y[k]), xycoords=("axes fraction", "data"), xytext=(4, 0),
                textcoords="offset points", va="center", fontsize="x-small",
            )  # fmt: skip
        ax.axvline(0.0, color="0.4", lw=0.8, ls="--")
        ax.set_yticks(y, [p.replace("-", " - ", 1) for p in pairs])
        ax.set_ylim(-0.7, len(pairs) - 0.3)
        ax.set_xlabel(f"difference A - B of {_with_unit(metric, metric_unit(metric))}")
        ax.grid(alpha=0.3, axis="x")
    fig.suptitle(f"{run.name}: paired differences A - B on the same draws\n"
                 "(mean and 95 % t interval; n = pairs used)", fontsize="medium")  # fmt: skip
    return fig


# -- choosing and saving --------------------------------------------------------------------


def _chosen_metrics(summary: pd.DataFrame, metrics: Sequence[str] | None) -> list[str]:
    from ..experiments.statistics import metric_columns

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
    from ..foundation.storage import atomic_write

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
