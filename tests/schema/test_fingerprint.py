"""The scenario fingerprint is remembered, and follows every change of the scenario."""

from __future__ import annotations

from support import make_scenario

from quadsim.schema import scenario_from_dict


def _fresh(scenario) -> str:
    """The fingerprint of a newly validated scenario with the same content."""
    return scenario_from_dict(scenario.resolved()).fingerprint()


def test_remembered_fingerprint_follows_edits_at_any_depth():
    scenario = make_scenario()
    first = scenario.fingerprint()
    assert scenario.fingerprint() == first == _fresh(scenario)

    scenario.duration = 3.0  # a top-level field
    assert scenario.fingerprint() != first
    assert scenario.fingerprint() == _fresh(scenario)

    second = scenario.fingerprint()
    scenario.controllers[1].beta.z = 0.7  # a nested model inside a list
    assert scenario.fingerprint() != second
    assert scenario.fingerprint() == _fresh(scenario)

    third = scenario.fingerprint()
    scenario.controllers.pop()  # the list itself
    assert scenario.fingerprint() not in (first, second, third)
    assert scenario.fingerprint() == _fresh(scenario)


def test_a_copy_does_not_inherit_a_stale_fingerprint():
    scenario = make_scenario()
    original = scenario.fingerprint()
    copy = scenario.model_copy(update={"seed": 7})
    assert copy.fingerprint() != original
    assert copy.fingerprint() == _fresh(copy)
    assert scenario.fingerprint() == original
