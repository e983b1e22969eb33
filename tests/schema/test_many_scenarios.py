"""Building many scenarios at once: the same scenarios as one at a time, with the garbage
collector paused meanwhile and restored after, an error naming its item."""

from __future__ import annotations

import copy
import gc

import pytest
from support import SHORT_HOVER

from quadsim.foundation.errors import ScenarioError
from quadsim.schema import loading, scenario_from_dict, scenarios_from_dicts


def _data(n: int) -> list[dict]:
    out = []
    for i in range(n):
        data = copy.deepcopy(SHORT_HOVER)
        data["plant"] = {"mass": 1.5 + 0.1 * i}
        out.append(data)
    return out


def test_the_same_scenarios_as_one_at_a_time():
    data = _data(5)
    many = scenarios_from_dicts(data)
    single = [scenario_from_dict(d) for d in data]
    assert [s.fingerprint() for s in many] == [s.fingerprint() for s in single]
    assert [s.plant.mass for s in many] == [1.5 + 0.1 * i for i in range(5)]


def test_the_collector_is_paused_while_building_and_restored(monkeypatch):
    states = []
    build = loading.scenario_from_dict

    def spy(*args, **kwargs):
        states.append(gc.isenabled())
        return build(*args, **kwargs)

    monkeypatch.setattr(loading, "scenario_from_dict", spy)
    assert gc.isenabled()
    scenarios_from_dicts(_data(3))
    assert states == [False, False, False] and gc.isenabled()
    bad = _data(3)
    bad[1]["plant"] = {"mass": -1.0}
    with pytest.raises(ScenarioError, match=r"<scenario>\[1\]") as error:
        scenarios_from_dicts(bad)
    assert "plant.mass" in str(error.value)
    assert gc.isenabled()
    gc.disable()
    try:
        scenarios_from_dicts(_data(1))
        assert not gc.isenabled()  # a collector the caller paused stays paused
    finally:
        gc.enable()
