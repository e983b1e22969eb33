"""The opt-in ground: a falling vehicle lands and stays (closed form of the fall), nothing goes
below the plane, a flight above it is unchanged, and z_min / ground_contact_time report it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from quadsim.foundation.errors import ScenarioError
from quadsim.schema import scenario_from_dict
from quadsim.simulation.batch import BatchSimulation, full_records, simulate
from quadsim.simulation.summary import summary_columns

DT, DURATION, HEIGHT, START = 0.001, 1.0, 0.25, 1.0
G, MASS, DRAG = 9.8, 2.0, 0.01  # paper_2kg: gravity [m/s^2], mass [kg], vertical drag [N s/m]


def _scenario(**extra) -> object:
    data = {
        "name": "ground",
        "duration": DURATION,
        "dt": DT,
        "vehicle": "paper_2kg",
        "trajectory": {"type": "hover", "position": [0.0, 0.0, START]},
        "initial": {"position": [0.0, 0.0, START]},
        "controllers": ["fbl_paper"],
        "output": {"timeseries": False},
        **extra,
    }
    return scenario_from_dict(data)


def _fall(t: float) -> float:
    r"""Height of a vehicle released at rest from START with no thrust and linear drag:
    :math:`m\ddot z = -mg - k\dot z`, so
    :math:`z = z_0 - (mg/k)\,t + (m^2 g/k^2)(1 - e^{-kt/m})`."""
    return START - MASS * G / DRAG * t + MASS**2 * G / DRAG**2 * (1.0 - math.exp(-DRAG * t / MASS))


def test_a_falling_vehicle_lands_and_stays_on_the_ground():
    # The thrust limit of 1 nN leaves the vehicle to gravity and drag (its attitude does not
    # enter z'' without thrust): RK4 follows the closed-form fall to the impact, then the
    # contact holds it on the plane at rest.
    scenario = _scenario(thrust_limit=1e-9, ground={"enabled": True, "height": HEIGHT})
    sim = BatchSimulation([scenario])
    result = sim.integrate(series="full")
    z = full_records(sim, result)["states"][:, 0, 2]
    vz = full_records(sim, result)["states"][:, 0, 5]
    t = sim.t
    impact = brentq(lambda s: _fall(s) - HEIGHT, 0.0, DURATION)
    falling = t < impact - DT
    # RK4 with h = 1 ms on this smooth fall: errors far below 1e-9 m (the thrust of 1 nN
    # moves z by 1e-10 m in a second).
    np.testing.assert_allclose(z[falling], [_fall(s) for s in t[falling]], atol=1e-9)
    landed = t > impact + DT
    np.testing.assert_array_equal(z[landed], HEIGHT)
    np.testing.assert_array_equal(vz[landed], 0.0)
    assert z.min() == HEIGHT  # never below the plane
    summary = summary_columns(sim, result)
    assert summary["z_min"][0] == HEIGHT
    # The trapezoidal integral of [z <= height] is the time on the ground to within a step.
    assert abs(summary["ground_contact_time"][0] - (DURATION - impact)) <= DT


def test_without_the_ground_the_same_fall_goes_through_it_and_the_metrics_say_so():
    result = simulate(_scenario(thrust_limit=1e-9)).summary_columns
    assert result["z_min"][0] == pytest.approx(_fall(DURATION), abs=1e-9)  # below 0.25 m
    # z <= 0 (the plane of the metrics without a ground): from where the fall reaches 0
    crossing = brentq(_fall, 0.0, DURATION)
    assert abs(result["ground_contact_time"][0] - (DURATION - crossing)) <= DT


def test_a_flight_above_the_ground_is_unchanged_by_it():
    plain = simulate(_scenario()).summary
    grounded = simulate(_scenario(ground={"enabled": True, "height": 0.0})).summary
    numeric = plain.select_dtypes("number").columns
    np.testing.assert_array_equal(plain[numeric].to_numpy(), grounded[numeric].to_numpy())
    assert plain["ground_contact_time"][0] == 0.0


def test_the_ground_is_off_by_default_and_leaves_the_fingerprint_alone():
    plain, off = _scenario(), _scenario(ground={"enabled": False, "height": 3.0})
    assert "ground" not in plain.resolved()
    assert plain.fingerprint() == off.fingerprint()
    on = _scenario(ground={"enabled": True})
    assert on.resolved()["ground"] == {"enabled": True, "height": 0.0}
    assert on.fingerprint() != plain.fingerprint()


def test_a_start_below_the_ground_is_put_on_it():
    scenario = _scenario(ground={"enabled": True, "height": 2.0})
    sim = BatchSimulation([scenario])
    assert sim.initial_state[0, 2] == 2.0


@pytest.mark.parametrize("height", [math.inf, -1e5, "low"])
def test_a_bad_ground_height_is_refused_naming_the_field(height):
    with pytest.raises(ScenarioError, match=r"ground\.height"):
        _scenario(ground={"enabled": True, "height": height})
