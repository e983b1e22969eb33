"""``quadsim run/validate --set PATH=VALUE``: the sweep target grammar, validated like a file."""

from __future__ import annotations

import json
import re

import pandas as pd
import pytest
import yaml
from support import CLI_SCENARIO as SCENARIO
from support import invoke

from quadsim.foundation.errors import ScenarioError
from quadsim.schema import load_scenario, scenario_from_dict
from quadsim.schema.overrides import apply_overrides


@pytest.fixture
def scenario_file(tmp_path):
    path = tmp_path / "cli_short.yaml"
    path.write_text(SCENARIO)
    return path


def test_run_with_overrides_equals_the_edited_file(scenario_file, tmp_path):
    out = tmp_path / "results"
    result = invoke(
        "run", str(scenario_file), "-o", str(out), "-q",
        "--set", "plant.mass=3.5", "--set", "controllers.fosmc.beta=0.7",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    # The same change made by editing the file (the independent way) names the same run.
    data = yaml.safe_load(SCENARIO)
    data["plant"]["mass"] = 3.5
    data["controllers"] = ["fbl_paper", {"preset": "fosmc_paper", "beta": 0.7}]
    edited = scenario_from_dict(data)
    folder = out / f"cli_short-{edited.fingerprint()}"
    assert folder.is_dir(), list(out.iterdir())
    summary = pd.read_parquet(folder / "summary.parquet")
    assert (summary["plant_mass"] == 3.5).all()
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["overrides"] == [
        {"set": "plant.mass=3.5", "value": 3.5, "addresses": ["plant.mass"]},
        {"set": "controllers.fosmc.beta=0.7", "value": 0.7, "addresses": ["controllers[1].beta"]},
    ]
    assert manifest["scenario"]["controllers"][1]["beta"] == {
        "z": 0.7, "roll": 0.7, "pitch": 0.7, "yaw": 0.7
    }  # fmt: skip
    stored = (folder / "scenario.yaml").read_text()
    assert "# --set plant.mass=3.5" in stored
    # The resolved scenario.yaml re-runs the overridden scenario as it is.
    assert load_scenario(folder / "scenario.yaml").fingerprint() == edited.fingerprint()


def test_short_names_and_blocks_that_are_off(scenario_file):
    base = load_scenario(scenario_file)
    changed, applied = apply_overrides(
        base, ["beta.z=0.6", "mass=2.5", "wind.turbulence={intensity: severe}", "seed=4"]
    )
    assert changed.controllers[1].beta.z == 0.6 and changed.controllers[1].beta.roll == 0.5
    assert changed.plant.mass == 2.5 and changed.seed == 4
    assert changed.wind.turbulence is not None and changed.wind.turbulence.intensity == "severe"
    assert applied[0].addresses == ("controllers[1].beta.z",)
    # Later items win.
    twice, _ = apply_overrides(base, ["mass=2.5", "mass=3.5"])
    assert twice.plant.mass == 3.5


@pytest.mark.parametrize(
    "item, fragment",
    [
        ("plant.mass=-1", "plant.mass: Input should be greater than or equal to 0.001"),
        ("controllers.fosmc.beta=1.5", r"controllers\[1\]\.beta: Input should be less than 1"),
        ("plant.mas=3", "plant has no field 'mas'; nearest: mass \\(valid there: drag"),
        ("bta=1", "no field 'bta'.*short names: altitude, beta"),
        ("controllers.pid.kp=3", "no item named 'pid'"),
        ("mass", "expected PATH=VALUE"),
        ("mass=[1,", "not valid YAML"),
    ],
)
def test_bad_overrides_exit_2_naming_the_field(scenario_file, tmp_path, item, fragment):
    out = tmp_path / "results"
    result = invoke("run", str(scenario_file), "-o", str(out), "-q", "--set", item)
    assert result.exit_code == 2, result.output
    assert str(scenario_file) in result.output
    assert re.search(fragment, result.output.replace("\n", " ")), result.output
    assert not out.exists()  # nothing written


def test_validate_prints_the_overridden_scenario(scenario_file):
    result = invoke("validate", str(scenario_file), "--set", "plant.mass=3.5")
    assert result.exit_code == 0, result.output
    body = "\n".join(line for line in result.output.splitlines() if not line.startswith("#"))
    assert yaml.safe_load(body)["plant"]["mass"] == 3.5


def test_no_overrides_return_the_scenario_itself(scenario_file):
    base = load_scenario(scenario_file)
    same, applied = apply_overrides(base, [])
    assert same is base and applied == []
    with pytest.raises(ScenarioError):
        apply_overrides(base, ["vehicle.mass=0"])
