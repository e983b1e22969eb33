"""``quadsim run``, ``validate`` and ``--version`` through typer's test runner."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
import yaml
from support import CLI_SCENARIO as SCENARIO
from support import REQUIRED_SUMMARY, REQUIRED_TIMESERIES, invoke

import quadsim
from quadsim.schema import load_scenario


@pytest.fixture
def scenario_file(tmp_path) -> Path:
    path = tmp_path / "cli_short.yaml"
    path.write_text(SCENARIO)
    return path


def test_run_writes_the_result_folder(scenario_file, tmp_path):
    out = tmp_path / "results"
    result = invoke("run", str(scenario_file), "--out", str(out), "--quiet")
    assert result.exit_code == 0, result.output
    spec = load_scenario(scenario_file)
    folder = out / f"cli_short-{spec.fingerprint()}"
    assert folder.is_dir()
    assert {p.name for p in folder.iterdir()} == {
        "summary.parquet", "timeseries.parquet", "manifest.json", "scenario.yaml",
    }  # fmt: skip
    assert str(folder) in result.output.replace("\n", "")

    summary = pd.read_parquet(folder / "summary.parquet")
    assert set(REQUIRED_SUMMARY) <= set(summary.columns), set(REQUIRED_SUMMARY) - set(summary)
    assert summary["controller"].tolist() == ["fbl", "fosmc"]
    assert not summary["diverged"].any()
    # The heavier plant sags under both laws, so the altitude error is visibly non-zero.
    assert (summary["z_ss_error_abs"] > 0).all()

    ts = pd.read_parquet(folder / "timeseries.parquet")
    assert set(REQUIRED_TIMESERIES) <= set(ts.columns), set(REQUIRED_TIMESERIES) - set(ts)
    # 100 steps, every 2nd kept (0, 2, ..., 100): 51 rows per controller.
    assert len(ts) == 2 * 51
    assert ts["step"].max() == 100 and ts["t"].max() == pytest.approx(0.5)
    assert (ts["wind_x"] == 1.0).all()
    assert (ts["run_id"] == spec.fingerprint()).all()

    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["fingerprint"] == spec.fingerprint()
    assert manifest["provenance"]["quadsim"] == quadsim.__version__
    # The stored scenario reproduces the run: it validates to the same fingerprint.
    stored = load_scenario(folder / "scenario.yaml")
    assert stored.fingerprint() == spec.fingerprint()


def test_second_identical_run_does_not_overwrite(scenario_file, tmp_path):
    out = tmp_path / "results"
    assert invoke("run", str(scenario_file), "--out", str(out), "-q").exit_code == 0
    first = next(out.iterdir())
    before = {p.name: p.read_bytes() for p in first.iterdir()}
    assert invoke("run", str(scenario_file), "--out", str(out), "-q").exit_code == 0
    folders = sorted(p for p in out.iterdir() if not p.name.startswith("."))
    assert len(folders) == 2
    assert {p.name: p.read_bytes() for p in first.iterdir()} == before
    second = next(p for p in folders if p != first)
    assert second.name.startswith(first.name)
    assert (second / "summary.parquet").exists()


def test_validate_prints_the_resolved_scenario(scenario_file):
    result = invoke("validate", str(scenario_file))
    assert result.exit_code == 0, result.output
    body = "\n".join(line for line in result.output.splitlines() if not line.startswith("#"))
    resolved = yaml.safe_load(body)
    spec = load_scenario(scenario_file)
    assert resolved == spec.resolved()
    # Presets are expanded: the vehicle's mass and the FOSMC order are spelled out.
    assert resolved["vehicle"]["mass"] == 2.0
    assert resolved["controllers"][1]["beta"]["z"] == 0.5
    assert spec.fingerprint() in result.output


def test_version():
    result = invoke("--version")
    assert result.exit_code == 0
    assert result.output.strip() == f"quadsim {quadsim.__version__}"
