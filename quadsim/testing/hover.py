r"""The closed-loop hover check: a law flies the nominal vehicle through a step and holds it.

With the design model exact (plant = design) and no disturbance, any stabilising law brings
the vehicle to rest at the reference, where the physics leaves no freedom: the thrust then
balances the weight, :math:`u_1 = m g`, and the torques vanish. :func:`hover_check` flies a
step of (0.3, -0.2, 0.5) m from hover at 1 m (a minimum-jerk transition of 1 s from 0.5 s) and
checks, over the last second of the run, that

- no lane diverged and every recorded state is finite;
- the position error is below ``position_tolerance`` [m] on each axis;
- the mean thrust is :math:`m g` to ``thrust_tolerance`` (relative), and each mean torque
  is below ``thrust_tolerance`` :math:`\times m g \times` 1 m [N m] (at rest it is zero: the
  design model's drift terms vanish with the rates).

The default tolerances (1 cm, 1 %) hold for every built-in type after 8 s; a law that tracks
more loosely can pass larger ones. It is a smoke test of the whole path (schema, parameters,
law, cascade, loop) with a physical verdict, not a measure of performance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..schema import scenario_from_dict
from ..simulation.batch import BatchSimulation

__all__ = ["HoverResult", "hover_check"]

#: Hover position and step target [m] of the check.
START = (0.0, 0.0, 1.0)
TARGET = (0.3, -0.2, 1.5)


@dataclass(frozen=True)
class HoverResult:
    """What :func:`hover_check` measured over the last second (one entry per lane).

    Attributes
    ----------
    position_error : ndarray, shape (L, 3)
        Largest |reference - position| per axis [m].
    thrust_ratio : ndarray, shape (L,)
        Mean thrust over m g [-].
    torque : ndarray, shape (L, 3)
        Mean |torque| per axis [N m].
    records : dict
        The full-rate records of the run (:meth:`BatchSimulation.run`).
    """

    position_error: np.ndarray
    thrust_ratio: np.ndarray
    torque: np.ndarray
    records: dict[str, np.ndarray]


def hover_check(
    controllers: list | str | dict,
    *,
    vehicle: str = "paper_2kg",
    duration: float = 8.0,
    dt: float = 0.001,
    position_tolerance: float = 0.01,
    thrust_tolerance: float = 0.01,
    **scenario: Any,
) -> HoverResult:
    """Fly the hover step with the nominal vehicle and check the hold (module docstring).

    Parameters
    ----------
    controllers : entry or list of entries
        Scenario controller entries (a preset name or a mapping such as ``{"type": "x"}``).
    vehicle : str
        Vehicle preset, design model and plant alike.
    duration, dt : float
        Run length and sample time [s].
    position_tolerance : float
        Largest position error allowed over the last second [m].
    thrust_tolerance : float
        Largest relative deviation of the mean thrust from m g; the torques' bound is this
        times m g [N m].
    **scenario
        Further top-level scenario fields (e.g. ``fractional``).

    Raises
    ------
    AssertionError
        Naming each lane and check that failed.
    """
    entries = controllers if isinstance(controllers, list) else [controllers]
    data = {
        "name": "hover_check",
        "duration": duration,
        "dt": dt,
        "vehicle": vehicle,
        "trajectory": {
            "type": "hover",
            "position": list(START),
            "step": {"time": 0.5, "position": list(TARGET), "transition_time": 1.0},
        },
        "controllers": entries,
        "output": {"timeseries": False},
        **scenario,
    }
    sim = BatchSimulation([scenario_from_dict(data, source="<quadsim.testing.hover_check>")])
    rec = sim.run()
    last = slice(-round(1.0 / dt), None)
    states, inputs = rec["states"][last], rec["inputs"][last]
    weight = sim.plant.mass * sim.plant.gravity  # (L,)
    error = np.max(np.abs(np.asarray(TARGET) - states[:, :, 0:3]), axis=0)
    thrust = inputs[:, :, 0].mean(axis=0) / weight
    torque = np.abs(inputs[:, :, 1:4].mean(axis=0))
    names = [sim.scenarios[0].controllers[lane.controller].name for lane in sim.lanes]
    failures = []
    for j, name in enumerate(names):
        if rec["diverged_at"][j] >= 0 or not np.all(np.isfinite(rec["states"][:, j])):
            failures.append(f"{name}: diverged at sample {rec['diverged_at'][j]}")
            continue
        if np.any(error[j] > position_tolerance):
            failures.append(f"{name}: position error {error[j]} m > {position_tolerance} m")
        if abs(thrust[j] - 1.0) > thrust_tolerance:
            failures.append(f"{name}: mean thrust {thrust[j]:.4f} m g, not 1 +- "
                            f"{thrust_tolerance}")  # fmt: skip
        if np.any(torque[j] > thrust_tolerance * weight[j]):
            failures.append(f"{name}: mean torques {torque[j]} N m")
    if failures:
        raise AssertionError("hover check:\n  " + "\n  ".join(failures))
    return HoverResult(error, thrust, torque, rec)
