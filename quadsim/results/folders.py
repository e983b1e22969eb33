"""A run's results folder: its tables, the resolved scenario and the manifest."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from ..foundation.storage import publish_folder, write_columns, write_json, write_text
from ..schema.overrides import header_lines
from ..simulation.provenance import provenance


def run_folder_name(scenario) -> str:
    """The name of a run's folder: ``<scenario name>-<fingerprint>`` (``.2``, ... appended if
    it exists: a run never overwrites results)."""
    return f"{scenario.name}-{scenario.fingerprint()}"


def write_run(result, out_dir: Path, overrides: list[dict[str, Any]] | None = None) -> Path:
    """Write a :class:`~quadsim.simulation.SimulationResult` of one scenario.

    Layout: ``out_dir/<name>-<fingerprint>/`` with ``timeseries.parquet``,
    ``summary.parquet``, ``manifest.json`` and the resolved ``scenario.yaml``.

    ``overrides`` are the ``--set`` items applied to the file
    (:mod:`quadsim.schema.overrides`); they are recorded in the manifest and as a comment
    heading ``scenario.yaml`` (whose values already include them).
    """
    scenario = result.scenarios[0]
    final = Path(out_dir) / run_folder_name(scenario)
    resolved = scenario.resolved()
    header = "".join(f"{line}\n" for line in header_lines(overrides or []))
    if header:
        header = "# Resolved scenario, with these command-line overrides applied:\n" + header

    def fill(folder: Path) -> None:
        write_columns(result.summary_columns, folder / "summary.parquet")
        if scenario.output.timeseries:
            write_columns(result.timeseries_columns, folder / "timeseries.parquet")
        write_text(header + yaml.safe_dump(resolved, sort_keys=False), folder / "scenario.yaml")
        write_json(
            {
                "kind": "run",
                "overrides": list(overrides or []),
                "scenario_name": scenario.name,
                "fingerprint": scenario.fingerprint(),
                "scenario": resolved,
                "wall_time_s": round(result.wall_time, 4),
                "backend": getattr(result, "backend", "numpy"),
                "n_steps": scenario.n_steps,
                "lanes": len(result.lanes),
                "files": sorted(
                    ["summary.parquet", "scenario.yaml", "manifest.json"]
                    + (["timeseries.parquet"] if scenario.output.timeseries else [])
                ),
                "provenance": provenance(),
            },
            folder / "manifest.json",
        )

    return publish_folder(final, fill)
