"""The metrics the loop computes online equal the record-based ones (``tests/oracle``) of the
same run's full-rate records: 1e-12 relative on every metric, for every registered controller
type (plugins included), with hardware on and off, diverging lanes and segment edges.

Both sides see the same samples, so they differ only in how they sum: the loop sums a chunk of
samples at a time into the lane's total, numpy pairwise. For n positive terms either order is
within n epsilon of the exact sum (600 samples here: 1.3e-13 relative), hence 1e-12. The
crossing times and extremes use the same arithmetic on the same samples, so they agree to the
last bit; the tilt's cos comes from numba's libm on one side and numpy's on the other (a few
units in the last place, amplified by arccos near zero tilt: 1e-14 relative at the smallest
tilts here, 0.4 degrees).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from oracle.summary import metric_columns

from quadsim.controllers import controller_types
from quadsim.schema import scenario_from_dict
from quadsim.simulation.batch import BatchSimulation, full_records
from quadsim.simulation.summary import summary_columns

TYPES = sorted(controller_types())
#: Relative tolerance on every metric (see the module docstring).
RTOL = 1e-12


def _entry(type_name: str) -> Any:
    cls = controller_types()[type_name]
    return cls.preset if cls.preset is not None else {"type": type_name}


def _scenario(i: int, controllers: list, **extra: Any) -> Any:
    data = {
        "name": f"lane{i}",
        "duration": 0.6,
        "dt": 0.001,
        "vehicle": "paper_2kg",
        "plant": {"mass": 2.0 + 0.7 * i},
        "trajectory": {
            "type": "hover",
            "position": [0, 0, 1],
            "step": {"time": 0.05, "position": [0.4 - 0.1 * i, 0.2, 1.3], "transition_time": 0.3},
        },
        "controllers": controllers,
        "output": {"timeseries": False},
        **extra,
    }
    return scenario_from_dict(data)


def assert_online_equals_records(scenarios: list) -> dict:
    """Run once keeping every sample; the online summary against the oracle's of the records."""
    sim = BatchSimulation(scenarios)
    result = sim.integrate(series="full")
    online = summary_columns(sim, result)
    offline = metric_columns(sim, full_records(sim, result))
    assert list(online)[-len(offline) :] == list(offline)  # same metrics, same order
    for name, expected in offline.items():
        got = np.asarray(online[name])
        expected = np.asarray(expected)
        if expected.dtype == bool:
            np.testing.assert_array_equal(got, expected, err_msg=name)
            continue
        np.testing.assert_array_equal(np.isnan(got), np.isnan(expected), err_msg=name)
        finite = ~np.isnan(expected)
        error = np.abs(got[finite] - expected[finite])
        allowed = RTOL * np.abs(expected[finite])
        worst = np.max(error - allowed, initial=0.0)
        assert worst <= 0.0, f"{name}: {got} against {expected}"
    return online


@pytest.mark.parametrize("type_name", TYPES)
def test_every_type_with_a_diverging_lane(type_name):
    # Three runs of different masses and steps; the third leaves a tight velocity envelope.
    extras = [{}, {}, {"envelope": {"velocity": 0.3}}]
    scenarios = [_scenario(i, [_entry(type_name)], **extras[i]) for i in range(3)]
    online = assert_online_equals_records(scenarios)
    assert list(online["diverged"]) == [False, False, True]
    assert np.isfinite(online["z_rmse"][:2]).all() and np.isnan(online["z_rmse"][2])


HARDWARE = {
    "rotors": {"vehicle": "os4", "rotors": {"enabled": True, "max_speed": 330.0,
                                            "time_constant": 0.02}},
    "sensors": {"sensors": {"noise_std": {"position": 0.01, "rates": 0.02},
                            "bias": {"attitude": 0.002}, "delay": 0.003}, "seed": 3},
    "thrust_limit": {"thrust_limit": 21.0},
    "ground": {"ground": {"enabled": True, "height": 0.95},
               "initial": {"position": [0.0, 0.0, 1.0]}},
}  # fmt: skip


@pytest.mark.parametrize("block", sorted(HARDWARE))
@pytest.mark.parametrize("type_name", TYPES)
def test_every_type_with_hardware(block, type_name):
    # The first two runs have the block, the third not: both kinds in one group.
    extras = [HARDWARE[block], HARDWARE[block], {}]
    if block == "rotors":
        extras[2] = {"vehicle": "os4"}
    scenarios = [_scenario(i, [_entry(type_name)], **extras[i]) for i in range(3)]
    online = assert_online_equals_records(scenarios)
    if block == "rotors":
        flown = ~online["diverged"][:2]
        assert np.isfinite(online["rotor_saturation_fraction"][:2][flown]).all()
        assert np.isnan(online["rotor_saturation_fraction"][2])


def test_segment_edges_and_per_run_settings():
    # A square whose consecutive segments of an axis share their edge sample; a step at a
    # chunk boundary (sample 512); steps in the last two samples (the shortest segment used)
    # and in the last one (skipped); windows, bands and grounds that differ between runs of
    # one trajectory. A faster outer loop lets x and y settle within the square's holds.
    square = {"type": "square", "altitude": 1.0, "t_climb": 0.1, "side": 0.3, "hold": 1.0,
              "smoothing": "none"}  # fmt: skip

    def step_at(time: float) -> dict:
        return {"type": "hover", "position": [0, 0, 1],
                "step": {"time": time, "position": [0.3, -0.2, 1.1]}}  # fmt: skip

    runs = [
        {"trajectory": square},
        {"trajectory": square, "metrics": {"ss_window": 0.3, "settling_band": 0.2}},
        {"trajectory": square, "metrics": {"ss_window": 1.0, "settling_band": 0.5}},
        {"trajectory": step_at(0.512), "metrics": {"settling_band": 0.3}},
        {"trajectory": step_at(0.512), "ground": {"enabled": True, "height": 0.99}},
        {"trajectory": step_at(4.199)},
        {"trajectory": step_at(4.1995)},
    ]
    fast = {"outer": {"kp": 16.0, "kd": 8.0}}
    controllers = [{"preset": "fbl_paper", **fast}, {"preset": "fosmc_paper", **fast}]
    scenarios = [_scenario(i, controllers, duration=4.2, **run) for i, run in enumerate(runs)]
    online = assert_online_equals_records(scenarios)
    # The cases ran: settled and unsettled segments of one axis ...
    for axis in "xyz":
        settling = online[f"{axis}_settling_time"]
        assert np.isfinite(settling).any() and np.isnan(settling).any(), axis
    # ... the two-sample segment (no rise, no overshoot), the one-sample one (skipped) ...
    np.testing.assert_array_equal(online["x_overshoot_pct"][10:12], 0.0)
    assert np.isnan(online["x_rise_time"][10:]).all()
    assert np.isnan(online["x_overshoot_pct"][12:]).all()
    # ... and the ground: the vehicle sits on it (z_min is its height) most of the run.
    np.testing.assert_array_equal(online["z_min"][8:10], 0.99)
    assert (online["ground_contact_time"][8:10] > 3.0).all()
