"""Values the schema once accepted and the simulation could not fly: refused, or flown right.

Each was a traceback or a false divergence: a square whose corner times coincide in floating
point (hold 1e-17 s, t_climb 1e16 s), a hover step's transition of 1e300 s (overflow of T**2)
or 1e-300 s (0/0 in the acceleration, reported as divergence before the step), and turbulence
whose filter rate V/L or variance overflowed.
"""

from __future__ import annotations

import numpy as np
import pytest
from support import make_scenario

from quadsim.foundation.errors import ScenarioError
from quadsim.plant.trajectories import Hover, minimum_jerk
from quadsim.simulation.batch import simulate

HOVER_STEP = {"type": "hover", "position": [0.0, 0.0, 2.0]}


@pytest.mark.parametrize(
    ("trajectory", "field"),
    [
        ({"type": "square", "hold": 1e-17}, "trajectory.hold"),
        ({"type": "square", "t_climb": 1e16}, "trajectory.t_climb"),
        ({**HOVER_STEP, "step": {"time": 0.1, "position": [1, 0, 2], "transition_time": 1e300}},
         "trajectory.step.transition_time"),
        ({**HOVER_STEP, "step": {"time": 0.1, "position": [1, 0, 2], "transition_time": 1e-300}},
         "trajectory.step.transition_time"),
        ({"type": "square", "smoothing": "quintic", "transition_time": 1e-4, "hold": 1.0},
         "trajectory.transition_time"),
    ],
)  # fmt: skip
def test_absurd_trajectory_times_are_refused_naming_the_field(trajectory, field):
    with pytest.raises(ScenarioError) as info:
        make_scenario(trajectory=trajectory)
    assert [p.location for p in info.value.problems] == [field], info.value.format()


@pytest.mark.parametrize(
    ("turbulence", "field"),
    [
        ({"sigma": 1e300}, "wind.turbulence.sigma"),
        ({"length_scale": 1e-300}, "wind.turbulence.length_scale"),
        ({"length_scale": 1e300}, "wind.turbulence.length_scale"),
        ({"airspeed_floor": 1e300}, "wind.turbulence.airspeed_floor"),
        ({"airspeed": 1e300}, "wind.turbulence.airspeed"),
    ],
)
def test_absurd_turbulence_is_refused_naming_the_field(turbulence, field):
    with pytest.raises(ScenarioError) as info:
        make_scenario(wind={"turbulence": turbulence})
    assert info.value.problems[0].location.startswith(field), info.value.format()


@pytest.mark.parametrize(
    "turbulence",
    [{"sigma": 100.0, "length_scale": 1.0, "airspeed_floor": 300.0}, {"sigma": 1e-300}],
)
def test_turbulence_at_the_ends_of_its_ranges_flies(turbulence):
    scenario = make_scenario(duration=0.1, dt=0.01, wind={"turbulence": turbulence},
                             controllers=["fbl_paper"])  # fmt: skip
    summary = simulate(scenario).summary
    assert np.isfinite(summary["z_rmse"]).all() or summary["diverged"].all()


@pytest.mark.parametrize("transition", [1e-200, 1e200])
def test_minimum_jerk_acceleration_at_extreme_transition_times(transition):
    # Closed form: acc = step * sigma''(u) / T^2 with u = (t - t0) / T. The quotient is
    # representable at both ends (0 outside the transition, step * 60 u (1-u)(1-2u) / T^2
    # inside), though T**2 itself is not.
    hover = Hover([0, 0, 2], step_position=[1, 0, 2], step_time=1.0, transition_time=transition)
    t = np.array([0.5, 1.0, 1.0 + transition / 4, 2.0])
    reference = hover.evaluate(t)
    assert np.isfinite(reference.acc).all()
    u = np.clip((t - 1.0) / transition, 0.0, 1.0)
    expected = minimum_jerk(u)[2] / transition / transition
    np.testing.assert_array_equal(reference.acc[:, 0], expected)


def test_a_step_of_one_sample_is_flown_not_called_divergence():
    # The shortest transition allowed is one sample: the step happens at 0.2 s, so nothing
    # may diverge before it.
    scenario = make_scenario(
        duration=0.4, dt=0.002, controllers=["fbl_paper"],
        trajectory={**HOVER_STEP, "step": {"time": 0.2, "position": [0.1, 0, 2],
                                           "transition_time": 0.002}},
    )  # fmt: skip
    summary = simulate(scenario).summary
    assert not summary["diverged"].any(), summary[["controller", "t_diverged"]]
