"""Chunks of a batch: points grouped under a memory budget, each simulated as one batch."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ..plant.model import INPUT_NAMES, STATE_NAMES
from ..schema import Scenario
from ..simulation.batch import BatchSimulation, bytes_per_lane, summarize

__all__ = ["DEFAULT_MAX_MEMORY"]


DEFAULT_MAX_MEMORY = 2 * 1024**3  # bytes; leaves room for two chunks in flight on 8 GiB


def plan_chunks(
    scenarios: Sequence[Scenario], max_memory: int, max_points: int | None = None
) -> list[list[int]]:
    """Split point indices into chunks: compatible time grids, and within the memory budget.

    Points of one chunk share duration, dt, substeps and fractional method (one batch must);
    a chunk never exceeds ``max_memory`` by :func:`bytes_per_lane`, except that a single point
    always makes a chunk.
    """
    groups: dict[str, list[int]] = {}
    for i, s in enumerate(scenarios):
        key = json.dumps([s.duration, s.dt, s.substeps, s.fractional.model_dump()])
        groups.setdefault(key, []).append(i)
    chunks: list[list[int]] = []
    for members in groups.values():
        current: list[int] = []
        used = 0
        for i in members:
            cost = sum(bytes_per_lane(scenarios[i], c.type) for c in scenarios[i].controllers)
            full = max_points is not None and len(current) >= max_points
            if current and (used + cost > max_memory or full):
                chunks.append(current)
                current, used = [], 0
            current.append(i)
            used += cost
        if current:
            chunks.append(current)
    return chunks


def run_chunk(
    scenarios: list[dict[str, Any]],
    decimation: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame | None, float]:
    """Simulate one chunk as one batch: (summary rows, decimated time series or None, seconds).

    Takes and returns plain data so it can run in another process or on a Dask worker.
    """
    start = time.perf_counter()
    batch = [Scenario.model_validate(s) for s in scenarios]
    sim = BatchSimulation(batch)
    records = sim.run(progress)
    # Which time loop ran (numpy or numba) goes with the rows, for the manifest and report.
    summary = summarize(sim, records).assign(backend=sim.backend)
    series = None if decimation is None else _timeseries(sim, records, decimation)
    return summary, series, time.perf_counter() - start


def _timeseries(sim: BatchSimulation, records: dict, decimation: int) -> pd.DataFrame:
    """Long table of states, inputs and position references, every ``decimation`` steps."""
    keep = np.arange(0, sim.n_steps + 1, decimation)
    n_lanes, n_keep = len(sim.lanes), keep.size
    cols: dict[str, Any] = {
        "run_index": np.repeat([lane.run for lane in sim.lanes], n_keep),
        "controller": np.repeat(
            [sim.scenarios[ln.run].controllers[ln.controller].name for ln in sim.lanes], n_keep
        ),
        "step": np.tile(keep, n_lanes),
        "t": np.tile(sim.t[keep], n_lanes),
    }
    states = records["states"][keep].transpose(1, 0, 2).reshape(-1, 12)
    inputs = records["inputs"][keep].transpose(1, 0, 2).reshape(-1, 4)
    ref = sim.ref_pos[keep][:, sim.traj_of_lane].transpose(1, 0, 2).reshape(-1, 3)
    for j, name in enumerate(STATE_NAMES):
        cols[name] = states[:, j]
    for j, name in enumerate(INPUT_NAMES):
        cols[name] = inputs[:, j]
    for j, name in enumerate(("x_ref", "y_ref", "z_ref")):
        cols[name] = ref[:, j]
    if sim.wind_series is not None:
        # The wind each lane flew [m/s]: shows that points with one seed share it (CRN).
        runs = np.array([lane.run for lane in sim.lanes])
        wind = sim.wind_series[keep][:, runs].transpose(1, 0, 2).reshape(-1, 3)
        for j, name in enumerate(("wind_x", "wind_y", "wind_z")):
            cols[name] = wind[:, j]
    return pd.DataFrame(cols)
