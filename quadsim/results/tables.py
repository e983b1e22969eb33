"""Reading result folders and tables, checked: the tables of run and sweep folders, or one
clear error.

The readers of :mod:`quadsim.results`, :mod:`quadsim.gate` and the report share these: a
missing folder, a folder without tables, an unreadable Parquet file, a table without the
columns its readers use (or with text where a metric should be, see
:mod:`quadsim.results.layout`) and a ``manifest.json`` that is empty, truncated or not a
run's or sweep's are each a :class:`ResultsError` naming the file, never a traceback.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..foundation.errors import FieldProblem, InputError
from ..foundation.files import decode_text, load_yaml_file, parse_json, read_bytes
from ..simulation.columns import PARAM_PREFIX, param_columns
from .layout import (
    PAIRED,
    RUN_SUMMARY,
    STATISTICS,
    SWEEP_SUMMARY,
    TIMESERIES,
    TableLayout,
    manifest_problems,
)

__all__ = [
    "ResultsError",
    "RunData",
    "check_results_folder",
    "load_run",
    "load_summaries",
    "read_manifest",
    "read_parquet",
    "summary_layout",
]


#: Largest manifest.json read [bytes]. quadsim writes it, so it is refused only to bound a
#: mistaken file: a sweep of MAX_POINTS (10^6) points, one chunk each, lists about 134 bytes
#: per chunk (130 MB); the user-file reader's 8 MiB would refuse a genuine large sweep's.
MANIFEST_MAX_BYTES = 256 * 2**20


class ResultsError(InputError):
    """A results folder that is missing or unreadable (for compare, plot and report alike)."""

    heading = "cannot read results"


def load_summaries(results: str | Path | Sequence[str | Path]) -> pd.DataFrame:
    """Read ``summary.parquet`` of one results folder, or of every results folder below one.

    Parameters
    ----------
    results : path or sequence of paths
        A folder holding ``summary.parquet`` (a run or a sweep), or a folder whose
        subfolders (at any depth) hold them.

    Returns
    -------
    pandas.DataFrame
        All rows, with a ``source`` column naming the folder each row came from.
    """
    paths = [Path(results)] if isinstance(results, str | Path) else [Path(p) for p in results]
    frames = []
    for root in paths:
        check_results_folder(root)
        direct = root / "summary.parquet"
        files = [direct] if direct.is_file() else sorted(root.rglob("summary.parquet"))
        files = [f for f in files if not any(part.startswith(".") for part in f.parts[-3:-1])]
        if not files:
            raise ResultsError(
                str(root),
                [FieldProblem("", "no summary.parquet here or below", "a results folder")],
            )
        for f in files:
            frame = read_parquet(f)
            check_table(frame, summary_layout(frame), f)
            frame["source"] = str(f.parent)
            frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def check_results_folder(folder: Path) -> None:
    """Refuse a results path that does not exist or is not a folder, saying which.

    Raises
    ------
    ResultsError
    """
    allowed = "a folder with summary.parquet, written by quadsim run or quadsim sweep"
    if not folder.exists():
        raise ResultsError(str(folder), [FieldProblem("", "does not exist", allowed)])
    if not folder.is_dir():
        raise ResultsError(str(folder), [FieldProblem("", "not a folder", allowed)])


def summary_layout(summary: pd.DataFrame, manifest: dict[str, Any] | None = None) -> TableLayout:
    """The layout of a summary: a sweep's (by its manifest, or its point and parameter
    columns) or a run's."""
    if (manifest or {}).get("kind") == "sweep" or "point" in summary.columns:
        return SWEEP_SUMMARY
    if any(str(c).startswith(PARAM_PREFIX) for c in summary.columns):
        return SWEEP_SUMMARY
    return RUN_SUMMARY


def check_table(frame: pd.DataFrame, layout: TableLayout, path: Path) -> pd.DataFrame:
    """Refuse a table that does not fit ``layout``, naming the file and the columns.

    Raises
    ------
    ResultsError
    """
    problems = layout.problems(frame)
    if problems:
        raise ResultsError(str(path), problems)
    return frame


def read_manifest(path: Path) -> dict[str, Any]:
    """A results folder's ``manifest.json``, checked to be a run's or a sweep's.

    Raises
    ------
    ResultsError
        Naming the file when it is not UTF-8 JSON (empty or truncated, say), not an object,
        of another kind (a tuning run's, a foreign file's), or has a field of the wrong type.
    """
    raw = read_bytes(path, ResultsError, "JSON", MANIFEST_MAX_BYTES)
    text = decode_text(raw, str(path), ResultsError, "JSON")
    if not text.strip():
        allowed = "the manifest.json quadsim wrote: re-run the scenario or sweep to rewrite it"
        raise ResultsError(str(path), [FieldProblem("", "is empty", allowed)])
    data = parse_json(text, str(path), ResultsError)
    problems = manifest_problems(data)
    if problems:
        raise ResultsError(str(path), problems)
    return data


def read_parquet(path: Path, layout: TableLayout | None = None) -> pd.DataFrame:
    """Read a Parquet file quadsim wrote; a truncated or corrupt one gives one clear error.

    Parameters
    ----------
    path : Path
    layout : TableLayout, optional
        The columns the table must hold (:mod:`quadsim.results.layout`).

    Raises
    ------
    ResultsError
        Naming the file, with the reader's reason, or the columns that do not fit ``layout``.
    """
    try:
        frame = pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises several types (ArrowInvalid, OSError, ...)
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        reason = reason if len(reason) <= 200 else reason[:197] + "..."
        problem = FieldProblem(
            "",
            f"not a readable Parquet file ({reason})",
            "the file as quadsim wrote it: re-run the scenario or sweep to rewrite it",
        )
        raise ResultsError(str(path), [problem]) from None
    return frame if layout is None else check_table(frame, layout, path)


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


def _read_parquet(path: Path, layout: TableLayout) -> pd.DataFrame | None:
    return read_parquet(path, layout) if path.is_file() else None


def load_run(folder: str | Path) -> RunData:
    """Read one results folder (a run or a sweep) written by quadsim."""
    folder = Path(folder)
    check_results_folder(folder)
    summary_path = folder / "summary.parquet"
    if not summary_path.is_file():
        raise ResultsError(
            str(folder), [FieldProblem("", "no summary.parquet", "a quadsim results folder")]
        )
    manifest_path = folder / "manifest.json"
    manifest = read_manifest(manifest_path) if manifest_path.is_file() else {}
    summary = read_parquet(summary_path)
    check_table(summary, summary_layout(summary, manifest), summary_path)
    timeseries = _read_parquet(folder / "timeseries.parquet", TIMESERIES)
    scenario_path = folder / "scenario.yaml"
    scenario = load_yaml_file(scenario_path, ResultsError) if scenario_path.is_file() else {}
    if manifest.get("kind") == "sweep":
        name = str(manifest["name"])  # a sweep is named after itself, not its base scenario
    else:
        name = str(summary["scenario"].iloc[0])
    return RunData(
        folder,
        name,
        mass_label(summary, name),
        summary,
        timeseries,
        scenario or {},
        manifest,
        _read_parquet(folder / "statistics.parquet", STATISTICS),
        _read_parquet(folder / "paired.parquet", PAIRED),
    )


def mass_label(summary: pd.DataFrame, name: str) -> str:
    if {"plant_mass", "design_mass"} <= set(summary.columns) and summary[
        "plant_mass"
    ].nunique() == 1:
        plant, design = float(summary["plant_mass"].iloc[0]), float(summary["design_mass"].iloc[0])
        if np.isclose(plant, design):
            return f"m = {plant:g} kg (exact)"
        return f"m = {plant:g} kg (design {design:g} kg)"
    return name
