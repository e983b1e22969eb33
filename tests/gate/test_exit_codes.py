"""``quadsim compare`` exits 0 when the gate passes, 1 when it fails and 2 for bad input, so CI
can tell a regression from a broken job: every kind of bad input is 2, never 1, and is one
message without a traceback."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pandas as pd
import pytest
from support import ROOT, summary_frame, write_baseline, write_results
from typer.testing import CliRunner

from quadsim.cli.app import app


def invoke(*args) -> tuple[int, str]:
    result = CliRunner().invoke(app, [str(a) for a in args])
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(
        result.exception
    )
    return result.exit_code, result.output


@pytest.fixture
def results(tmp_path) -> Path:
    return write_results(tmp_path, summary_frame())


@pytest.fixture
def baseline(tmp_path) -> Path:
    return write_baseline(tmp_path, summary_frame())


RULE = "fosmc.z_ss_error_pct <= fbl.z_ss_error_pct"


def _results_file(tmp_path: Path, content: bytes | pd.DataFrame) -> Path:
    folder = tmp_path / "bad"
    folder.mkdir()
    path = folder / "summary.parquet"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        content.to_parquet(path)
    return folder


def _truncated(tmp_path: Path) -> Path:
    folder = _results_file(tmp_path, summary_frame())
    path = folder / "summary.parquet"
    path.write_bytes(path.read_bytes()[:300])
    return folder


#: Bad results: (make the RESULTS argument, a fragment of the message).
BAD_RESULTS = {
    "missing folder": (lambda t: t / "nowhere", "does not exist"),
    "a file": (lambda t: _file(t), "not a folder"),
    "no summary.parquet": (lambda t: _empty_folder(t), "no summary.parquet"),
    "not Parquet": (lambda t: _results_file(t, b"PAR1 not really"), "not a readable Parquet"),
    "truncated Parquet": (_truncated, "not a readable Parquet"),
    "foreign columns": (
        lambda t: _results_file(t, pd.DataFrame({"x": [1.0]})),
        "missing run_id, scenario, controller, diverged",
    ),
    "no controller column": (
        lambda t: _results_file(t, summary_frame().drop(columns="controller")),
        "missing controller",
    ),
    "a metric as text": (
        lambda t: _results_file(t, summary_frame().assign(z_rmse="0.05")),
        "z_rmse: holds text, not numbers",
    ),
}


def _file(tmp_path: Path) -> Path:
    path = tmp_path / "results.txt"
    path.write_text("not results\n")
    return path


def _empty_folder(tmp_path: Path) -> Path:
    (tmp_path / "empty").mkdir()
    return tmp_path / "empty"


@pytest.mark.parametrize("kind", BAD_RESULTS)
def test_bad_results_exit_2(kind, tmp_path, baseline):
    make, fragment = BAD_RESULTS[kind]
    code, text = invoke("compare", make(tmp_path), "-b", baseline, "-r", RULE)
    assert code == 2, text
    assert "Traceback" not in text and fragment in text, text


def _baseline_with(tmp_path: Path, baseline: Path, **changes) -> Path:
    data = json.loads(baseline.read_text())
    data.update(changes)
    path = tmp_path / "changed.json"
    path.write_text(json.dumps(data))
    return path


#: Bad baselines: (make the --baseline argument, a fragment of the message).
BAD_BASELINES = {
    "missing file": (lambda t, b: t / "nowhere.json", "cannot read"),
    "a folder": (lambda t, b: t, "is a folder"),
    "not JSON": (lambda t, b: _text(t, "{not json"), "not valid JSON"),
    "empty": (lambda t, b: _text(t, ""), "not valid JSON"),
    "wrong format": (lambda t, b: _baseline_with(t, b, format="other/1"), "format"),
    "unknown metric": (
        lambda t, b: _baseline_with(t, b, metrics=["z_rmse", "no_such_metric"]),
        "no_such_metric",
    ),
    "bad tolerance": (
        lambda t, b: _baseline_with(t, b, tolerances={"default": {"abs": -1}}),
        "a number >= 0",
    ),
    "bad rule inside": (lambda t, b: _baseline_with(t, b, rules=["fosmc.z_rmse <<= 1"]), "rules"),
}


def _text(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "text.json"
    path.write_text(text)
    return path


@pytest.mark.parametrize("kind", BAD_BASELINES)
def test_bad_baseline_exit_2(kind, tmp_path, results, baseline):
    make, fragment = BAD_BASELINES[kind]
    code, text = invoke("compare", results, "-b", make(tmp_path, baseline))
    assert code == 2, text
    assert "Traceback" not in text and fragment in text, text


BAD_RULES = {
    "syntax": ("fosmc.z_rmse <=", "rule"),
    "unknown controller": ("nobody.z_rmse <= fbl.z_rmse", "unknown controller 'nobody'"),
    "unknown metric": ("fosmc.no_metric <= fbl.z_rmse", "unknown metric 'no_metric'"),
    "unknown scenario": ("nowhere: fosmc.z_rmse <= fbl.z_rmse", "unknown scenario"),
}


@pytest.mark.parametrize("kind", BAD_RULES)
def test_bad_rule_exit_2(kind, results):
    rule, fragment = BAD_RULES[kind]
    code, text = invoke("compare", results, "-r", rule)
    assert code == 2, text
    assert "Traceback" not in text and fragment in text, text


def test_nothing_to_check_exit_2(results):
    code, text = invoke("compare", results)
    assert code == 2 and "nothing to check" in text, text


def test_update_without_baseline_exit_2_before_reading(tmp_path):
    code, text = invoke("compare", tmp_path / "nowhere", "--update-baseline")
    assert code == 2 and "--baseline" in text and "does not exist" not in text, text


def test_pass_is_0_and_failures_are_1(results, baseline, tmp_path):
    assert invoke("compare", results, "-b", baseline, "-r", RULE)[0] == 0
    assert invoke("compare", results, "-r", "fosmc.z_rmse > fbl.z_rmse")[0] == 1
    moved = write_results(tmp_path, summary_frame(hover4__fosmc__z_rmse=0.5), "moved")
    assert invoke("compare", moved, "-b", baseline)[0] == 1


def test_the_exit_codes_are_documented_in_the_help_and_the_docs():
    code, text = invoke("compare", "--help")
    assert code == 0
    flat = " ".join(text.split())
    for fragment in ("0 when every check passes", "1 when the gate fails", "2 for bad input"):
        assert fragment in flat, flat
    docs = (ROOT / "docs" / "outputs.md").read_text()
    assert re.search(r"\| *0 *\|.*pass", docs) and re.search(r"\| *1 *\|.*gate", docs)
    assert re.search(r"\| *2 *\|.*bad input", docs)
