"""Every kind of input a user hands quadsim goes through the one reader (quadsim.foundation.files).

Each kind (scenario, sweep, tune and study files, vehicle and controller presets, baselines,
relation rules, ``--set`` values) is fed each defect (a duplicate key, deep nesting, an
oversized input, a lone surrogate escape, a byte that is not UTF-8) through its library loader,
which must raise one :class:`InputError` naming the input and the problem. ``010`` is not a
defect but a reading: decimal 10, as YAML 1.2 reads it (JSON refuses a leading zero).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from support import make_scenario

from quadsim.experiments.study import load_study
from quadsim.experiments.sweep import load_sweep
from quadsim.experiments.tuning import load_tune
from quadsim.foundation.errors import InputError
from quadsim.foundation.files import MAX_FILE_BYTES, MAX_NESTING
from quadsim.gate.baseline import load_baseline
from quadsim.gate.rules import parse_rule
from quadsim.schema import load_scenario, presets, scenario_from_dict
from quadsim.schema.overrides import apply_overrides

SCENARIO = """\
name: reader
duration: 0.1
dt: 0.01
vehicle: paper_2kg
plant: {mass: 3.0}
trajectory: {type: hover, position: [0.0, 0.0, 1.0]}
controllers: [fbl_paper]
"""
SWEEP = "sweep:\n  params:\n    mass: [2.0, 3.0]\n" + SCENARIO
TUNE = "tune:\n  params:\n    kp: log(1, 100)\n  budget: 16\n" + SCENARIO
STUDY = (
    """\
study:
  name: s
  tune: {objective: mean(z_itae), budget: 16}
  controllers:
    fbl_paper: {kp: log(1, 100)}
  holdout: {params: {mass: "uniform(1.5, 5.0)"}, samples: 2}
"""
    + SCENARIO
)
VEHICLE = "name: mine\nmass: 2.0\ninertia: [0.02, 0.02, 0.04]\n"
CONTROLLER = "type: fbl\nname: mine\nkp: 50.0\nkd: 10.0\n"
BASELINE = {
    "format": "quadsim-baseline/1",
    "description": "d",
    "metrics": ["z_rmse"],
    "tolerances": {"default": {"abs": 1e-6, "rel": 0.02}},
    "rules": [],
    "values": [],
}

# The defects, as one YAML line added to a file (or the text of a line of a JSON object).
DEEP = "[" * (MAX_NESTING + 5) + "]" * (MAX_NESTING + 5)
YAML_DEFECTS = {
    "nesting": ("deep: " + DEEP + "\n").encode(),
    "surrogate": b'extra: "caf\\ud800"\n',
    "non-utf8": b"# caf\xff\n",
}
PROBLEMS = {
    "duplicate": "duplicate key",
    "nesting": "nested more than",
    "oversize": "larger than",
    "surrogate": "surrogate",
    "non-utf8": "not a UTF-8 text file",
}


def _yaml_file(tmp_path: Path, text: str, defect: str, duplicate: str, name: str) -> Path:
    """``text`` as a file carrying ``defect``; ``duplicate`` is a line repeating a key."""
    raw = text.encode()
    if defect == "duplicate":
        raw += duplicate.encode() + b"\n"
    elif defect == "oversize":
        raw += b"#" * (MAX_FILE_BYTES + 1 - len(raw))
    else:
        raw += YAML_DEFECTS[defect]
    path = tmp_path / name
    path.write_bytes(raw)
    return path


def _file_kind(text: str, duplicate: str, loader: Callable[[Path], Any]):
    def load(tmp_path: Path, defect: str) -> tuple[Path, Any]:
        path = _yaml_file(tmp_path, text, defect, duplicate, "input.yaml")
        return path, lambda: loader(path)

    return load


def _vehicle_preset(tmp_path: Path, defect: str, monkeypatch: pytest.MonkeyPatch):
    folder = tmp_path / "vehicles"
    folder.mkdir()
    path = _yaml_file(folder, VEHICLE, defect, "mass: 4.0", "mine.yaml")
    data = {**make_scenario().resolved(), "vehicle": "mine"}
    shipped = presets._folder
    monkeypatch.setattr(
        presets, "_folder", lambda kind: folder if kind == "vehicles" else shipped(kind)
    )
    presets.available.cache_clear()
    presets._load.cache_clear()
    return path, lambda: scenario_from_dict(data, source="scenario.yaml")


def _controller_preset(tmp_path: Path, defect: str):
    path = _yaml_file(tmp_path, CONTROLLER, defect, "kp: 3.0", "mine.yaml")
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(SCENARIO.replace("[fbl_paper]", "[mine.yaml]"))
    return path, lambda: load_scenario(scenario)


def _baseline(tmp_path: Path, defect: str):
    text = json.dumps(BASELINE, indent=1)
    extra = {
        "duplicate": '"description": "again"',
        "nesting": '"deep": ' + DEEP,
        "surrogate": '"extra": "caf\\ud800"',
    }
    if defect in extra:
        raw = (text[:-1] + ", " + extra[defect] + "}").encode()
    elif defect == "non-utf8":
        raw = text.replace('"d"', '"caf\xe9"').encode("latin-1")
    else:  # oversize
        raw = text.encode() + b" " * (MAX_FILE_BYTES + 1 - len(text))
    path = tmp_path / "baseline.json"
    path.write_bytes(raw)
    return path, lambda: load_baseline(path)


def _rule(tmp_path: Path, defect: str):
    text = {
        "nesting": "(" * 200 + "fosmc.z_rmse" + ")" * 200 + " <= 1",
        "oversize": "fosmc.z_rmse <= " + " " * MAX_FILE_BYTES + "1",
        "surrogate": "fosmc.z_rmse <= 1 \ud800",
        "non-utf8": os.fsdecode(b"fosmc.z_rmse <= 1 \xff"),
    }[defect]
    return "--rule", lambda: parse_rule(text, "--rule")


def _set_value(tmp_path: Path, defect: str):
    item = {
        "duplicate": "wind={constant: [1, 0, 0], constant: [0, 0, 0]}",
        "nesting": "description=" + DEEP,
        "oversize": "description=" + "x" * (MAX_FILE_BYTES + 1),
        "surrogate": 'description="caf\\ud800"',
        "non-utf8": os.fsdecode(b"description=caf\xff"),
    }[defect]
    return "--set", lambda: apply_overrides(make_scenario(), [item], source="scenario.yaml")


@pytest.fixture(autouse=True)
def _shipped_presets_afterwards():
    yield
    presets.available.cache_clear()
    presets._load.cache_clear()


KINDS: dict[str, Callable[..., tuple[Any, Callable[[], Any]]]] = {
    "scenario": _file_kind(SCENARIO, "duration: 0.2", load_scenario),
    "sweep": _file_kind(SWEEP, "sweep: {}", load_sweep),
    "tune": _file_kind(TUNE, "tune: {budget: 32}", load_tune),
    "study": _file_kind(STUDY, "study: {}", load_study),
    "vehicle preset": _vehicle_preset,
    "controller preset": lambda tmp_path, defect, _: _controller_preset(tmp_path, defect),
    "baseline": lambda tmp_path, defect, _: _baseline(tmp_path, defect),
    "rule": lambda tmp_path, defect, _: _rule(tmp_path, defect),
    "--set value": lambda tmp_path, defect, _: _set_value(tmp_path, defect),
}
# A relation rule has no keys.
CASES = [
    (kind, defect)
    for kind in KINDS
    for defect in PROBLEMS
    if not (kind == "rule" and defect == "duplicate")
]


def _make(kind, tmp_path, defect, monkeypatch):
    make = KINDS[kind]
    if kind in ("scenario", "sweep", "tune", "study"):
        return make(tmp_path, defect)
    return make(tmp_path, defect, monkeypatch)


@pytest.mark.parametrize(("kind", "defect"), CASES, ids=[f"{k}-{d}" for k, d in CASES])
def test_every_input_refuses_every_defect_with_one_message(kind, defect, tmp_path, monkeypatch):
    named, load = _make(kind, tmp_path, defect, monkeypatch)
    with pytest.raises(InputError) as info:
        load()
    message = info.value.format()
    assert len(info.value.problems) == 1, message
    assert str(named) in message, message
    problem = PROBLEMS[defect]
    if kind in ("rule", "--set value") and defect in ("non-utf8", "surrogate"):
        problem = "not UTF-8 text" if defect == "non-utf8" else "surrogate"
    if kind in ("rule", "--set value") and defect == "oversize":
        problem = "longer than"
    if kind == "rule" and defect == "nesting":
        problem = "nest"
    assert problem in message, message
    message.encode("utf-8")  # printable: no lone surrogate of the input is echoed


def test_010_is_decimal_ten_in_every_yaml_input(tmp_path, monkeypatch):
    text = SCENARIO.replace("mass: 3.0", "mass: 010")
    for loader, content in [
        (load_scenario, text),
        (lambda p: load_sweep(p)[1], "sweep:\n  params:\n    beta: [0.5]\n" + text),
        (lambda p: load_tune(p)[1], TUNE.replace("mass: 3.0", "mass: 010")),
        (lambda p: load_study(p)[1], STUDY.replace("mass: 3.0", "mass: 010")),
    ]:
        path = tmp_path / "in.yaml"
        path.write_text(content)
        assert loader(path).plant.mass == 10.0
    vehicle, load = _vehicle_preset(tmp_path, "surrogate", monkeypatch)
    vehicle.write_text(VEHICLE.replace("mass: 2.0", "mass: 010"))
    assert load().vehicle.mass == 10.0
    monkeypatch.undo()
    presets.available.cache_clear()
    presets._load.cache_clear()
    controller = tmp_path / "ctl"
    controller.mkdir()
    _, load = _controller_preset(controller, "surrogate")
    (controller / "mine.yaml").write_text(CONTROLLER.replace("kp: 50.0", "kp: 010"))
    assert load().controllers[0].kp.z == 10.0
    scenario, _ = apply_overrides(make_scenario(), ["mass=010"])
    assert scenario.plant.mass == 10.0
    rule = parse_rule("fbl.z_rmse <= 010 * fosmc.z_rmse")
    assert rule.evaluate({"fbl": {"z_rmse": 10.0}, "fosmc": {"z_rmse": 1.0}}) == (10.0, 10.0, True)


def test_010_in_a_baseline_is_refused_as_json_does(tmp_path):
    path = tmp_path / "baseline.json"
    path.write_text(json.dumps(BASELINE)[:-1] + ', "extra": 010}')
    with pytest.raises(InputError, match="not valid JSON"):
        load_baseline(path)


def test_1e_minus_2_is_a_number_for_vectors_and_gains(tmp_path):
    text = SCENARIO.replace("plant: {mass: 3.0}", "plant: {drag: [1e-2, 1e-2, 2e-2]}")
    path = tmp_path / "s.yaml"
    path.write_text(text)
    assert load_scenario(path).plant.drag == (0.01, 0.01, 0.02)
    scenario, _ = apply_overrides(make_scenario(), ["controllers.fbl.kd=1e-2"])
    assert scenario.controllers[0].kd.z == 0.01
