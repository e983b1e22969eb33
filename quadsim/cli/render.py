"""What the command line prints: metric tables, divergences, comparisons, statistics."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import typer
from rich.table import Table

from ..simulation.columns import HEADLINE_METRICS, OPTIONAL_METRICS
from .app import console

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["MAX_DIVERGED_LISTED", "metrics_table", "report_divergence"]


def format_value(value) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        return f"{value:.4g}"
    return str(value)


def column_values(summary, name: str) -> list:
    """Column ``name`` of a summary as Python values; ``summary`` is a frame or a dict of
    columns (:attr:`quadsim.simulation.batch.SimulationResult.summary_columns`)."""
    column = summary[name]
    return column.tolist() if hasattr(column, "tolist") else list(column)


def metrics_table(summary, title: str) -> Table:
    """Headline metrics, one column per controller (and run); ``summary`` as in
    :func:`column_values`."""
    table = Table(title=title)
    table.add_column("metric")
    controllers, run_ids = column_values(summary, "controller"), column_values(summary, "run_id")
    labels = (
        controllers
        if len(set(run_ids)) == 1
        else [f"{c}@{r}" for c, r in zip(controllers, run_ids, strict=True)]
    )
    for label in labels:
        table.add_column(label, justify="right")
    for metric in HEADLINE_METRICS:
        if metric not in summary:
            continue
        values = column_values(summary, metric)
        if metric in OPTIONAL_METRICS and all(v is None or v != v for v in values):  # all NaN
            continue
        table.add_row(metric, *(format_value(v) for v in values))
    return table


#: At most this many diverged lanes are listed one by one.
MAX_DIVERGED_LISTED = 20


def report_divergence(summary, label, fail: bool) -> None:
    """List the diverged lanes with their divergence times; exit 1 if ``fail`` and any did.

    ``summary`` is as in :func:`column_values`; ``label(row)`` names a row of it (a dict: scenario
    or sweep point, controller).
    """
    diverged = [bool(v) for v in column_values(summary, "diverged")]
    rows = [i for i, d in enumerate(diverged) if d]
    if not rows:
        return
    console.print(f"[bold red]diverged[/]: {len(rows)} of {len(diverged)} run(s)")
    columns = {name: column_values(summary, name) for name in summary.keys()}  # noqa: SIM118  (a frame's keys are its columns)
    for i in rows[:MAX_DIVERGED_LISTED]:
        row = {name: values[i] for name, values in columns.items()}
        t = format_value(float(row.get("t_diverged", math.nan)))
        console.print(f"  {label(row)} at t = {t} s", markup=False)
    if len(rows) > MAX_DIVERGED_LISTED:
        console.print(
            f"  ... and {len(rows) - MAX_DIVERGED_LISTED} more (summary.parquet: diverged, "
            "t_diverged)"
        )
    if fail:
        raise typer.Exit(code=1)


def print_comparison(outcome) -> None:
    moved = [c for c in outcome.tolerance_checks if not c["ok"]]
    if moved:
        table = Table(title="metrics beyond tolerance")
        for col in ("case", "controller", "metric", "baseline", "current", "allowed"):
            table.add_column(col, justify="right" if col in ("baseline", "current") else "left")
        for c in moved:
            allowed = f"±({format_value(c['abs_tol'])} + {format_value(c['rel_tol'])}·|b|)"
            table.add_row(
                c["case"],
                c["controller"],
                c["metric"],
                format_value(c["baseline"]),
                format_value(c["current"]),
                allowed,
            )
        console.print(table)
    if outcome.rule_checks:
        table = Table(title="relation rules")
        for col in ("rule", "case", "left", "right", "holds"):
            table.add_column(col, justify="right" if col in ("left", "right") else "left")
        for c in outcome.rule_checks:
            table.add_row(
                c["rule"],
                c["case"],
                format_value(c["left"]),
                format_value(c["right"]),
                "[green]yes[/]" if c["holds"] else "[red]NO[/]",
            )
        console.print(table)
    for m in outcome.missing:
        console.print(f"[red]missing[/]: {m['case']}/{m['controller']}: {m['problem']}")
    for n in outcome.new:
        console.print(f"new (not in baseline): {n['case']}/{n['controller']}")
    n_tol = len(outcome.tolerance_checks)
    verdict = "[green]PASS[/]" if outcome.ok else "[red]FAIL[/]"
    console.print(
        f"{verdict}: {n_tol - len(moved)}/{n_tol} metrics within tolerance, "
        f"{sum(c['holds'] for c in outcome.rule_checks)}/{len(outcome.rule_checks)} rules hold"
    )


def _g(value: float) -> str:
    return "-" if value is None or math.isnan(value) else f"{value:.3g}"


def _interval(low: float, high: float) -> str:
    return "-" if math.isnan(low) else f"[{_g(low)}, {_g(high)}]"


def _metric_label(metric: str, unit: str) -> str:
    return f"{metric} [{unit}]" if unit and unit != "-" else metric


def print_statistics(name: str, statistics, metrics) -> None:
    """The headline of statistics.parquet and paired.parquet, when points repeat."""
    from ..experiments.statistics import headline

    table, pairs = headline(statistics, metrics)
    if table.empty or table["n_runs"].max() < 2:
        return  # one run per group: the tables above are the whole story
    by = [c.removeprefix("param_") for c in statistics.by]
    view = Table(title=f"{name}: statistics over repeats (statistics.parquet)")
    columns = (*by, "controller", "metric", "n (div./NaN)", "mean", "95 % t CI", "p5 / p50 / p95")
    for column in columns:
        view.add_column(column, justify="right")
    for d in table.to_dict("records"):
        view.add_row(
            *(format_value(d[c]) for c in statistics.by),
            str(d["controller"]),
            _metric_label(d["metric"], d["unit"]),
            f"{d['n']} ({d['n_diverged']}/{d['n_missing']})",
            _g(d["mean"]),
            _interval(d["ci_low"], d["ci_high"]),
            " / ".join(_g(d[f"p{q}"]) for q in (5, 50, 95)),
        )
    console.print(view)
    if pairs.empty:
        return
    view = Table(title=f"{name}: paired A - B on the same points (paired.parquet)")
    for column in (*by, "A - B", "metric", "n (excl.)", "mean diff", "95 % t CI"):
        view.add_column(column, justify="right")
    for column in ("p t / Wilcoxon", "A < B"):
        view.add_column(column, justify="right")
    for d in pairs.to_dict("records"):
        view.add_row(
            *(format_value(d[c]) for c in statistics.by),
            f"{d['a']} - {d['b']}",
            _metric_label(d["metric"], d["unit"]),
            f"{d['n']} ({d['n_pairs'] - d['n']})",
            _g(d["mean_diff"]),
            _interval(d["ci_low"], d["ci_high"]),
            f"{_g(d['p_ttest'])} / {_g(d['p_wilcoxon'])}",
            "-" if math.isnan(d["fraction_a_lower"]) else f"{d['fraction_a_lower']:.0%}",
        )
    console.print(view)


def headline(summary: pd.DataFrame, metrics: Sequence[str], max_rows: int = 30) -> pd.DataFrame:
    """Metrics vs parameters, one row per point and controller (points thinned to max_rows)."""
    import numpy as np

    params = [c for c in summary.columns if c.startswith("param_")]
    points = summary["point"].unique()
    if len(points) > max_rows:
        points = points[np.unique(np.linspace(0, len(points) - 1, max_rows).round().astype(int))]
    rows = summary[summary["point"].isin(points)]
    return rows[["controller", "point", *params, *metrics]].reset_index(drop=True)
