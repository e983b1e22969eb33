"""A self-contained HTML report of results folders: what ran, metrics with units, statistics.

The report is one file with no external references: figures are PNGs embedded as base64
``data:`` URIs, so it can be attached to a review or archived next to the results. It shows,
for every folder, the backend and the wall time; the headline metrics with their units (a
run: one column per controller; a sweep: its rows, thinned when long, its parameter columns
with the units their schema fields declare); for a sweep its
statistics (``statistics.parquet``, only where points repeat) and paired comparisons
(``paired.parquet``); the figures; the resolved scenario and the provenance. A sweep is titled
with its own name.
"""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from ..simulation.columns import OPTIONAL_METRICS, REPORT_METRICS, param_columns
from ..simulation.metrics import metric_unit

__all__ = ["REPORT_METRICS", "render_report", "write_report"]

#: Rows of a sweep's tables in the report before they are thinned.
MAX_ROWS = 40

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1150px; color: #222; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0 1.5em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th { background: #f3f3f3; } td:first-child, th:first-child { text-align: left; }
pre { background: #f7f7f7; padding: 0.8em; overflow-x: auto; font-size: 0.85em; }
img { max-width: 100%; display: block; margin: 0.5em 0 1.5em; }
p.note { color: #555; font-size: 0.9em; }
"""


def _number(value) -> str:
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, float | np.floating):
        return "-" if not np.isfinite(value) else f"{value:.4g}"
    return str(value)


def _html_table(frame: pd.DataFrame, index: bool = False) -> str:
    return frame.to_html(index=index, na_rep="-", formatters=None, float_format=_number)


def _label(metric: str) -> str:
    unit = metric_unit(metric)
    return f"{metric} [{unit}]" if unit else metric


def _metrics(summary: pd.DataFrame) -> list[str]:
    # Every headline metric, "-" where undefined (e.g. a settling time: not settled); only
    # metrics of absent hardware are left out.
    return [
        m
        for m in REPORT_METRICS
        if m in summary and (m not in OPTIONAL_METRICS or summary[m].notna().any())
    ]


def _thin(frame: pd.DataFrame, keys: Sequence[str], limit: int = MAX_ROWS) -> pd.DataFrame:
    """At most ``limit`` distinct ``keys`` (evenly spaced), all rows of each."""
    if not keys:
        return frame
    distinct = frame[list(keys)].drop_duplicates()
    if len(distinct) <= limit:
        return frame
    pick = np.unique(np.linspace(0, len(distinct) - 1, limit).round().astype(int))
    return frame.merge(distinct.iloc[pick], on=list(keys))


def _run_metrics(summary: pd.DataFrame) -> str:
    """Headline metrics with units, one column per controller (and run)."""
    metrics = _metrics(summary)
    labels = summary["controller"].astype(str)
    if summary["run_id"].nunique() > 1:
        # The scenario names, or the run ids when runs share a name (e.g. one file with --set).
        per_run = summary.drop_duplicates("run_id")
        unique = per_run["scenario"].nunique() == len(per_run)
        labels = labels + " @ " + summary["scenario" if unique else "run_id"].astype(str)
    table = summary[metrics].T
    table.columns = labels.tolist()
    table.index = [_label(m) for m in metrics]
    return _html_table(table, index=True)


def _param_headers(columns: Sequence[str], scenario: Any) -> dict[str, str]:
    """Parameter columns -> their names with the unit their schema field declares."""
    from .plotting.style import param_label

    return {p: param_label(p, scenario) for p in columns}


def _sweep_rows(summary: pd.DataFrame, scenario: Any = None) -> str:
    metrics = _metrics(summary)
    params = param_columns(summary)
    rows = _thin(summary, ["point"])
    table = rows[["point", *params, "controller", *metrics, "status"]].rename(
        columns={m: _label(m) for m in metrics} | _param_headers(params, scenario)
    )
    note = ""
    if len(rows) < len(summary):
        note = f'<p class="note">{rows["point"].nunique()} of {summary["point"].nunique()} '
        note += "points shown, evenly spaced; all are in summary.parquet.</p>"
    return note + _html_table(table)


def _statistics_table(
    stats: pd.DataFrame, metrics: Sequence[str], by: Sequence[str], scenario: Any = None
) -> str:
    rows = _thin(stats[stats["metric"].isin(metrics)], by, 12)
    headers = _param_headers(by, scenario)
    table = pd.DataFrame(
        {
            **{headers[p]: rows[p] for p in by},
            "controller": rows["controller"],
            "metric": [_label(m) for m in rows["metric"]],
            "runs": rows["n_runs"],
            "diverged": rows["n_diverged"],
            "not finite": rows["n_missing"],
            "n": rows["n"],
            "mean": rows["mean"],
            "95 % CI low": rows["ci_low"],
            "95 % CI high": rows["ci_high"],
            "std": rows["std"],
            "p5": rows["p5"],
            "p50": rows["p50"],
            "p95": rows["p95"],
        }
    )
    return _html_table(table)


def _paired_table(
    pairs: pd.DataFrame, metrics: Sequence[str], by: Sequence[str], scenario: Any = None
) -> str:
    rows = _thin(pairs[pairs["metric"].isin(metrics)], by, 12)
    headers = _param_headers(by, scenario)
    table = pd.DataFrame(
        {
            **{headers[p]: rows[p] for p in by},
            "A - B": rows["a"] + " - " + rows["b"],
            "metric": [_label(m) for m in rows["metric"]],
            "pairs": rows["n_pairs"],
            "A diverged": rows["n_diverged_a"],
            "B diverged": rows["n_diverged_b"],
            "not finite": rows["n_missing"],
            "n": rows["n"],
            "mean A": rows["mean_a"],
            "mean B": rows["mean_b"],
            "mean A - B": rows["mean_diff"],
            "95 % CI low": rows["ci_low"],
            "95 % CI high": rows["ci_high"],
            "p (paired t)": rows["p_ttest"],
            "p (Wilcoxon)": rows["p_wilcoxon"],
            "share A < B": rows["fraction_a_lower"],
        }
    )
    return _html_table(table)


def _facts(run) -> str:
    """Backend, wall time and size of one folder, from its manifest."""
    m = run.manifest
    facts = {"folder": str(run.folder), "kind": m.get("kind", "?")}
    if m.get("kind") == "sweep":
        facts["sweep"] = m.get("name", run.name)
        facts["base scenario"] = m.get("base_scenario", {}).get("name", "?")
        facts["points / runs"] = f"{m.get('n_points', '?')} / {m.get('n_lanes', '?')}"
        facts["control steps per run"] = ", ".join(map(str, m.get("n_steps", [])))
        facts["chunks"] = str(len(m.get("chunks", [])))
        facts["backend"] = m.get("backend", "not recorded")
        facts["wall time of the last invocation [s]"] = _number(m.get("wall_time_s", np.nan))
        facts["compute time of all chunks [s]"] = _number(m.get("chunk_time_s", np.nan))
        statistics = m.get("statistics", {})
        if statistics:
            facts["statistics grouped by"] = ", ".join(statistics.get("by", [])) or "(one group)"
            facts["interval"] = statistics.get("interval", "")
            facts["paired tests"] = ", ".join(statistics.get("paired_tests", []))
    else:
        facts["scenario"] = run.name
        facts["backend"] = m.get("backend", "not recorded")
        facts["wall time [s]"] = _number(m.get("wall_time_s", np.nan))
        facts["control steps"] = str(m.get("n_steps", "?"))
        facts["lanes (runs x controllers)"] = str(m.get("lanes", "?"))
        for override in m.get("overrides", []):
            facts.setdefault("overrides (--set)", "")
            facts["overrides (--set)"] += f"{override['set']}; "
    facts["git commit"] = str(m.get("provenance", {}).get("git_commit"))
    rows = "".join(
        f"<tr><td>{html.escape(k)}</td><td>{html.escape(str(v))}</td></tr>"
        for k, v in facts.items()
    )
    return f"<table>{rows}</table>"


def _figure_png(fig) -> str:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90, metadata={"Software": None})
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def render_report(folders: Sequence[str | Path], metrics: Sequence[str] | None = None) -> str:
    """The HTML text of a report on ``folders`` (runs or sweeps)."""
    from .plotting import load_run, make_figures
    from .plotting.style import run_scenario

    runs = [load_run(f) for f in folders]
    title = " vs ".join(dict.fromkeys(r.name for r in runs))
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>quadsim report: {html.escape(title)}</title>",
        f"<style>{_STYLE}</style></head><body>",
        f"<h1>quadsim report: {html.escape(title)}</h1>",
    ]
    plain = [r for r in runs if not r.is_sweep]
    if plain:
        parts.append("<h2>Runs</h2>")
        for run in plain:
            parts += [f"<h3>{html.escape(run.name)}</h3>", _facts(run)]
        parts += ["<h2>Metrics</h2>", _run_metrics(pd.concat([r.summary for r in plain]))]
    for run in runs:
        if not run.is_sweep:
            continue
        parts += [f"<h2>Sweep {html.escape(run.name)}</h2>", _facts(run)]
        headline = _metrics(run.summary)
        by = run.group_columns
        scenario = run_scenario(run)
        if run.statistics is not None and run.statistics["n_runs"].max() > 1:
            parts.append(
                "<h3>Statistics over repeats</h3><p class='note'>Per group of non-random "
                "parameters and controller; diverged and non-finite values are counted, not "
                "used. 95 % Student t interval of the mean; percentiles by linear "
                "interpolation. All metrics: statistics.parquet.</p>"
            )
            parts.append(_statistics_table(run.statistics, headline, by, scenario))
        if run.paired is not None and len(run.paired) and run.paired["n_pairs"].max() > 1:
            parts.append(
                "<h3>Paired comparisons</h3><p class='note'>Differences A - B on the same points "
                "(same draws, wind and noise); 95 % t interval of the mean difference, paired "
                "t test and Wilcoxon signed-rank test (scipy.stats). All metrics: "
                "paired.parquet.</p>"
            )
            parts.append(_paired_table(run.paired, headline, by, scenario))
        parts += ["<h3>Points</h3>", _sweep_rows(run.summary, scenario)]
    parts.append("<h2>Figures</h2>")
    for name, fig in make_figures(runs, metrics).items():
        parts.append(f"<h3>{html.escape(name)}</h3>")
        parts.append(
            f'<img alt="{html.escape(name)}" src="data:image/png;base64,{_figure_png(fig)}">'
        )
    for run in runs:
        parts.append(
            f"<h2>Scenario {html.escape(run.name)} "
            f"<small>({html.escape(str(run.folder))})</small></h2>"
        )
        scenario = run.scenario or run.manifest.get("base_scenario")
        if scenario:
            parts.append(f"<pre>{html.escape(yaml.safe_dump(scenario, sort_keys=False))}</pre>")
        provenance = run.manifest.get("provenance", {})
        if provenance:
            rows = "".join(
                f"<tr><td>{html.escape(str(k))}</td><td>{html.escape(str(v))}</td></tr>"
                for k, v in provenance.items()
            )
            parts.append(f"<h3>Provenance</h3><table>{rows}</table>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def write_report(
    folders: Sequence[str | Path],
    out: str | Path | None = None,
    metrics: Sequence[str] | None = None,
    *,
    replace: bool = False,
) -> Path:
    """Write the report (atomically) to ``out``, by default ``<first folder>/report.html``.

    The path is checked before anything is loaded or drawn: it must be a new file (or, with
    ``replace``, i.e. ``--overwrite``, an existing file) in a folder quadsim may write in, so
    a report never overwrites a file by accident (the run's own ``summary.parquet``, say).

    Raises
    ------
    StorageError
        For a path quadsim may not write (the CLI exits 2).
    ResultsError
        For a folder that is not a readable results folder.
    """
    from ..foundation.storage import check_output_files, write_text
    from .tables import check_results_folder

    for folder in folders:
        check_results_folder(Path(folder))
    path = Path(out) if out is not None else Path(folders[0]) / "report.html"
    check_output_files(
        path.parent, [path.name], "--out", replace=replace, how_to_replace="--overwrite"
    )
    write_text(render_report(folders, metrics), path, replace=replace)
    return path
