"""What the command line prints of a sweep: its chunk plan and its headline table."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from ..experiments.chunks import plan_chunks
from ..experiments.sweep import SweepPlan
from ..foundation.errors import FieldProblem, ScenarioError
from ..simulation.batch import bytes_per_lane

__all__ = ["chunk_plan_summary", "headline", "parse_param_option"]


def parse_param_option(text: str) -> tuple[str, str]:
    """``NAME=VALUES`` from the command line -> (name, values text)."""
    name, sep, values = text.partition("=")
    if not sep or not name.strip() or not values.strip():
        raise ScenarioError(
            "sweep", [FieldProblem(f"--param {text}", "expected NAME=VALUES, e.g. beta=0.3,0.5")]
        )
    return name.strip(), values.strip()


def chunk_plan_summary(plan: SweepPlan, max_memory: int, max_points: int | None) -> str:
    """One line: points, lanes, chunks and the estimated memory per chunk."""
    chunks = plan_chunks(plan.scenarios, max_memory, max_points)
    biggest = max(
        sum(
            bytes_per_lane(plan.scenarios[i], c.type)
            for i in ch
            for c in plan.scenarios[i].controllers
        )
        for ch in chunks
    )
    return (
        f"{plan.n_points} points x controllers = {plan.n_lanes} runs in {len(chunks)} chunk(s), "
        f"largest ~{biggest / 2**20:.0f} MiB (budget {max_memory / 2**20:.0f} MiB)"
    )


def headline(summary: pd.DataFrame, metrics: Sequence[str], max_rows: int = 30) -> pd.DataFrame:
    """Metrics vs parameters, one row per point and controller (points thinned to max_rows)."""
    params = [c for c in summary.columns if c.startswith("param_")]
    points = summary["point"].unique()
    if len(points) > max_rows:
        points = points[np.unique(np.linspace(0, len(points) - 1, max_rows).round().astype(int))]
    rows = summary[summary["point"].isin(points)]
    return rows[["controller", "point", *params, *metrics]].reset_index(drop=True)
