"""Cases of the gate: result rows keyed by (case, controller), a case being a scenario or a
sweep point ``scenario[name=value, ...]``; and the gate's input error.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ..foundation.errors import FieldProblem, InputError
from ..simulation.columns import PARAM_PREFIX, param_columns

__all__ = ["CompareError"]


class CompareError(InputError):
    """Unusable input to a comparison: every problem found, with what is allowed."""

    heading = "cannot compare"


def _case_key(row: Mapping[str, Any], params: Sequence[str]) -> str:
    """``scenario`` or ``scenario[mass=3, seed=1]`` for a sweep point."""
    if not params:
        return str(row["scenario"])
    inner = ", ".join(f"{p[len(PARAM_PREFIX) :]}={_plain(row[p])}" for p in params)
    return f"{row['scenario']}[{inner}]"


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def _index(summary: pd.DataFrame) -> dict[tuple[str, str], pd.Series]:
    """Rows keyed by (case, controller); a key that occurs twice is ambiguous."""
    params = param_columns(summary)
    rows: dict[tuple[str, str], pd.Series] = {}
    duplicates: set[tuple[str, str]] = set()
    for _, row in summary.iterrows():
        key = (_case_key(row, params), str(row["controller"]))
        if key in rows:
            duplicates.add(key)
        rows[key] = row
    if duplicates:
        raise CompareError(
            "results",
            [
                FieldProblem(
                    f"{case}/{ctrl}",
                    "several result rows for one case and controller",
                    "one results folder per scenario (remove stale copies)",
                )
                for case, ctrl in sorted(duplicates)
            ],
        )
    return rows
