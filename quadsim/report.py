"""A self-contained HTML report of results folders: scenario, metrics, figures, provenance.

The report is one file with no external references: figures are PNGs embedded as base64
``data:`` URIs, so it can be attached to a review or archived next to the results.
"""

from __future__ import annotations

import base64
import html
import io
import json
from collections.abc import Sequence
from pathlib import Path

import pandas as pd
import yaml

from .compare import DEFAULT_METRICS, param_columns

__all__ = ["render_report", "write_report"]

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }
table { border-collapse: collapse; font-size: 0.9em; margin: 0.5em 0 1.5em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th { background: #f3f3f3; } td:first-child, th:first-child { text-align: left; }
pre { background: #f7f7f7; padding: 0.8em; overflow-x: auto; font-size: 0.85em; }
img { max-width: 100%; display: block; margin: 0.5em 0 1.5em; }
"""


def _metrics_table(summary: pd.DataFrame) -> str:
    """Headline metrics, one column per run and controller (all rows for a sweep)."""
    params = param_columns(summary)
    metrics = [m for m in DEFAULT_METRICS if m in summary]
    if params:
        return summary[["scenario", "controller", *params, *metrics]].to_html(
            index=False, float_format=lambda v: f"{v:.4g}", na_rep="-"
        )
    labels = summary["controller"].astype(str)
    if summary["run_id"].nunique() > 1:
        labels = labels + " @ " + summary["scenario"].astype(str)
    table = summary[metrics].T
    table.columns = labels.tolist()
    return table.to_html(float_format=lambda v: f"{v:.4g}", na_rep="-")


def _figure_png(fig) -> str:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=90, metadata={"Software": None})
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def render_report(folders: Sequence[str | Path]) -> str:
    """The HTML text of a report on ``folders`` (runs or sweeps)."""
    from .plotting import load_run, make_figures

    runs = [load_run(f) for f in folders]
    title = " vs ".join(r.name for r in runs)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>quadsim report: {html.escape(title)}</title>",
        f"<style>{_STYLE}</style></head><body>",
        f"<h1>quadsim report: {html.escape(title)}</h1>",
        "<h2>Metrics</h2>",
        _metrics_table(pd.concat([r.summary for r in runs], ignore_index=True)),
        "<h2>Figures</h2>",
    ]
    for name, fig in make_figures(runs).items():
        parts.append(f"<h3>{html.escape(name)}</h3>")
        parts.append(
            f'<img alt="{html.escape(name)}" src="data:image/png;base64,{_figure_png(fig)}">'
        )
    for run in runs:
        parts.append(
            f"<h2>Scenario {html.escape(run.name)} "
            f"<small>({html.escape(str(run.folder))})</small></h2>"
        )
        if run.scenario:
            parts.append(f"<pre>{html.escape(yaml.safe_dump(run.scenario, sort_keys=False))}</pre>")
        manifest_path = run.folder / "manifest.json"
        if manifest_path.is_file():
            manifest = json.loads(manifest_path.read_text())
            provenance = manifest.get("provenance", {})
            rows = "".join(
                f"<tr><td>{html.escape(str(k))}</td><td>{html.escape(str(v))}</td></tr>"
                for k, v in provenance.items()
            )
            parts.append(f"<h3>Provenance</h3><table>{rows}</table>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def write_report(folders: Sequence[str | Path], out: str | Path | None = None) -> Path:
    """Write the report (atomically) to ``out``, by default ``<first folder>/report.html``."""
    from .io import write_text

    path = Path(out) if out is not None else Path(folders[0]) / "report.html"
    write_text(render_report(folders), path)
    return path
