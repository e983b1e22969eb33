"""``--set`` on sweeps, tuning runs and studies: the base scenario changed as ``run`` changes it.

The independent way to make the same change is to edit the file: a sweep (a tuning run) with
``--set plant.mass=3.5`` must compute exactly what the sweep (the tuning run) of the edited
file computes. The overrides are recorded, a resume with other ones is refused naming
``--set``, and a ``--set`` of a field the sweep or the tuning run also sets is refused naming
both.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pandas as pd
import pytest
import yaml
from support import SWEEP_BASE
from typer.testing import CliRunner

from quadsim.cli.app import app
from quadsim.experiments.study import build_study, load_study, merge_study
from quadsim.experiments.tuning import TuneError, TuneSpec, merge_spec


def invoke(*args) -> tuple[int, str]:
    result = CliRunner().invoke(app, [str(a) for a in args], env={"COLUMNS": "300"})
    text = result.output + (result.stderr if result.stderr_bytes is not None else "")
    assert "Traceback" not in text
    return result.exit_code, text


def _write(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture
def files(tmp_path) -> tuple[Path, Path]:
    """The base scenario, and the same with plant.mass edited to 3.5 kg (same name)."""
    edited = copy.deepcopy(SWEEP_BASE)
    edited["plant"]["mass"] = 3.5
    (tmp_path / "edited").mkdir()
    return _write(tmp_path / "short.yaml", SWEEP_BASE), _write(
        tmp_path / "edited" / "short.yaml", edited
    )


def _only(folder: Path) -> Path:
    (child,) = [p for p in folder.iterdir() if p.is_dir()]
    return child


SWEEP = ["-p", "beta=0.3,0.6", "-q"]


# --- sweeps --------------------------------------------------------------------------------


def test_sweep_with_set_equals_the_sweep_of_the_edited_file(files, tmp_path):
    base, edited = files
    code, text = invoke("sweep", base, *SWEEP, "-o", tmp_path / "set", "--set", "plant.mass=3.5")
    assert code == 0, text
    code, text = invoke("sweep", edited, *SWEEP, "-o", tmp_path / "edit")
    assert code == 0, text
    with_set, with_edit = _only(tmp_path / "set"), _only(tmp_path / "edit")
    assert with_set.name == with_edit.name  # the same sweep of the same base, by name
    summary = pd.read_parquet(with_set / "summary.parquet")
    pd.testing.assert_frame_equal(summary, pd.read_parquet(with_edit / "summary.parquet"))
    assert (summary["plant_mass"] == 3.5).all()
    manifest = json.loads((with_set / "manifest.json").read_text())
    assert manifest["overrides"] == [
        {"set": "plant.mass=3.5", "value": 3.5, "addresses": ["plant.mass"]}
    ]
    edited_manifest = json.loads((with_edit / "manifest.json").read_text())
    assert manifest["base_scenario"] == edited_manifest["base_scenario"]
    assert edited_manifest["overrides"] == []
    # The overrides are part of the fingerprint (a no-op --set changes it too).
    assert manifest["fingerprint"] != edited_manifest["fingerprint"]


def test_sweep_resume_with_other_set_is_refused_naming_the_option(files, tmp_path):
    base, _ = files
    out = tmp_path / "o"
    assert invoke("sweep", base, *SWEEP, "-o", out, "--set", "plant.mass=3.5")[0] == 0
    folder = _only(out)
    files_before = sorted(p.name for p in folder.rglob("*"))
    manifest_before = (folder / "manifest.json").read_bytes()
    for other in (["--set", "plant.mass=3.0"], [], ["--set", "plant.mass=3.5", "-s", "seed=2"]):
        code, text = invoke("sweep", base, *SWEEP, "-o", out, *other)
        assert code == 2, text
        assert "- --set: this sweep was started with --set plant.mass=3.5, now" in text
        assert "resuming would mix results of both" in text
    assert sorted(p.name for p in folder.rglob("*")) == files_before
    assert (folder / "manifest.json").read_bytes() == manifest_before
    # The same change written with the short name is the same sweep: it resumes.
    code, text = invoke("sweep", base, *SWEEP, "-o", out, "--set", "mass=3.5")
    assert code == 0, text
    assert "0 chunk(s) run, 1 reused" in text


@pytest.mark.parametrize(
    "params, item, names",
    [
        (["-p", "mass=2,3"], "plant.mass=3", ["plant.mass", "'mass'"]),
        (
            ["-p", "beta.z=0.3,0.4"],
            "controllers.fosmc.beta=0.5",
            ["controllers[1].beta", "'beta.z'"],
        ),
        (["-p", "beta=0.3,0.4"], "beta.z=0.5", ["controllers[1].beta.z", "'beta'"]),
        (["-p", "seed=1,2"], "seed=4", ["seed", "'seed'"]),
    ],
)
def test_set_of_a_swept_field_is_refused_naming_both(files, tmp_path, params, item, names):
    base, _ = files
    code, text = invoke("sweep", base, *params, "--set", item, "--dry-run", "-o", tmp_path / "o")
    assert code == 2, text
    assert f"--set {item}: sets {names[0]}, which the sweep parameter {names[1]} also sets" in text
    assert not (tmp_path / "o").exists()


def test_set_of_a_block_does_not_claim_the_fields_it_leaves_to_defaults(files, tmp_path):
    base, _ = files
    args = ["sweep", base, "-p", "wind.turbulence.w20=5,10", "--dry-run", "-o", tmp_path / "o"]
    code, text = invoke(*args, "--set", "wind.turbulence={intensity: light}")
    assert code == 0, text
    code, text = invoke(*args, "--set", "wind.turbulence={intensity: light, w20: 3}")
    assert code == 2 and "which the sweep parameter 'wind.turbulence.w20' also sets" in text


def test_sweep_set_is_validated_like_the_file(files, tmp_path):
    base, _ = files
    code, text = invoke("sweep", base, *SWEEP, "-o", tmp_path / "o", "--set", "plant.mass=-1")
    assert code == 2 and str(base) in text
    # The same message as the file's own check of the value, through run's --set.
    _, run_text = invoke("run", base, "-o", tmp_path / "o", "--set", "plant.mass=-1")
    (problem,) = {line for line in run_text.splitlines() if line.startswith("  - plant.mass")}
    assert problem in text.splitlines()
    assert not (tmp_path / "o").exists()


# --- tuning runs ---------------------------------------------------------------------------

TUNE = [
    "--controller", "fbl", "-p", "kp.z=log(10,100)", "--objective", "mean(z_ise)",
    "--robust", "seed=0,1", "--population", "5", "--budget", "20", "-q",
]  # fmt: skip


def test_tune_with_set_equals_the_tune_of_the_edited_file(files, tmp_path):
    base, edited = files
    code, text = invoke("tune", base, *TUNE, "-o", tmp_path / "set", "--set", "plant.mass=3.5")
    assert code == 0, text
    code, text = invoke("tune", edited, *TUNE, "-o", tmp_path / "edit")
    assert code == 0, text
    with_set, with_edit = _only(tmp_path / "set"), _only(tmp_path / "edit")
    history = pd.read_parquet(with_set / "history.parquet")
    pd.testing.assert_frame_equal(history, pd.read_parquet(with_edit / "history.parquet"))
    assert (with_set / "best.yaml").read_text().splitlines()[-20:] == (
        (with_edit / "best.yaml").read_text().splitlines()[-20:]
    )
    manifest = json.loads((with_set / "manifest.json").read_text())
    assert manifest["overrides"][0]["set"] == "plant.mass=3.5"
    assert manifest["base_scenario"]["plant"]["mass"] == 3.5
    member = (with_set / "members" / "member-000.yaml").read_text()
    assert "# --set plant.mass=3.5  ->  plant.mass" in member
    assert yaml.safe_load(member)["plant"]["mass"] == 3.5


def test_tune_resume_with_other_set_is_refused_naming_the_option(files, tmp_path):
    base, _ = files
    out = tmp_path / "o"
    assert invoke("tune", base, *TUNE, "-o", out, "--set", "plant.mass=3.5")[0] == 0
    manifest_before = (_only(out) / "manifest.json").read_bytes()
    code, text = invoke("tune", base, *TUNE, "-o", out, "--set", "plant.mass=3.0")
    assert code == 2, text
    assert (
        "- --set: this run was started with --set plant.mass=3.5, now --set plant.mass=3.0" in text
    )
    assert (_only(out) / "manifest.json").read_bytes() == manifest_before


@pytest.mark.parametrize(
    "item, fragment",
    [
        ("controllers.fbl.kp=30", "which the tuned parameter 'kp.z' also sets"),
        ("seed=3", "which the robustness parameter 'seed' also sets"),
    ],
)
def test_set_of_a_tuned_or_member_field_is_refused_naming_both(files, tmp_path, item, fragment):
    base, _ = files
    code, text = invoke("tune", base, *TUNE, "-o", tmp_path / "o", "--set", item)
    assert code == 2 and f"--set {item}: sets" in text and fragment in text, text
    assert not (tmp_path / "o").exists()


def test_set_of_another_controller_is_not_a_conflict(files, tmp_path):
    base, _ = files
    code, text = invoke(
        "tune", base, *TUNE, "-o", tmp_path / "o", "--set", "controllers.fosmc.beta=0.6"
    )
    assert code == 0, text


def test_merge_spec_merges_robustness_options_into_the_files():
    spec = TuneSpec(robustness={"params": {"mass": "3, 4"}, "samples": None, "seed": 7})
    merged = merge_spec(
        spec, robustness={"params": {"seed": "0, 1"}, "samples": None, "mode": "zip"}
    )
    assert merged.robustness.params == {"mass": "3, 4", "seed": "0, 1"}
    assert (merged.robustness.seed, merged.robustness.mode) == (7, "zip")
    assert spec.robustness.params == {"mass": "3, 4"} and spec.robustness.mode == "grid"
    assert merge_spec(spec, robustness={"params": None, "seed": None}) == spec


# --- studies -------------------------------------------------------------------------------

STUDY = {
    "name": "mini",
    "tune": {
        "objective": "mean(z_ise)",
        "robustness": {"params": {"seed": "0, 1"}},
        "population": 5,
        "budget": 10,
    },
    "controllers": {"fbl_paper": {"kp.z": "log(10, 100)"}, "smc_classical": {"k.z": "log(1, 20)"}},
    "holdout": {"params": {"seed": "5, 6"}},
}


@pytest.fixture
def study_file(tmp_path) -> Path:
    return _write(tmp_path / "study.yaml", {**SWEEP_BASE, "study": STUDY})


def test_study_options_give_a_new_spec_and_leave_the_loaded_one(study_file):
    spec, _ = load_study(study_file)
    before = spec.model_dump()
    merged = merge_study(spec, budget=20, seed=3, name="other", robustness={"seed": 4})
    assert spec.model_dump() == before  # not changed in place
    assert merged.name == "other"
    assert merged.tune["budget"] == 20 and merged.tune["seed"] == 3
    assert merged.tune["robustness"]["params"] == {"seed": "0, 1"}
    assert merged.tune["robustness"]["seed"] == 4
    with pytest.raises(TuneError, match="population"):
        merge_study(spec, population=2)  # checked now, not when the first controller starts
    for option, value in (("controller", "fbl"), ("params", {"kp": "log(1, 2)"})):
        with pytest.raises(TuneError, match=f"--{option.removesuffix('s')}"):
            merge_study(spec, **{option: value})


def test_study_with_set_records_it_and_flies_the_changed_base(study_file, tmp_path):
    code, text = invoke("tune", study_file, "-o", tmp_path / "o", "-q", "--set", "plant.mass=3.5")
    assert code == 0, text
    folder = tmp_path / "o" / "mini"
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["overrides"][0]["set"] == "plant.mass=3.5"
    assert manifest["base_scenario"]["plant"]["mass"] == 3.5
    for tuning in manifest["tuning_folders"].values():
        tuned = json.loads((Path(tuning) / "manifest.json").read_text())
        assert tuned["overrides"] == manifest["overrides"]
        assert tuned["base_scenario"]["plant"]["mass"] == 3.5


def test_study_set_of_a_holdout_field_is_refused_before_tuning(study_file, tmp_path):
    study = build_study(study_file, overrides=["seed=9"])
    assert study is not None
    code, text = invoke("tune", study_file, "-o", tmp_path / "o", "-q", "--set", "seed=9")
    assert code == 2
    assert "which the robustness parameter 'seed' also sets" in text
    data = {**STUDY, "tune": {**STUDY["tune"], "robustness": {}}}
    path = _write(tmp_path / "holdout.yaml", {**SWEEP_BASE, "study": data})
    code, text = invoke("tune", path, "-o", tmp_path / "o", "-q", "--set", "seed=9")
    assert code == 2 and "which the holdout parameter 'seed' also sets" in text, text
    assert not (tmp_path / "o").exists()
