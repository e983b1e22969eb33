"""Targets of ``--set``, sweeps and tuning: blocks that are off, plugins, and the messages."""

from __future__ import annotations

import re
from typing import Literal

import pytest
import yaml
from pydantic import Field
from schema_leaves import check_leaf, leaves
from support import invoke

from quadsim.controllers.base import Controller, ControllerSpecBase, label_field
from quadsim.experiments.sweep import SweepSpec, expand
from quadsim.experiments.tuning import TuneSpec, build_tune
from quadsim.foundation.errors import ScenarioError
from quadsim.foundation.fields import PositivePerChannel, StrictModel
from quadsim.foundation.jit import jit
from quadsim.schema import scenario_from_dict
from quadsim.schema.overrides import apply_overrides
from quadsim.schema.targets import TargetError, resolve_target, set_path

BASE = {
    "name": "targets",
    "duration": 1.0,
    "dt": 0.01,
    "vehicle": "os4",
    "trajectory": {"type": "hover", "position": [0.0, 0.0, 2.0]},
    "controllers": ["fbl_paper", "fosmc_paper"],
}


def _scenario(**changes):
    return scenario_from_dict({**BASE, **changes})


def _set(*items: str, **changes):
    return apply_overrides(_scenario(**changes), list(items))[0]


# -- blocks that are off ----------------------------------------------------------------------


def test_a_field_of_a_block_that_is_off_switches_it_on_with_its_defaults():
    base = _scenario()
    assert {"sensors", "rotors", "thrust_limit"}.isdisjoint(base.resolved())
    assert "turbulence" not in base.resolved()["wind"]
    cases = {
        "sensors.delay=0.02": {"sensors": {"delay": 0.02}},
        "sensors.noise_std.position[2]=0.1": {"sensors": {"noise_std": {"position": [0, 0, 0.1]}}},
        "rotors.max_speed=800": {"rotors": {"enabled": True, "max_speed": 800}},
        "wind.turbulence.w20=5": {"wind": {"turbulence": {"w20": 5}}},
        "thrust_limit=20": {"thrust_limit": 20},
    }
    for item, edit in cases.items():
        assert _set(item).resolved() == _scenario(**edit).resolved(), item


def test_a_block_given_whole_is_written_as_given():
    # As in a file: a rotors block without enabled: true leaves the rotor model off.
    assert _set("rotors={max_speed: 800}").resolved() == _scenario().resolved()
    two = _set("rotors.enabled=false", "rotors.max_speed=800")
    assert not two.rotors.enabled and two.rotors.max_speed == 800


def test_sweep_and_tuning_switch_blocks_on_by_the_same_rule():
    base = _scenario()
    plan = expand(SweepSpec(name="t", params={"sensors.delay": [0.0, 0.02]}), base)
    assert [s.sensors.delay for s in plan.scenarios] == [0.0, 0.02]  # both points switched on
    assert plan.scenarios[1].resolved() == _scenario(sensors={"delay": 0.02}).resolved()
    tune = TuneSpec.model_validate(
        {
            "controller": "fbl",
            "params": {"kp.z": "log(30, 300)"},
            "objective": "mean(z_ss_error_abs)",
            "robustness": {"params": {"wind.turbulence.w20": [2.0, 4.0]}},
            "population": 8,
            "budget": 100,
        }
    )
    members = build_tune(tune, base).members
    assert [m.wind.turbulence.w20 for m in members] == [2.0, 4.0]
    assert members[0].wind.turbulence.intensity == "moderate"  # the block's default


@pytest.mark.parametrize(
    "name, fragment",
    [
        (
            "trajectory.step.time",
            "trajectory.step is not set in this scenario, and time, position have no default; "
            "give it whole in the scenario or with "
            "--set 'trajectory.step={time: <time>, position: [<x>, <y>, <z>]}'",
        ),
        (
            "initial.position[0]",
            "initial.position is not set in this scenario; give it whole in the scenario or with "
            "--set 'initial.position=[<x>, <y>, <z>]'",
        ),
        (
            "wind.gusts[0].t_start",
            "wind.gusts is empty, it has no item 0; give it whole in the scenario or with "
            "--set 'wind.gusts=[{t_start: <t_start>, duration: <duration>, "
            "amplitude: [<x>, <y>, <z>]}]'",
        ),
        (
            "disturbances.0.magnitude",
            "--set 'disturbances=[{kind: step, target: <force|torque>, axis: <x|y|z>, "
            "magnitude: <magnitude>}]'",
        ),
        ("wind.turbulence.sigma.1", "--set 'wind.turbulence.sigma=[<x>, <y>, <z>]'"),
        ("thrust_limit.z", "thrust_limit is a single value, it has no fields"),
    ],
)
def test_what_cannot_be_switched_on_is_refused_with_the_set_that_gives_it(name, fragment):
    with pytest.raises(TargetError) as error:
        resolve_target(name, _scenario().resolved())
    assert fragment in str(error.value)


def test_a_block_given_whole_as_advised_can_then_be_set_field_by_field():
    with pytest.raises(ScenarioError, match="--set 'trajectory.step=") as error:
        _set("trajectory.step.time=0.6")
    assert "{time: <time>, position: [<x>, <y>, <z>]}" in str(error.value)
    changed = _set("trajectory.step={time: 0.5, position: [0, 0, 3]}", "trajectory.step.time=0.6")
    assert changed.trajectory.step.time == 0.6
    with pytest.raises(ScenarioError, match=re.escape("--set 'wind.gusts=[{t_start: <t_start>")):
        _set("wind.gusts[0].hold=true")
    gust = "wind.gusts=[{t_start: 0.2, duration: 0.3, amplitude: [1, 0, 0]}]"
    changed = _set(gust, "wind.gusts[0].hold=true")
    assert changed.wind.gusts[0].hold


def test_an_open_mapping_takes_new_keys_and_the_schema_judges_them():
    # fractional.options has no fixed fields: its keys are the method's options.
    changed = _set("fractional.method=window", "fractional.options.length=200")
    edited = _scenario(fractional={"method": "window", "options": {"length": 200}})
    assert changed.resolved() == edited.resolved()
    with pytest.raises(ScenarioError, match="fractional.options.*lenght"):
        _set("fractional.method=window", "fractional.options.lenght=200")
    # The default method's option near_field, absent from the empty options of the base.
    plan = expand(
        SweepSpec(name="t", params={"fractional.options.near_field": [32, 128]}), _scenario()
    )
    assert [s.fractional.options for s in plan.scenarios] == [
        {"near_field": 32},
        {"near_field": 128},
    ]


# -- misspelt names ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, fragment",
    [
        ("plant.mas", "plant has no field 'mas'; nearest: mass (valid there: drag, drag_scale,"),
        ("sensor.delay", "the scenario has no field 'sensor'; nearest: sensors"),
        ("sensors.dlay", "sensors has no field 'dlay'; nearest: delay (valid there: bias, delay"),
        ("rotors.max_sped", "rotors has no field 'max_sped'; nearest: max_speed"),
        ("wind.turbulance.w20", "wind has no field 'turbulance'; nearest: turbulence"),
        ("controllers.fosmc.bta", "controllers[1] (type fosmc) has no field 'bta'; nearest: beta"),
        ("controllers.fosmcc.beta", "no item named 'fosmcc'; nearest: fosmc (valid there: fbl"),
        ("controllers.fbl.kp.zz", "controllers[0].kp has no field 'zz'; nearest: z"),
        (
            "trajectory.radius",
            "trajectory (type hover) has no field 'radius'; it is a field of type circle",
        ),
        ("controllers.fosmc.kp", "it is a field of type fbl, pid, fopid"),
        (
            "vehicle.inertia[3]",
            "vehicle.inertia has 3 item(s), index 3 is out of range (valid: 0..2)",
        ),
    ],
)
def test_a_path_that_addresses_nothing_names_the_nearest_valid_names(name, fragment):
    with pytest.raises(TargetError) as error:
        resolve_target(name, _scenario().resolved())
    assert fragment in str(error.value)


# -- plugins ----------------------------------------------------------------------------------


class ExtraSpec(StrictModel):
    """An optional block of a plugin's spec, with its own switch."""

    enabled: bool = Field(False, description="use the extra term")
    gain: float = Field(1.0, gt=0, le=10, description="extra gain [-], in (0, 10]")


class ReachSpec(ControllerSpecBase):
    """A plugin's spec: a per-channel gain and an optional block that is off by default."""

    type: Literal["toy_reach"] = Field(description="controller type")
    name: str = label_field("toy_reach")
    kp: PositivePerChannel = Field(4.0, description="gain [1/s^2], > 0")
    extra: ExtraSpec | None = Field(None, description="extra term (none: off)")


@jit
def _never_flown(params, state, signals, ops, lane, k, u, diag, work):  # validated, not flown
    pass


class Reach(Controller):
    type = "toy_reach"
    spec = ReachSpec
    law = _never_flown
    sweep_names = {"kp": "kp"}


@pytest.fixture
def reach_registered(scratch_registry):
    scratch_registry.register(Reach)


def test_a_plugins_fields_are_leaves_and_reachable(reach_registered):
    found = {label: variants for label, variants in leaves().items() if "(toy_reach)" in label}
    assert {
        "controllers[0](toy_reach).kp.z",
        "controllers[0](toy_reach).extra.gain",
        "controllers[0](toy_reach).extra.enabled",
    } <= set(found)
    problems = [p for label, variants in found.items() if (p := check_leaf(label, variants))]
    assert not problems
    # Its optional block is switched on when one of its fields is set.
    changed = _set("controllers.toy_reach.extra.gain=3", controllers=[{"type": "toy_reach"}])
    assert changed.controllers[0].extra.enabled and changed.controllers[0].extra.gain == 3.0
    # Also where the tuning plan writes, into data holding only the tuned controller.
    data = {"controllers": [changed.resolved()["controllers"][0] | {"extra": None}]}
    set_path(data, ("controllers", 0, "extra", "gain"), 2.0)
    assert data["controllers"][0]["extra"] == {"enabled": True, "gain": 2.0}
    tune = TuneSpec.model_validate(
        {
            "params": {"controllers.toy_reach.extra.gain": "linear(1, 5)"},
            "objective": "mean(z_ss_error_abs)",
            "population": 8,
            "budget": 100,
        }
    )
    plan = build_tune(tune, _scenario(controllers=[{"type": "toy_reach"}]))
    spec = plan.controller_spec({"controllers.toy_reach.extra.gain": 2.5})
    assert spec["extra"] == {"enabled": True, "gain": 2.5}
    assert plan.read_values(spec) == {"controllers.toy_reach.extra.gain": 2.5}


# -- through the command line -----------------------------------------------------------------


@pytest.fixture
def scenario_file(tmp_path):
    path = tmp_path / "targets.yaml"
    path.write_text(yaml.safe_dump(BASE))
    return path


@pytest.mark.parametrize(
    "command, fragment",
    [
        (["run", "--set", "sensors.dlay=0.01"], "sensors has no field 'dlay'; nearest: delay"),
        (["validate", "--set", "plant.mas=3"], "plant has no field 'mas'; nearest: mass"),
        (
            ["validate", "--set", "trajectory.step.time=1"],
            "give it whole in the scenario or with --set 'trajectory.step={time: <time>, position:",
        ),
        (["sweep", "--param", "rotors.max_sped=1,2"], "rotors has no field 'max_sped'"),
        (["sweep", "--param", "wind.gusts.0.t_start=1,2"], "--set 'wind.gusts=[{t_start:"),
    ],
)
def test_unreachable_paths_exit_2_with_one_message(scenario_file, tmp_path, command, fragment):
    out = tmp_path / "out"
    args = [command[0], str(scenario_file), *command[1:]]
    if command[0] != "validate":
        args += ["-o", str(out)]
    result = invoke(*args)
    assert result.exit_code == 2, result.output
    text = result.output.replace("\n", " ")
    assert fragment in re.sub(r"\s+", " ", text), result.output
    assert "Traceback" not in result.output
    assert result.output.count("unknown parameter") == 1
    assert not out.exists()


def test_validate_shows_the_switched_on_block(scenario_file):
    result = invoke("validate", str(scenario_file), "--set", "rotors.time_constant=0.02")
    assert result.exit_code == 0, result.output
    body = "\n".join(line for line in result.output.splitlines() if not line.startswith("#"))
    assert yaml.safe_load(body)["rotors"] == {
        "enabled": True, "max_speed": None, "time_constant": 0.02
    }  # fmt: skip


def test_a_bad_value_in_a_switched_on_block_names_the_field():
    with pytest.raises(ScenarioError, match=r"sensors\.delay.*less than or equal to 10"):
        _set("sensors.delay=20")
