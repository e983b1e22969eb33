"""Tests of the regression gate: rule grammar, tolerances, baseline files and exit codes.

Most tests use small synthetic summaries (the gate only reads ``summary.parquet``); one test
simulates the CI suite's mass-mismatch case with the real and a detuned FOSMC and checks the
committed baseline passes the first and fails the second.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from support import summary_frame, write_baseline, write_results
from typer.testing import CliRunner

from quadsim.cli.app import app
from quadsim.gate.baseline import Baseline, Tolerance, load_baseline
from quadsim.gate.cases import CompareError
from quadsim.gate.comparison import compare
from quadsim.gate.rules import parse_rule
from quadsim.results.tables import load_summaries

ROOT = Path(__file__).resolve().parents[2]
SUITE = ROOT / "scenarios" / "ci"
runner = CliRunner()


# ------------------------------------------------------------------------------ grammar


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        # Values a.m = 3, b.m = 5 give closed-form results of ordinary precedence.
        ("a.m + b.m * 2 == 13", (13.0, 13.0)),
        ("(a.m + b.m) * 2 == 16", (16.0, 16.0)),
        ("a.m - b.m - 1 < 0", (-3.0, 0.0)),  # left-associative: (3 - 5) - 1
        ("b.m / a.m / 2 > 0", (5 / 6, 0.0)),  # left-associative: (5 / 3) / 2
        ("-a.m * -2 >= 6", (6.0, 6.0)),
        ("2.5e-1 * b.m <= a.m", (1.25, 3.0)),
    ],
)
def test_rule_arithmetic_follows_precedence(text, expected):
    rule = parse_rule(text)
    rows = {"a": {"m": 3.0}, "b": {"m": 5.0}}
    left, right, holds = rule.evaluate(rows)
    assert (left, right) == pytest.approx(expected, rel=1e-15)
    assert holds


def test_rule_comparisons_and_nan():
    rows = {"a": {"m": 1.0, "u": math.nan}, "b": {"m": 2.0}}
    assert parse_rule("a.m < b.m").evaluate(rows)[2]
    assert not parse_rule("a.m > b.m").evaluate(rows)[2]
    assert not parse_rule("a.m == b.m").evaluate(rows)[2]
    # An undefined metric satisfies no rule, in either direction.
    assert not parse_rule("a.u <= b.m").evaluate(rows)[2]
    assert not parse_rule("a.u > b.m").evaluate(rows)[2]


def test_rule_scope_and_hyphenated_controller():
    rule = parse_rule("paper_square.v2: fosmc-b.z_rmse <= 0.5*fbl.z_rmse-0.1")
    assert rule.scope == "paper_square.v2"
    assert [r.text() for r in rule.refs] == ["fosmc-b.z_rmse", "fbl.z_rmse"]
    left, right, _ = rule.evaluate({"fosmc-b": {"z_rmse": 1.0}, "fbl": {"z_rmse": 4.0}})
    assert (left, right) == (1.0, 1.9)


@pytest.mark.parametrize(
    "text",
    [
        "fosmc.z_rmse",
        "fosmc.z_rmse <=",
        "1 < 2",
        "a.m <= 2 ** 3",
        "__import__('os') < 1",
        "(a.m < 3",
        "a.m < b.m < 3",
        "a.m <= b.m )",
    ],
)
def test_malformed_rules_are_rejected(text):
    with pytest.raises(CompareError) as info:
        parse_rule(text)
    assert text in info.value.format()


# ------------------------------------------------------------------------------ tolerances


def test_tolerance_is_isclose_criterion():
    tol = Tolerance(abs=0.1, rel=0.01)
    assert tol.allows(10.0 + 0.2 - 1e-12, 10.0)  # 0.1 + 0.01 * 10
    assert not tol.allows(10.0 + 0.2 + 1e-12, 10.0)
    assert tol.allows(math.nan, math.nan)
    assert not tol.allows(math.nan, 1.0)
    assert not tol.allows(1.0, math.nan)


def test_update_baseline_round_trip_keeps_rules_and_nan(tmp_path):
    frame = summary_frame(hover4__fbl__x_overshoot_pct=math.nan)
    path = write_baseline(tmp_path, frame, rules=["fosmc.z_rmse <= fbl.z_rmse"])
    baseline = load_baseline(path)
    assert [r.text for r in baseline.rules] == ["fosmc.z_rmse <= fbl.z_rmse"]
    assert baseline.values["square4"]["fbl"]["z_ss_error_pct"] == 2.8
    assert math.isnan(baseline.values["hover4"]["fbl"]["x_overshoot_pct"])
    assert compare(frame, baseline).ok
    # No temporary files are left next to the baseline after the atomic rewrite.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["baseline.json"]


def test_sweep_summary_cases_include_parameters():
    frame = pd.concat([summary_frame().assign(param_mass=m) for m in (3.0, 4.0)])
    frame.loc[(frame.param_mass == 4.0) & (frame.controller == "fosmc"), "z_rmse"] = 1.0
    baseline = Baseline(
        metrics=["z_rmse"],
        values={"hover4[mass=3]": {"fosmc": {"z_rmse": 0.05}}, "hover4[mass=4]": {}},
    )
    outcome = compare(frame, baseline, ["fosmc.z_rmse <= fbl.z_rmse"])
    cases = [c["case"] for c in outcome.rule_checks if not c["holds"]]
    assert cases == ["hover4[mass=4]", "square4[mass=4]"]
    assert [c["ok"] for c in outcome.tolerance_checks] == [True]


# ------------------------------------------------------------------------------ exit codes


def test_exit_0_when_everything_holds(tmp_path):
    frame = summary_frame()
    baseline = write_baseline(
        tmp_path, frame, rules=["fosmc.z_ss_error_pct <= 0.2 * fbl.z_ss_error_pct"]
    )
    # A change within tolerance (half of abs + rel |b|) still passes.
    moved = summary_frame(square4__fosmc__z_rmse=0.1 + 0.5 * (1e-6 + 0.02 * 0.1))
    result = runner.invoke(
        app, ["compare", str(write_results(tmp_path, moved)), "-b", str(baseline)]
    )
    assert result.exit_code == 0, result.output
    assert "PASS" in result.output


def test_exit_1_when_a_metric_moves_beyond_tolerance(tmp_path):
    frame = summary_frame()
    baseline = write_baseline(tmp_path, frame)
    moved = summary_frame(square4__fosmc__z_rmse=0.1 + 2 * (1e-6 + 0.02 * 0.1))
    args = ["compare", str(write_results(tmp_path, moved)), "-b", str(baseline), "--json"]
    result = runner.invoke(app, args)
    assert result.exit_code == 1, result.output
    report = json.loads(result.output)
    assert not report["ok"]
    assert [(m["case"], m["controller"], m["metric"]) for m in report["moved"]] == [
        ("square4", "fosmc", "z_rmse")
    ]
    assert report["moved"][0]["baseline"] == 0.1


def test_exit_1_when_a_rule_fails(tmp_path):
    frame = summary_frame(hover4__fosmc__x_overshoot_pct=12.0)
    rule = "fosmc.x_overshoot_pct <= fbl.x_overshoot_pct"
    result = runner.invoke(
        app, ["compare", str(write_results(tmp_path, frame)), "-r", rule, "--json"]
    )
    assert result.exit_code == 1, result.output
    checks = json.loads(result.output)["rules"]
    assert [(c["case"], c["holds"]) for c in checks] == [("hover4", False), ("square4", True)]


def test_exit_1_when_a_baseline_case_is_missing(tmp_path):
    baseline = write_baseline(tmp_path, summary_frame())
    only_hover = summary_frame().query("scenario == 'hover4'")
    result = runner.invoke(
        app, ["compare", str(write_results(tmp_path, only_hover)), "-b", str(baseline)]
    )
    assert result.exit_code == 1
    assert "square4" in result.output


@pytest.mark.parametrize(
    ("mutate", "named"),
    [
        (lambda d: "{not json", "not valid JSON"),
        (lambda d: {**d, "format": "v0"}, "quadsim-baseline/1"),
        (lambda d: {**d, "tolerances": {"z_rmse": {"abs": -1}}}, "tolerances.z_rmse.abs"),
        (lambda d: {**d, "metrics": ["z_rmse", "no_such_metric"]}, "no_such_metric"),
        (lambda d: {**d, "rules": ["fosmc.z_rmse <=> 1"]}, "rules[0]"),
        (lambda d: {**d, "extra": 1}, "extra"),
    ],
)
def test_exit_2_on_malformed_baseline(tmp_path, mutate, named):
    frame = summary_frame()
    path = write_baseline(tmp_path, frame)
    data = mutate(json.loads(path.read_text()))
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    result = runner.invoke(app, ["compare", str(write_results(tmp_path, frame)), "-b", str(path)])
    assert result.exit_code == 2
    assert named in result.output
    assert "Traceback" not in result.output


@pytest.mark.parametrize(
    ("rule", "named", "valid"),
    [
        ("fosmc.z_rmse <=", "ends too early", "controller.metric"),
        ("fosmc.z_rmse <= lqr.z_rmse", "unknown controller 'lqr'", "fbl, fosmc"),
        ("fosmc.z_rms <= fbl.z_rmse", "unknown metric 'z_rms'", "z_rmse"),
        ("circle: fosmc.z_rmse <= fbl.z_rmse", "unknown scenario 'circle'", "hover4, square4"),
    ],
)
def test_exit_2_on_malformed_or_unknown_rule(tmp_path, rule, named, valid):
    results = write_results(tmp_path, summary_frame())
    result = runner.invoke(app, ["compare", str(results), "-r", rule])
    assert result.exit_code == 2
    assert named in result.output and valid in result.output


def test_exit_2_on_missing_results(tmp_path):
    result = runner.invoke(app, ["compare", str(tmp_path / "nowhere"), "-r", "a.m < 1"])
    assert result.exit_code == 2
    assert "does not exist" in result.output


# ------------------------------------------------------------------------------ the real gate


@pytest.fixture(scope="module")
def step_case_summaries():
    """ci_step_4kg with the real FOSMC and with a detuned one (tiny gains), in one batch."""
    from quadsim.schema import scenario_from_dict
    from quadsim.simulation.batch import simulate

    data = yaml.safe_load((SUITE / "ci_step_4kg.yaml").read_text())
    real = scenario_from_dict(data)
    detuned_data = json.loads(json.dumps(data))
    detuned_data["controllers"] = [
        "fbl_paper",
        {"preset": "fosmc_paper", "lambda": 0.5, "eta": 0.5, "k": 0.05},
    ]
    detuned = scenario_from_dict(detuned_data)
    summary = simulate([real, detuned]).summary
    run_ids = list(dict.fromkeys(summary["run_id"]))
    assert len(run_ids) == 2
    return tuple(summary[summary["run_id"] == r].reset_index(drop=True) for r in run_ids)


def _suite_baseline_for(case: str) -> Baseline:
    """The committed baseline restricted to one case of the suite (and its rules)."""
    full = load_baseline(SUITE / "baseline.json")
    rules = [r for r in full.rules if r.scope == case]
    return Baseline(full.metrics, full.tolerances, rules, {case: full.values[case]}, full.path)


def test_committed_gate_passes_on_real_fosmc(step_case_summaries):
    real, _ = step_case_summaries
    outcome = compare(real, _suite_baseline_for("ci_step_4kg"))
    assert outcome.ok, outcome.failures
    assert len(outcome.rule_checks) == 2


def test_committed_gate_fails_on_detuned_fosmc(step_case_summaries, tmp_path):
    _, detuned = step_case_summaries
    outcome = compare(detuned, _suite_baseline_for("ci_step_4kg"))
    broken = {c["rule"] for c in outcome.rule_checks if not c["holds"]}
    assert "ci_step_4kg: fosmc.z_ss_error_pct <= 0.5 * fbl.z_ss_error_pct" in broken
    moved = {c["metric"] for c in outcome.tolerance_checks if not c["ok"]}
    assert "z_ss_error_pct" in moved
    # FBL is the same controller in both runs: none of its metrics may move.
    assert all(c["ok"] for c in outcome.tolerance_checks if c["controller"] == "fbl")
    # Through the command line the same detuned results exit 1.
    folder = tmp_path / "detuned" / "ci_step_4kg-x"
    folder.mkdir(parents=True)
    detuned.to_parquet(folder / "summary.parquet", index=False)
    baseline = tmp_path / "baseline.json"
    shutil.copy(SUITE / "baseline.json", baseline)
    result = runner.invoke(app, ["compare", str(folder), "-b", str(baseline)])
    assert result.exit_code == 1
    assert np.isfinite(detuned["z_ss_error_pct"]).all()
    assert load_summaries(folder)["controller"].tolist() == ["fbl", "fosmc"]
