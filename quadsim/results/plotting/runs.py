"""Figures of runs, from ``timeseries.parquet``: positions, tracking errors, paths, inputs."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from mpl_toolkits.mplot3d import Axes3D

from ...foundation.errors import FieldProblem
from ..tables import RunData
from .style import (
    INPUTS,
    REFERENCE_STYLE,
    RUN_STYLES,
    PlotError,
    controller_colors,
    controller_handles,
    legend_above,
    run_handles,
    spans_decades,
)

__all__ = ["errors_figure", "inputs_figure", "path_figure", "position_figure"]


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


def _colors(runs: Sequence[RunData]) -> dict[str, str]:
    """The controllers' colours, the same in every figure of these runs."""
    return controller_colors(r.summary for r in runs)


def position_figure(runs: Sequence[RunData], axis: str) -> Figure:
    """Position ``axis`` (x, y or z) [m] and its reference over time, controllers overlaid."""
    runs = _runs_with_timeseries(runs)
    colors = _colors(runs)
    fig = Figure(figsize=(8.0, 4.0), layout="constrained")
    ax = fig.add_subplot()
    reference_drawn = False
    for i, run in enumerate(runs):
        for controller in run.controllers:
            lane = _lane(run, controller)
            if not reference_drawn:
                (ref,) = ax.plot(lane["t"], lane[f"{axis}_ref"], **REFERENCE_STYLE)
                ref.set_gid(f"{run.name}/{controller}/{axis}_ref")
                reference_drawn = True
            (line,) = ax.plot(
                lane["t"],
                lane[axis],
                color=colors[controller],
                ls=RUN_STYLES[i % len(RUN_STYLES)],
                lw=1.3,
            )
            line.set_gid(f"{run.name}/{controller}/{axis}")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(f"{axis} [m]")
    ax.grid(alpha=0.3)
    ax.set_title(f"Position {axis} and reference")
    reference = Line2D([], [], **REFERENCE_STYLE, label="reference")
    legend_above(
        fig, [reference, *controller_handles(colors, _all_controllers(runs)), *run_handles(runs)]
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
    colors = _colors(runs)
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
                    color=colors[controller],
                    ls=RUN_STYLES[i % len(RUN_STYLES)],
                    lw=1.0,
                )
                line.set_gid(f"{run.name}/{controller}/e_{axis}")
        log = spans_decades(np.concatenate(values)) if values else False
        if log:
            ax.set_yscale("log")
        ax.set_ylabel(f"|e_{axis}| [m]" + (", log" if log else ""))
        ax.grid(alpha=0.3, which="both" if log else "major")
    axes[0].set_title("Tracking error |position - reference|")
    axes[-1].set_xlabel("time t [s]")
    legend_above(fig, [*controller_handles(colors, _all_controllers(runs)), *run_handles(runs)])
    return fig


def path_figure(runs: Sequence[RunData], view: str = "3d") -> Figure:
    """The flown path and the reference path, in 3-D (``view="3d"``) or from above ("top")."""
    runs = _runs_with_timeseries(runs)
    colors = _colors(runs)
    fig = Figure(figsize=(6.0, 5.4), layout="constrained")
    ax = fig.add_subplot(projection="3d" if view == "3d" else None)
    first = runs[0]
    lane = _lane(first, first.controllers[0])
    ref_xyz = [lane["x_ref"], lane["y_ref"]] + ([lane["z_ref"]] if view == "3d" else [])
    (ref,) = ax.plot(*ref_xyz, **REFERENCE_STYLE)
    ref.set_gid(f"{first.name}/reference/path")
    for i, run in enumerate(runs):
        for controller in run.controllers:
            lane = _lane(run, controller)
            xyz = [lane["x"], lane["y"]] + ([lane["z"]] if view == "3d" else [])
            (line,) = ax.plot(
                *xyz,
                color=colors[controller],
                ls=RUN_STYLES[i % len(RUN_STYLES)],
                lw=1.2,
            )
            line.set_gid(f"{run.name}/{controller}/path")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if view == "3d":
        assert isinstance(ax, Axes3D)  # add_subplot(projection="3d") made it
        ax.set_zlabel("z [m]")
        ax.set_title("Flown path (3-D)")
    else:
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        ax.set_title("Flown path, top view (x-y)")
    reference = Line2D([], [], **REFERENCE_STYLE, label="reference")
    legend_above(
        fig, [reference, *controller_handles(colors, _all_controllers(runs)), *run_handles(runs)], 3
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
    colors = _colors(runs)
    fig = Figure(figsize=(8.0, 8.0), layout="constrained")
    axes = fig.subplots(len(INPUTS), 1, sharex=True)
    centred = False
    for ax, (signal, ylabel) in zip(axes, INPUTS, strict=True):
        for i, run in enumerate(runs):
            for controller in run.controllers:
                lane = _lane(run, controller)
                color = colors[controller]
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
                    ls=RUN_STYLES[i % len(RUN_STYLES)],
                    lw=0.9,
                    zorder=3,
                )
                line.set_gid(f"{run.name}/{controller}/{signal}")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    what = "band: range over each decimation window, line: its centre" if centred else "samples"
    axes[0].set_title(f"Control inputs ({what})")
    axes[-1].set_xlabel("time t [s]")
    legend_above(fig, [*controller_handles(colors, _all_controllers(runs)), *run_handles(runs)])
    return fig
