"""The summary table: one row per lane, its identifiers and every metric.

The metrics come from the online accumulators of the run (:mod:`quadsim.simulation.online_metrics`);
given full-rate records instead (those of :meth:`~quadsim.simulation.batch.BatchSimulation.run`,
or of any implementation of the loop), :func:`summary_columns` runs the same accumulators over
them first.

``sim`` is the :class:`~quadsim.simulation.batch.BatchSimulation` that ran (typed ``Any``
here: the batch module imports this one).
"""

from __future__ import annotations

import operator
from typing import TYPE_CHECKING, Any

import numpy as np

from ..plant.model import INPUT_NAMES
from . import online_metrics as online
from .records import RunOutput

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["identifier_columns", "replay", "summarize", "summary_columns"]


def summarize(sim: Any, result: RunOutput | dict[str, np.ndarray]) -> pd.DataFrame:
    """The summary table: one row per lane with its metrics.

    Parameters
    ----------
    sim : BatchSimulation
    result : RunOutput or dict of str to ndarray
        What :meth:`~quadsim.simulation.batch.BatchSimulation.integrate` returned, or
        full-rate records (``states``, ``inputs``, ``phi_d``, ``theta_d``, ``guard``,
        ``diverged_at`` and, with rotors, ``rotor_saturated``; (N+1, L, ...) arrays).
    """
    import pandas as pd

    return pd.DataFrame(summary_columns(sim, result))


_NAME = operator.attrgetter("name")
_TYPE = operator.attrgetter("type")


def identifier_columns(sim: Any) -> dict[str, np.ndarray | list]:
    """The columns that say what each lane is: run id, scenario, controller, masses."""
    columns: dict[str, np.ndarray | list] = {}
    # One fingerprint per run, not per lane.
    fingerprints = [s.fingerprint() for s in sim.scenarios]
    runs = np.asarray(sim.run_of_lane)
    of_lane = runs.tolist()
    names = list(map(_NAME, sim.scenarios))
    columns["run_id"] = list(map(fingerprints.__getitem__, of_lane))
    columns["scenario"] = list(map(names.__getitem__, of_lane))
    columns["run_index"] = runs.copy()
    specs = sim.controller_specs
    columns["controller"] = list(map(_NAME, specs))
    columns["controller_type"] = list(map(_TYPE, specs))
    columns["design_mass"] = sim.design.mass
    columns["plant_mass"] = sim.plant.mass
    return columns


def summary_columns(
    sim: Any, result: RunOutput | dict[str, np.ndarray]
) -> dict[str, np.ndarray | list]:
    """The columns of :func:`summarize`'s table (name to values, one per lane)."""
    if not isinstance(result, RunOutput):
        result = replay(sim, result)
    columns = identifier_columns(sim)
    rotors = sim.hardware.rotor_on if sim.rotor_lanes.size else None
    columns.update(
        online.finalize(
            result.plan,
            result.acc,
            result.seg,
            sim.traj_of_lane,
            sim.metric_settings,
            result.diverged_at,
            sim.dt,
            rotors,
            INPUT_NAMES,
        )  # fmt: skip
    )
    return columns


def replay(sim: Any, records: dict[str, np.ndarray]) -> RunOutput:
    """The online accumulators of full-rate ``records`` of ``sim``'s lanes."""
    plan = sim.metric_plan
    acc, seg = online.new_accumulators(len(sim.lanes), plan)
    rotor_on = np.ascontiguousarray(sim.hardware.rotor_on, dtype=np.bool_)
    saturated = records.get("rotor_saturated")
    if saturated is None:
        saturated = np.zeros((1, 1))
    with np.errstate(all="ignore"):
        online.replay_records(
            records["states"], records["inputs"], records["phi_d"], records["theta_d"],
            records["guard"], saturated, rotor_on, sim.traj_of_lane, sim.ref_pos, sim.ref_yaw,
            plan, acc, seg, 512,
        )  # fmt: skip
    return RunOutput(plan, acc, seg, np.asarray(records["diverged_at"]), None)
