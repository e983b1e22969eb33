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


def test_remembered_fingerprint_follows_in_place_edits_of_dicts_lists_and_trajectories():
    scenario = make_scenario()
    seen = {scenario.fingerprint()}
    edits = [
        lambda s: s.fractional.options.update(near_field=32),  # a dict edited in place
        lambda s: s.output.signals.__setitem__(0, "wind"),  # a list element replaced
        lambda s: setattr(s.trajectory.step, "time", 0.3),  # the trajectory's own models
        lambda s: setattr(s.initial, "velocity", (0.1, 0.0, 0.0)),  # a tuple field
    ]
    for edit in edits:
        edit(scenario)
        assert scenario.fingerprint() == _fresh(scenario)
        assert scenario.fingerprint() not in seen
        seen.add(scenario.fingerprint())


def test_an_unchanged_scenario_is_not_serialised_again(monkeypatch):
    # The summary asks for every run's fingerprint: checking costs a pass over the tree's
    # lists, not a JSON dump of the scenario.
    scenario = make_scenario()
    first = scenario.fingerprint()

    def no_dump(*args, **kwargs):
        raise AssertionError("serialised")

    monkeypatch.setattr(type(scenario), "model_dump_json", no_dump)
    monkeypatch.setattr(type(scenario), "model_dump", no_dump)
    assert scenario.fingerprint() == first
