"""The one lifecycle of sweep, tune and study folders (experiments.runner): damaged manifests,
format versions, older manifests that still resume, and held-out sets that are not held out."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
import yaml
from support import TUNE_BASE, TUNE_BLOCK, invoke

from quadsim.experiments.runner import FORMAT_VERSION, manifest_format
from quadsim.experiments.study import StudySpec, plan_study, run_study
from quadsim.experiments.tuning import TuneError, TuneSpec, build_tune, run_tune
from quadsim.schema import scenario_from_dict


def _sweep(path: Path, out: Path):
    return invoke("sweep", str(path), "-o", str(out), "-q", "-p", "beta=0.3,0.6")


def _tune(path: Path, out: Path):
    return invoke("tune", str(path), "-o", str(out), "-q")


def _folder(out: Path) -> Path:
    (folder,) = [p for p in out.iterdir() if p.is_dir()]
    return folder


def _files(folder: Path) -> dict[Path, int]:
    """Modification times of the folder's files (the lock file holds its holder's pid)."""
    return {
        p: p.stat().st_mtime_ns for p in folder.rglob("*") if p.is_file() and "lock" not in p.name
    }


# -- the format -----------------------------------------------------------------------------


@pytest.mark.parametrize("command, kind", [("sweep", "sweep"), ("tune", "tune")])
def test_manifests_carry_their_format(sweep_file, tune_file, tmp_path, command, kind):
    out = tmp_path / "o"
    result = _sweep(sweep_file, out) if command == "sweep" else _tune(tune_file, out)
    assert result.exit_code == 0, result.output
    manifest = json.loads((_folder(out) / "manifest.json").read_text())
    assert manifest["format"] == f"quadsim-{kind}/{FORMAT_VERSION}" == manifest_format(kind)
    assert manifest["kind"] == kind


# -- damaged manifests: exit 2, the folder named, what to do, no traceback -------------------

DAMAGE = {
    "empty": (lambda text: "", "is empty"),
    "truncated": (lambda text: text[: len(text) // 2], "is not valid JSON"),
    "not an object": (lambda text: "[1, 2, 3]\n", "holds a JSON array"),
    "another kind": (
        lambda text: json.dumps({**json.loads(text), "format": "quadsim-run/1"}),
        "is the manifest of a run",
    ),
    "foreign": (lambda text: json.dumps({"hello": "world"}), "is not a quadsim manifest"),
    "future format": (
        lambda text: json.dumps({**json.loads(text), "format": "FORMAT/2"}),
        "was written by a newer quadsim",
    ),
    "missing keys": (
        lambda text: json.dumps({k: v for k, v in json.loads(text).items() if k != "fingerprint"}),
        "lacks fingerprint",
    ),
    "not UTF-8": (lambda text: text.replace("}", "\udcff}", 1), "is not UTF-8 text (byte 0xff"),
}


@pytest.mark.parametrize("damage", list(DAMAGE))
@pytest.mark.parametrize("command", ["sweep", "tune"])
def test_damaged_manifest_is_refused_naming_the_folder(
    sweep_file, tune_file, tmp_path, command, damage
):
    out = tmp_path / "o"
    run = (lambda: _sweep(sweep_file, out)) if command == "sweep" else lambda: _tune(tune_file, out)
    assert run().exit_code == 0
    folder = _folder(out)
    manifest = folder / "manifest.json"
    change, expected = DAMAGE[damage]
    kind = "sweep" if command == "sweep" else "tune"
    text = change(manifest.read_text()).replace("FORMAT", f"quadsim-{kind}")
    manifest.write_bytes(text.encode("utf-8", errors="surrogateescape"))
    before = _files(folder)
    result = run()
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    text = " ".join(result.output.split())
    assert "Traceback" not in text
    assert str(folder) in text and "manifest.json" in text and expected in text
    assert "remove the folder" in text and "another --out" in text
    assert _files(folder) == before  # refused before anything ran or was rewritten


@pytest.mark.parametrize("command", ["sweep", "tune"])
def test_manifest_written_before_the_format_field_still_resumes(
    sweep_file, tune_file, tmp_path, command
):
    out = tmp_path / "o"
    run = (lambda: _sweep(sweep_file, out)) if command == "sweep" else lambda: _tune(tune_file, out)
    assert run().exit_code == 0
    folder = _folder(out)
    manifest = json.loads((folder / "manifest.json").read_text())
    del manifest["format"]
    (folder / "manifest.json").write_text(json.dumps(manifest))
    again = run()
    assert again.exit_code == 0, again.output
    assert json.loads((folder / "manifest.json").read_text())["format"].endswith("/1")
    if command == "sweep":
        assert "0 chunk(s) run, 1 reused" in " ".join(again.output.split())
    else:
        assert "30 (30 from the folder)" in again.output  # replayed, nothing simulated


def test_a_manifest_larger_than_a_user_file_is_read(tmp_path):
    """A sweep's manifest lists every point: about 16 MB at the largest sweep, more than the
    reader's cap for the files users write (foundation.files.MAX_FILE_BYTES)."""
    from quadsim.experiments.runner import read_manifest
    from quadsim.experiments.sweep_run import SWEEP
    from quadsim.foundation.files import MAX_FILE_BYTES

    points = list(range(1_000_000))
    manifest = {"format": "quadsim-sweep/1", "kind": "sweep", "fingerprint": "0123456789"}
    manifest["chunks"] = [{"index": 0, "points": points, "status": "done"}]
    (tmp_path / "manifest.json").write_text(json.dumps(manifest, indent=2))
    assert (tmp_path / "manifest.json").stat().st_size > MAX_FILE_BYTES
    assert read_manifest(SWEEP, tmp_path)["chunks"][0]["points"] == points


def test_tuning_run_resumes_an_older_manifest_without_max_sims(tmp_path):
    plan = build_tune(TuneSpec(name="kp", **TUNE_BLOCK), scenario_from_dict(TUNE_BASE))
    first = run_tune(plan, tmp_path, plot=False)
    path = first.folder / "manifest.json"
    manifest = json.loads(path.read_text())
    del manifest["format"]
    manifest["options"] = {"max_memory": manifest["options"]["max_memory"]}  # as recorded before
    path.write_text(json.dumps(manifest))
    again = run_tune(plan, tmp_path, plot=False)
    assert again.simulated == 0
    with pytest.raises(TuneError, match="--chunk-sims"):  # an older run had no bound
        run_tune(plan, tmp_path, plot=False, max_sims=2)


def test_tuning_lock_names_the_holder(tune_file, tmp_path):
    from quadsim.experiments.tuning import LOCK_FILE
    from quadsim.foundation.storage import FolderLock

    out = tmp_path / "o"
    assert _tune(tune_file, out).exit_code == 0
    with FolderLock(_folder(out), LOCK_FILE):
        result = _tune(tune_file, out)
    assert result.exit_code == 2
    assert "another process is running this tuning run now" in " ".join(result.output.split())


# -- studies: the folder lifecycle and the held-out set ---------------------------------------


def _study(holdout: dict, **tune) -> StudySpec:
    return StudySpec.model_validate(
        {
            "name": "tiny",
            "tune": {
                k: v for k, v in {**TUNE_BLOCK, **tune}.items() if k not in ("params", "controller")
            },
            "controllers": {"fbl_paper": {"kp.z": "log(30, 300)"}},
            "holdout": holdout,
        }
    )


@pytest.mark.parametrize(
    "holdout, expected",
    [
        ({"params": {"mass": [3.0, 4.0]}}, "the held-out set is the tuning set"),
        ({"params": {"mass": [2.5, 4.0]}}, "held-out member 1 (mass=4) is tuning member 1"),
    ],
    ids=["equal", "overlapping"],
)
def test_study_refuses_a_holdout_that_shares_tuning_members(tmp_path, holdout, expected):
    base = scenario_from_dict(TUNE_BASE)
    with pytest.raises(TuneError) as info:
        run_study(_study(holdout), base, tmp_path)
    text = info.value.format()
    assert "study.holdout" in text and "study.tune.robustness" in text and expected in text
    assert not any(tmp_path.iterdir())  # refused before anything was written


def test_study_with_a_disjoint_holdout_plans(tmp_path):
    _, plans = plan_study(_study({"params": {"mass": [2.5, 3.5]}}), scenario_from_dict(TUNE_BASE))
    assert list(plans) == ["fbl_paper"]


def test_study_cli_refuses_an_equal_holdout(tmp_path):
    study = {
        "name": "tiny",
        "tune": {k: v for k, v in TUNE_BLOCK.items() if k not in ("params", "controller")},
        "controllers": {"fbl_paper": {"kp.z": "log(30, 300)"}},
        "holdout": {"params": {"mass": "3, 4"}},
    }
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump({**TUNE_BASE, "study": study}))
    result = invoke("tune", str(path), "-o", str(tmp_path / "o"), "-q")
    assert result.exit_code == 2, result.output
    text = " ".join(result.output.split())
    assert "study.holdout" in text and "the held-out set is the tuning set" in text
    assert "Traceback" not in text and not (tmp_path / "o").exists()


def test_study_folder_is_a_resumable_job(tmp_path):
    spec = _study({"params": {"mass": [2.5, 3.5]}})
    base = scenario_from_dict(TUNE_BASE)
    table = run_study(spec, base, tmp_path)
    folder = tmp_path / "tiny"
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["format"] == "quadsim-study/1" and manifest["status"] == "complete"
    again = run_study(spec, base, tmp_path)  # every tuning run replays
    pd.testing.assert_frame_equal(again, table)
    other = _study({"params": {"mass": [2.5, 3.5]}}, budget=40)
    with pytest.raises(TuneError, match="fingerprint"):
        run_study(other, base, tmp_path)
