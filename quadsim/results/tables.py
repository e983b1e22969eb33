"""Reading result tables: ``summary.parquet`` of run and sweep folders, or one clear error.

The readers of :mod:`quadsim.results`, :mod:`quadsim.gate` and the report share these: a
missing folder, a folder without tables or an unreadable Parquet file is a
:class:`ResultsError` naming the path, never a traceback.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from ..foundation.errors import FieldProblem, InputError

__all__ = ["ResultsError", "check_results_folder", "load_summaries", "read_parquet"]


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
