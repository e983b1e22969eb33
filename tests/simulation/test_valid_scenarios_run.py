"""Every scenario the schema accepts runs, or diverges honestly; none ends in a traceback.

Scenarios are drawn from the schema's own field metadata (tests/strategies.py), extremes of
every range included, and flown for a few steps. Each is either refused at validation with a
:class:`ScenarioError` or simulated; a simulated run's metrics are finite (or NaN where a
metric is undefined, e.g. no step to settle) unless the run is flagged diverged, and a
diverged run says when, within the run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from strategies import model_data

from quadsim.foundation.errors import ScenarioError
from quadsim.schema import scenario_from_dict
from quadsim.schema.scenario import Scenario
from quadsim.simulation.batch import simulate

SETTINGS = {
    "deadline": None,
    "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large],
}


def check_runs_or_is_refused(data: dict, steps: int) -> None:
    """Load ``data`` as a scenario of ``steps`` steps and fly it; assert an honest outcome."""
    dt = data.get("dt", 0.001)
    if isinstance(dt, float) and 0 < dt <= 0.1:
        data["duration"] = dt * steps  # a few steps: the time is in the drawing, not flying
    try:
        scenario = scenario_from_dict(data)
    except ScenarioError:
        return
    result = simulate(scenario)
    summary = result.summary
    assert len(summary) == len(scenario.controllers)
    for row in summary.to_dict("records"):
        if row["diverged"]:
            assert 0.0 <= row["t_diverged"] <= scenario.duration, row
            continue
        assert math.isnan(row["t_diverged"]), row
        numbers = {k: v for k, v in row.items() if isinstance(v, float)}
        infinite = [k for k, v in numbers.items() if math.isinf(v)]
        assert not infinite, f"{infinite} infinite in a run not flagged diverged"
    if scenario.output.timeseries and "state" in scenario.output.signals:
        series = result.timeseries
        calm = ~series["controller"].isin(summary.loc[summary["diverged"], "controller"])
        states = series.loc[
            calm, [c for c in ("x", "y", "z", "phi", "theta", "psi") if c in series]
        ]
        assert np.isfinite(states.to_numpy(dtype=float)).all()


@settings(max_examples=200, **SETTINGS)
@given(data=model_data(Scenario), steps=st.integers(2, 6))
def test_schema_valid_scenarios_run_or_are_refused(data, steps):
    check_runs_or_is_refused(data, steps)


@pytest.mark.slow
@settings(max_examples=1500, **SETTINGS)
@given(data=model_data(Scenario), steps=st.integers(2, 6))
def test_schema_valid_scenarios_run_or_are_refused_long(data, steps):
    check_runs_or_is_refused(data, steps)
