"""The fractional method is invisible in closed loop: exact methods give the same results."""

from __future__ import annotations

import numpy as np
import pandas as pd

from quadsim import simulate
from quadsim.schema import scenario_from_dict

SCENARIO = {
    "name": "fractional_methods",
    "duration": 3.0,
    "dt": 0.001,
    "vehicle": "paper_2kg",
    "plant": {"mass": 4.0},
    "trajectory": {
        "type": "hover",
        "position": [0.0, 0.0, 1.0],
        "step": {"time": 0.5, "position": [0.5, -0.5, 2.0], "transition_time": 1.0},
    },
    "controllers": [
        "fosmc_paper",
        {
            "preset": "fosmc_paper",
            "name": "fosmc_mixed",
            "beta": {"z": 0.2, "roll": 0.5, "pitch": 0.7, "yaw": 0.9},
        },
    ],
}


def _run(method: str) -> pd.DataFrame:
    scenario = scenario_from_dict({**SCENARIO, "fractional": {"method": method}})
    return simulate(scenario).summary


def test_partitioned_default_equals_direct_in_closed_loop():
    """Summary metrics agree to 1e-9 (relative to each metric's size) between the methods.

    The operators agree to round-off per step; in closed loop that difference is fed back, but
    over 3 s of a stable loop it stays at round-off level, far below 1e-9.
    """
    direct, fast = _run("direct"), _run("partitioned")
    numeric = [c for c in direct.columns if pd.api.types.is_float_dtype(direct[c])]
    a, b = direct[numeric].to_numpy(), fast[numeric].to_numpy()
    scale = np.maximum(np.abs(a), 1.0)
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    assert np.nanmax(np.abs(a - b) / scale) < 1e-9
