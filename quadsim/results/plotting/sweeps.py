"""Figures of sweeps, from ``summary``, ``statistics`` and ``paired.parquet``: trends, maps,
distributions, draws and paired differences.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, cast

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.collections import PolyCollection
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure

from ...simulation.metrics import metric_unit
from ..tables import RunData
from .style import (
    controller_colors,
    controller_handles,
    legend_above,
    metric_label,
    param_label,
    run_scenario,
    spans_decades,
    with_unit,
)

__all__ = ["distribution_figure", "map_figure", "paired_figure", "sweep_figure", "trend_figure"]


def sweep_figure(summary: pd.DataFrame, metric: str, param: str, scenario: Any = None) -> Figure:
    """``metric`` vs ``param`` per controller, aggregating every other parameter.

    The line is the median over the rows sharing a value of ``param`` and the band their
    min-max range; rows whose ``status`` is not ``ok`` are left out. Used when more than two
    parameters vary (no map or interval figure applies). ``scenario`` (the sweep's base
    scenario) gives the parameter's unit.
    """
    colors = controller_colors([summary])
    rows = summary
    if "status" in rows:
        rows = rows[rows["status"].astype(str) == "ok"]
    fig = Figure(figsize=(6.5, 4.4), layout="constrained")
    ax = fig.add_subplot()
    for controller, group in rows.groupby("controller", sort=False):
        stats = group.groupby(param)[metric].agg(["median", "min", "max", "count"]).sort_index()
        x = stats.index.to_numpy(dtype=float)
        color = colors[str(controller)]
        (line,) = ax.plot(x, stats["median"], marker="o", ms=3, color=color)
        line.set_gid(f"{controller}/{metric}/median")
        if (stats["count"] > 1).any():
            ax.fill_between(x, stats["min"], stats["max"], color=color, alpha=0.2, lw=0)
    log = spans_decades(rows[metric])
    if log:
        ax.set_yscale("log")
    ax.set_xlabel(param_label(param, scenario))
    ax.set_ylabel(metric_label(metric, log))
    ax.set_title(f"{metric} vs {param.removeprefix('param_')} (median, min-max band)")
    ax.grid(alpha=0.3)
    legend_above(fig, controller_handles(colors, [str(c) for c in rows["controller"].unique()]))
    return fig


def _statistics_of(run: RunData) -> pd.DataFrame:
    """``statistics.parquet``, or the same table computed from the summary if absent."""
    if run.statistics is not None:
        return run.statistics
    from ...experiments.statistics import describe

    return describe(run.summary, run.group_columns)


def trend_figure(run: RunData, metric: str, param: str) -> Figure:
    """Mean of ``metric`` [unit] per value of ``param`` per controller, with its 95 % interval.

    Drawn from ``statistics.parquet``; with one run per point the mean is the value and no
    interval exists.
    """
    stats = _statistics_of(run)
    rows = stats[stats["metric"] == metric]
    colors = controller_colors([run.summary])
    fig = Figure(figsize=(6.5, 4.4), layout="constrained")
    ax = fig.add_subplot()
    repeats = int(rows["n_runs"].max()) if len(rows) else 0
    for controller in run.controllers:
        group = rows[rows["controller"] == controller].sort_values(param)
        if group.empty:
            continue
        x = group[param].to_numpy(dtype=float)
        color = colors[controller]
        (line,) = ax.plot(x, group["mean"], marker="o", ms=3, color=color, lw=1.3)
        line.set_gid(f"{controller}/{metric}/mean")
        if repeats > 1:
            band = ax.fill_between(
                x, group["ci_low"], group["ci_high"], color=color, alpha=0.2, lw=0
            )
            band.set_gid(f"{controller}/{metric}/ci")
    values = pd.concat([rows["mean"], rows["ci_low"], rows["ci_high"]])
    log = spans_decades(values)
    if log:
        ax.set_yscale("log")
    ax.set_xlabel(param_label(param, run_scenario(run)))
    ax.set_ylabel(metric_label(metric, log))
    what = f"mean of {repeats} runs, 95 % t interval" if repeats > 1 else "one run per point"
    ax.set_title(f"{run.name}: {metric} vs {param.removeprefix('param_')} ({what})")
    ax.grid(alpha=0.3, which="both" if log else "major")
    legend_above(fig, controller_handles(colors, run.controllers))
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
    colors = controller_colors([run.summary])
    scenario = run_scenario(run)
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
    log = spans_decades(finite) and finite.min() > 0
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
        ax.set_title(title, color=colors[controller])
        ax.set_xlabel(param_label(col_param, scenario))
    axes[0].set_ylabel(param_label(row_param, scenario))
    if mesh is not None:
        bar = fig.colorbar(mesh, ax=list(axes), shrink=0.95)
        scale = "log scale" if log else "linear scale"
        bar.set_label(f"{with_unit(metric, metric_unit(metric))}, {scale} shared by all panels")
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
    colors = controller_colors([summary])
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
    log = spans_decades(np.concatenate(data)) and all(np.all(d > 0) for d in data if d.size)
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
        # matplotlib's stubs type every value as one Collection; "bodies" is a list of them.
        bodies = cast(list[PolyCollection], violins["bodies"])
        for i, body in zip(present, bodies, strict=True):
            body.set_facecolor(colors[labels[i]])
            body.set_alpha(0.25)
        boxes = ax.boxplot(
            [shown[i] for i in present], positions=positions[present], whis=(5, 95),
            widths=0.25, showfliers=False, patch_artist=True, showmeans=True,
            meanprops={"marker": "o", "markerfacecolor": "white", "markeredgecolor": "black"},
            medianprops={"color": "black"},
        )  # fmt: skip
        for i, box, median in zip(present, boxes["boxes"], boxes["medians"], strict=True):
            box.set_facecolor(colors[labels[i]])
            box.set_gid(f"{labels[i]}/{metric}/box")
            median.set_gid(f"{labels[i]}/{metric}/median")
        for i, mean in zip(present, boxes["means"], strict=True):
            mean.set_gid(f"{labels[i]}/{metric}/mean")
    ax.set_xticks(positions, labels)
    for tick, label in zip(ax.get_xticklabels(), labels, strict=True):
        tick.set_color(colors[label])
    unit = metric_unit(metric)
    ax.set_ylabel(f"log10({with_unit(metric, unit)})" if log else metric_label(metric))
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
    colors = controller_colors([summary])
    fig = Figure(figsize=(6.5, 4.4), layout="constrained")
    ax = fig.add_subplot()
    for controller in run.controllers:
        rows = summary[summary["controller"].astype(str) == controller]
        points = ax.scatter(
            rows[param], rows[metric], s=6, alpha=0.5, color=colors[controller], lw=0
        )
        points.set_gid(f"{controller}/{metric}/{param}")
    log = spans_decades(summary[metric])
    if log:
        ax.set_yscale("log")
    ax.set_xlabel(param_label(param, run_scenario(run)))
    ax.set_ylabel(metric_label(metric, log))
    ax.set_title(f"{run.name}: {metric} of each draw vs {param.removeprefix('param_')}")
    ax.grid(alpha=0.3, which="both" if log else "major")
    legend_above(fig, controller_handles(colors, run.controllers))
    return fig


def paired_figure(run: RunData, metrics: Sequence[str]) -> Figure:
    """Paired differences A - B: mean and 95 % t interval per pair, one panel per metric."""
    assert run.paired is not None
    table = run.paired[run.paired["metric"].isin(metrics)]
    metrics = [m for m in metrics if m in set(table["metric"])]
    pairs = list(dict.fromkeys(table["pair"]))
    colors = controller_colors([run.summary])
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
            color = colors.get(str(rows["a"].iloc[k]), "0.3")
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
        ax.set_xlabel(f"difference A - B of {with_unit(metric, metric_unit(metric))}")
        ax.grid(alpha=0.3, axis="x")
    fig.suptitle(f"{run.name}: paired differences A - B on the same draws\n"
                 "(mean and 95 % t interval; n = pairs used)", fontsize="medium")  # fmt: skip
    return fig
