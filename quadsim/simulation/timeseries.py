"""The time-series table: each lane's kept samples, as its run's ``output`` asks.

Built from the series the loop kept (:mod:`quadsim.simulation.records`): every
``output.decimation``-th sample of the lanes whose scenario writes a time series, with the
extremes of the inputs over the samples each kept one stands for.

``sim`` is the :class:`~quadsim.simulation.batch.BatchSimulation` that ran (typed ``Any``
here: the batch module imports this one).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..plant.model import INPUT_NAMES, STATE_NAMES
from . import driver
from .records import RunOutput, lane_columns

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["timeseries_columns", "timeseries_frame"]


def timeseries_frame(sim: Any, result: RunOutput) -> pd.DataFrame:
    """The long time-series table, decimated as each run's ``output`` asks."""
    import pandas as pd

    return pd.DataFrame(timeseries_columns(sim, result))


def timeseries_columns(sim: Any, result: RunOutput) -> dict[str, np.ndarray | list]:
    """The columns of :func:`timeseries_frame`'s table: each lane's block of rows, one after
    the other; a column some lanes lack (sensors or rotors on some runs only) is NaN there.

    ``result`` must come from a run whose series follow the scenarios' ``output``
    (:meth:`~quadsim.simulation.batch.BatchSimulation.integrate` with ``series="output"``).
    """
    series = result.series
    lanes = np.flatnonzero(sim.timeseries_every[sim.run_of_lane] > 0).tolist()
    if not lanes:
        return {"run_id": [], "controller": [], "step": [], "t": []}
    if series is None or not series.extremes or any(series.offset[i] < 0 for i in lanes):
        raise ValueError("the time-series table needs the series of the scenarios' output")
    n_samples = sim.n_steps + 1
    # Once per run with a time series, in this thread (a fingerprint is Python work).
    runs = {sim.lanes[i].run for i in lanes}
    fingerprints = {r: sim.scenarios[r].fingerprint() for r in sorted(runs)}
    names = sim.diagnostic_names

    def lane_table(i: int) -> dict[str, np.ndarray | str]:
        lane = sim.lanes[i]
        scenario = sim.scenarios[lane.run]
        out = scenario.output
        keep = np.arange(0, n_samples, out.decimation)
        at = lane_columns(series, i, n_samples)
        u_traj = sim.traj_of_lane[i]
        states = series.states[:, at]
        cols: dict[str, np.ndarray | str] = {
            "run_id": fingerprints[lane.run],
            "controller": scenario.controllers[lane.controller].name,
            "step": keep,
            "t": sim.t[keep],
        }
        groups = set(out.signals)
        ref_pos = sim.ref_pos[keep, u_traj]
        ref_att = (series.diag[0, at], series.diag[1, at], sim.ref_yaw[keep, u_traj])
        if "state" in groups:
            for j, name in enumerate(STATE_NAMES):
                cols[name] = states[j]
            if scenario.sensors is not None:  # what the controllers saw
                for j, name in enumerate(STATE_NAMES):
                    cols[f"{name}_meas"] = series.measured[j, at]
        if "reference" in groups:
            for j, name in enumerate(("x", "y", "z")):
                cols[f"{name}_ref"] = ref_pos[:, j]
            for j, name in enumerate(("phi", "theta", "psi")):
                cols[f"{name}_ref"] = ref_att[j]
        if "error" in groups:
            for j, name in enumerate(("x", "y", "z")):
                cols[f"e_{name}"] = ref_pos[:, j] - states[j]
            for j, name in enumerate(("phi", "theta", "psi")):
                cols[f"e_{name}"] = ref_att[j] - states[6 + j]
        if "input" in groups:
            # Each kept sample k also carries the extremes of the inputs over the samples it
            # stands for, [k, k + decimation): a switching law chatters from sample to sample,
            # and the kept sample alone aliases that into a constant-looking offset.
            for j, name in enumerate(INPUT_NAMES):
                cols[name] = series.inputs[j, at]
                cols[f"{name}_min"] = series.low[j, at]
                cols[f"{name}_max"] = series.high[j, at]
            if scenario.rotors.enabled:
                for j in range(4):
                    cols[f"w{j + 1}"] = series.rotor_speed[j, at]
                cols["rotor_saturated"] = series.rotor_saturated[0, at]
        if "wind" in groups:
            for j, name in enumerate(("x", "y", "z")):
                cols[f"wind_{name}"] = (
                    np.full(keep.size, sim.wind[i, j])
                    if sim.wind_series is None
                    else sim.wind_series[keep, lane.run, j]
                )
        if "diagnostics" in groups:
            for d, name in enumerate(names):
                cols[name] = series.diag[d, at]
        return cols

    # Each lane's gathers release the GIL: a few lanes share the loop's threads.
    return _stack_blocks(driver.map_on_threads(lane_table, lanes))


def _stack_blocks(blocks: list[dict[str, np.ndarray | str]]) -> dict[str, np.ndarray | list]:
    """One table of the blocks' rows, as ``pandas.concat`` of their frames would give: the
    columns in order of first appearance; a string value stands for its whole block; a
    column missing from a block is NaN there (every optional column holds floats). The
    columns are new arrays (the blocks may be views of the series, which go back to the pool)."""
    lengths = [len(block["step"]) for block in blocks]
    names = list(dict.fromkeys(name for block in blocks for name in block))
    out: dict[str, np.ndarray | list] = {}
    for name in names:
        if all(isinstance(block.get(name), str) for block in blocks):
            out[name] = [v for block, n in zip(blocks, lengths, strict=True)
                         for v in [block[name]] * n]  # fmt: skip
            continue
        parts = [np.full(n, np.nan) if name not in block else np.asarray(block[name])
                 for block, n in zip(blocks, lengths, strict=True)]  # fmt: skip
        out[name] = np.concatenate(parts)
    return out
