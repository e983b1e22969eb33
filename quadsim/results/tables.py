"""Reading result tables: ``summary.parquet`` of run and sweep folders, or one clear error.

The readers of :mod:`quadsim.results`, :mod:`quadsim.gate` and the report share these: a
missing folder, a folder without tables or an unreadable Parquet file is a
:class:`ResultsError` naming the path, never a traceback.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..foundation.errors import FieldProblem, InputError
from ..foundation.files import load_yaml_file
from ..simulation.columns import param_columns

__all__ = [
    "ResultsError",
    "RunData",
    "check_results_folder",
    "load_run",
    "load_summaries",
    "read_parquet",
]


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


def read_parquet(path: Path) -> pd.DataFrame:
    """Read a Parquet file quadsim wrote; a truncated or corrupt one gives one clear error.

    Raises
    ------
    ResultsError
        Naming the file, with the reader's reason.
    """
    try:
        return pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises several types (ArrowInvalid, OSError, ...)
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        problem = FieldProblem(
            "",
            f"not a readable Parquet file ({reason})",
            "the file as quadsim wrote it: re-run the scenario or sweep to rewrite it",
        )
        raise ResultsError(str(path), [problem]) from None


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
        mass_label(summary, name),
        summary,
        timeseries,
        scenario or {},
        manifest,
        _read_parquet(folder / "statistics.parquet"),
        _read_parquet(folder / "paired.parquet"),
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
