"""Negative thrust: measured when the law commands it, and removed by the opt-in limit."""

from __future__ import annotations

import numpy as np

from quadsim import simulate
from quadsim.schema import scenario_from_dict

# A fast 2 m descent: FBL commands a thrust below zero to brake the fall's start.
DESCENT = {
    "name": "descent",
    "duration": 2.0,
    "dt": 0.002,
    "vehicle": "paper_2kg",
    "trajectory": {"type": "hover", "position": [0, 0, 3],
                   "step": {"time": 0.5, "position": [0, 0, 1], "transition_time": 0.3}},
    "controllers": ["fbl_paper"],
    "output": {"decimation": 1},
}  # fmt: skip


def test_negative_thrust_fraction_counts_the_samples_below_zero():
    result = simulate(scenario_from_dict(DESCENT))
    u1 = result.timeseries["u1"].to_numpy()
    assert u1.min() < -100.0  # the paper's model has no actuator limit
    fraction = result.summary["thrust_negative_fraction"].iloc[0]
    assert fraction == np.mean(u1 < 0) > 0.05


def test_thrust_limit_clips_what_the_plant_receives():
    limited = simulate(scenario_from_dict({**DESCENT, "thrust_limit": 40.0}))
    u1 = limited.timeseries["u1"].to_numpy()
    assert u1.min() == 0.0 and u1.max() == 40.0
    assert limited.summary["thrust_negative_fraction"].iloc[0] == 0.0
    # The limit changes the flight, not only the record: the descent is slower to brake.
    free = simulate(scenario_from_dict(DESCENT))
    assert not np.allclose(free.timeseries["z"], limited.timeseries["z"])
