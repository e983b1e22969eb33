"""The record-based summary: the oracle of the online metrics' summary table.

The metric columns of :func:`quadsim.simulation.summary.summary_columns`, computed from the
full-rate records of a batch (:meth:`quadsim.simulation.batch.BatchSimulation.run`, or
:func:`oracle.loop.oracle_records`) with the record-based metrics of :mod:`oracle.metrics`.
Lanes are taken in groups of one trajectory and one set of metric settings.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from quadsim.plant.model import INPUT_NAMES, PHI, PSI, THETA

from . import metrics as metric_fns

#: The tracked signals, in the summary's column order.
TRACKED = ("x", "y", "z", "phi", "theta", "psi")
AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


def oracle_summary(sim, records: dict[str, np.ndarray]) -> pd.DataFrame:
    """The metric columns of ``records``' summary: one row per lane."""
    return pd.DataFrame(metric_columns(sim, records))


def _groups(sim) -> dict[tuple, np.ndarray]:
    """Lanes of one trajectory and one metric setting."""
    keys = {}
    for i, lane in enumerate(sim.lanes):
        metrics = sim.scenarios[lane.run].metrics
        key = (int(sim.traj_of_lane[i]), metrics.ss_window, metrics.settling_band)
        keys.setdefault(key, []).append(i)
    return {key: np.array(ids) for key, ids in keys.items()}


def metric_columns(sim, records: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Every metric column, in the summary's order."""
    t = sim.t
    states, inputs = records["states"], records["inputs"]
    n_lanes = len(sim.lanes)
    columns: dict[str, np.ndarray] = {}

    def put(name: str, ids: np.ndarray, values: np.ndarray) -> None:
        columns.setdefault(name, np.full(n_lanes, np.nan))[ids] = values

    for axis in TRACKED:
        for (u, ss_window, band), ids in _groups(sim).items():
            settings = metric_fns.MetricSettings(ss_window=ss_window, settling_band=band)
            segments = sim.trajectories[u].step_segments(sim.scenarios[0].duration)
            if axis in AXIS_INDEX:
                j = AXIS_INDEX[axis]
                output, reference = states[:, ids, j], sim.ref_pos[:, u, j][:, None]
            elif axis == "psi":
                output, reference = states[:, ids, PSI], sim.ref_yaw[:, u][:, None]
            else:
                angle = PHI if axis == "phi" else THETA
                output, reference = states[:, ids, angle], records[f"{axis}_d"][:, ids]
            reference = np.broadcast_to(reference, output.shape)
            own = [s for s in segments if s.axis == AXIS_INDEX.get(axis, -1)]
            values = metric_fns.tracking_metrics(t, output, reference, own, settings)
            for name, v in values.items():
                put(f"{axis}_{name}", ids, v)
    everyone = np.arange(n_lanes)
    for j, name in enumerate(INPUT_NAMES):
        for metric, v in metric_fns.input_metrics(t, inputs[:, :, j]).items():
            put(f"{name}_{metric}", everyone, v)
    u1 = inputs[:, :, 0]
    with np.errstate(invalid="ignore"):
        negative = (u1 < 0).mean(axis=0)
        cos_tilt = np.cos(states[:, :, PHI]) * np.cos(states[:, :, THETA])
        tilt = np.degrees(np.arccos(np.clip(cos_tilt, -1.0, 1.0))).max(axis=0)
    columns["thrust_negative_fraction"] = np.where(np.isfinite(u1).all(axis=0), negative, np.nan)
    finite_tilt = ~np.isnan(cos_tilt).any(axis=0)
    columns["max_tilt_deg"] = np.where(finite_tilt, tilt, np.nan)
    columns["guard_fraction"] = np.where(
        finite_tilt, np.nan_to_num(records["guard"]).mean(axis=0), np.nan
    )
    if "rotor_saturated" in records:
        saturated = records["rotor_saturated"]
        columns["rotor_saturation_fraction"] = np.where(
            np.isfinite(saturated).all(axis=0), np.nan_to_num(saturated).mean(axis=0), np.nan
        )
    z = states[:, :, 2]
    finite_z = np.isfinite(z).all(axis=0)
    ground = np.array([sim.scenarios[lane.run].ground.height
                       if sim.scenarios[lane.run].ground.enabled else 0.0
                       for lane in sim.lanes])  # fmt: skip
    columns["z_min"] = np.where(finite_z, z.min(axis=0), np.nan)
    # the time at or below the ground plane: the trapezoidal rule on the indicator
    with np.errstate(invalid="ignore"):
        below = (z <= ground).astype(float)
    columns["ground_contact_time"] = np.where(
        finite_z, metric_fns.integrate_trapezoid(t, below), np.nan
    )
    diverged_at = records["diverged_at"]
    columns["diverged"] = diverged_at >= 0
    columns["t_diverged"] = np.where(diverged_at >= 0, diverged_at * sim.dt, np.nan)
    return columns
