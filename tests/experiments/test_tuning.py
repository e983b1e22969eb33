r"""quadsim tune: known optima, constraints, reproducibility, resume after kill -9, best.yaml.

The test problem has a closed-form optimum. FBL with a PD altitude law (Ki = 0) designed for
m_hat and flying a plant of mass m hovers with the steady-state error

.. math:: e_{ss}(K_p) = g\,(m/\hat m - 1) / K_p

(docs/controllers.md): at equilibrium the thrust m_hat (K_p e + g) must carry m g. Over a
robustness set of masses m_i > m_hat the objective

.. math:: J(K_p) = \overline{e_{ss}} + c K_p = A / K_p + c K_p,
          \qquad A = g\,\overline{(m_i/\hat m - 1)},

is convex with the minimum at :math:`K_p^* = \sqrt{A/c}`, :math:`J^* = 2\sqrt{A c}`. The
hover starts at the reference, so the only transient is the sag towards e_ss; with Kd = 20 1/s
and Kp in [30, 300] its slowest pole is at most 1/0.61 s, so by the 5.4-6 s steady-state window
it has decayed below 1e-4 of e_ss at the box's edge and to round-off near the optimum (poles
faster than 6 1/s). At equilibrium the zero-order hold is exact, so the metric is e_ss to
round-off there.

Tolerances: DE's best after 20 generations of 8 has to be within 1e-3 of Kp* (it lands within
about 1e-6); J is flat at its minimum (J/J* - 1 = (dK/K)^2/2 to first order), so J within 1e-6.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from quadsim.cli.app import app
from quadsim.experiments.objectives import ObjectiveError, parse_constraint, parse_objective
from quadsim.experiments.objectives import aggregate_values as agg_values
from quadsim.experiments.tuning import (
    TuneError,
    TuneSpec,
    build_tune,
    parse_bound,
    run_tune,
    score_summary,
)
from quadsim.schema import load_scenario, scenario_from_dict

G = 9.8  # paper_2kg's gravity [m/s^2]
M_HAT = 2.0  # design mass [kg]
MASSES = (3.0, 4.0)  # robustness set [kg]
A = G * np.mean([m / M_HAT - 1 for m in MASSES])  # [m/s^2]
C = 9.8e-4  # Kp penalty [m s^2]
KP_STAR = math.sqrt(A / C)  # 86.6 1/s^2
J_STAR = 2 * math.sqrt(A * C)

BASE = dict(
    name="kp_test",
    duration=6.0,
    dt=0.005,
    vehicle="paper_2kg",
    plant={"mass": 4.0},
    trajectory={"type": "hover", "position": [0.0, 0.0, 2.0]},
    controllers=["fbl_paper", "fosmc_paper"],
)


def kp_spec(**overrides) -> TuneSpec:
    fields = dict(
        name="kp",
        controller="fbl",
        params={"kp.z": "log(30, 300)"},
        objective=f"mean(z_ss_error_abs) + {C!r} * param(kp.z)",
        robustness={"params": {"mass": list(MASSES)}},
        population=8,
        budget=8 * 2 * 20,
        tol=0.0,
        seed=3,
    )
    return TuneSpec.model_validate({**fields, **overrides})


def kp_plan(dt: float = 0.005, **overrides):
    """The Kp problem; ``dt`` [s] of the scenario, ``overrides`` of the spec."""
    return build_tune(kp_spec(**overrides), scenario_from_dict({**BASE, "dt": dt}))


@pytest.fixture(scope="module")
def unconstrained(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune")
    return run_tune(kp_plan(), out, plot=False)


# -- the grammar ------------------------------------------------------------------------------


def test_objective_grammar_values():
    obj = parse_objective("mean(a) + 0.5 * max(b) - -count(d) / (2 + sum(a))")
    v = agg_values(obj.aggregates, {"a": np.array([1.0, 3.0]), "b": np.array([4.0, 2.0]),
                                    "d": np.array([True, False, True])})  # fmt: skip
    assert obj.value(v) == 2.0 + 0.5 * 4.0 + 2.0 / (2 + 4.0)


def test_aggregates_propagate_nan_and_count_truthy():
    obj = parse_objective("mean(a)")
    assert math.isnan(obj.value(agg_values(obj.aggregates, {"a": np.array([1.0, np.nan])})))
    c = parse_objective("count(a)")
    assert c.value(agg_values(c.aggregates, {"a": np.array([0.0, np.nan, 2.0, -1.0])})) == 2.0


@pytest.mark.parametrize(
    ("text", "left", "expected"),
    [
        ("max(a) <= 30", 31.0, 1.0),
        ("max(a) <= 30", 30.0, 0.0),
        ("max(a) >= 30", 29.5, 0.5),
        ("max(a) == 30", 28.0, 2.0),
        ("max(a) < 30", 30.0, np.finfo(float).tiny),
        ("max(a) <= 30", np.nan, math.inf),
    ],
)
def test_constraint_violation(text, left, expected):
    c = parse_constraint(text)
    _, _, violation = c.evaluate(agg_values(c.aggregates, {"a": np.array([left])}))
    assert violation == expected


@pytest.mark.parametrize(
    "text",
    [
        "z_itae",  # a metric needs an aggregate
        "avg(z_itae)",  # unknown aggregate
        "mean(z_itae) <= 1",  # a comparison in an objective
        "__import__('os').system('true')",
        "mean(mean(z_itae))",
        "1 + 2",  # reads no metric
        "mean(z_itae) +",
    ],
)
def test_objective_rejects(text):
    with pytest.raises(ObjectiveError):
        parse_objective(text)


def test_bounds():
    assert parse_bound("log(10, 1000)").scale == "log"
    assert parse_bound("uniform(0.1, 0.9)").model_dump() == {
        "low": 0.1, "high": 0.9, "scale": "linear"
    }  # fmt: skip
    for bad in ("log(0, 10)", "linear(2, 1)", "log(a, 2)", "normal(0, 1)"):
        with pytest.raises(TuneError):
            parse_bound(bad, "kp")


def test_plan_errors():
    base = scenario_from_dict(BASE)
    for overrides, needle in [
        ({"params": {"nope": "log(1, 2)"}}, "nope"),
        ({"params": {"mass": "linear(1, 2)"}}, "not the tuned controller"),
        ({"objective": "mean(no_such_metric)"}, "no_such_metric"),
        ({"objective": "mean(z_itae) + param(kd)"}, "not a tuned parameter"),
        ({"budget": 10}, "budget"),
        ({"controller": "nobody"}, "neither a controller"),
        ({"robustness": {"params": {"kp": [1, 2]}}}, "sets the tuned controller"),
        # beta must be < 1: the box is checked before anything runs
        (
            {
                "controller": "fosmc",
                "params": {"beta": "linear(0.5, 1.5)"},
                "objective": "mean(z_itae)",
            },
            r"beta=1\.5",
        ),
    ]:
        with pytest.raises(TuneError, match=needle):
            build_tune(kp_spec(**overrides), base)


# -- the known optimum ------------------------------------------------------------------------


def test_finds_closed_form_optimum(unconstrained):
    best = unconstrained.best
    assert best is not None
    assert abs(best["values"]["kp.z"] / KP_STAR - 1) < 1e-3
    assert abs(best["objective"] / J_STAR - 1) < 1e-6
    # the metric itself is the closed form at the optimum: g (m/m_hat - 1) / Kp, member-wise
    assert best["aggregates"]["mean(z_ss_error_abs)"] == pytest.approx(
        A / best["values"]["kp.z"], rel=1e-9
    )
    history = unconstrained.history
    assert len(history) <= 8 * 20 and history["sims"].iloc[-1] <= 320
    assert (np.diff(history["best_so_far"]) <= 0).all()


def test_constraint_is_honoured(tmp_path):
    # e_ss(m = 4) <= g / 150 forces Kp >= 150: the constrained optimum is the boundary
    bound = G * (4.0 / M_HAT - 1) / 150.0
    plan = kp_plan(constraints=[f"max(z_ss_error_abs) <= {bound!r}"])
    result = run_tune(plan, tmp_path, plot=False)
    kp = result.best["values"]["kp.z"]
    assert 150.0 * (1 - 1e-9) <= kp < 150.0 * (1 + 1e-3)
    assert result.best["feasible"]
    history = result.history
    assert (history["feasible"] == (history["max(z_ss_error_abs)"] <= bound)).all()
    assert (history.loc[history["feasible"], "objective"] >= result.best["objective_search"]).all()
    assert (~history["feasible"]).any()  # the search did meet the constraint


# -- reproducibility, resume ------------------------------------------------------------------


def _comparable(history: pd.DataFrame) -> pd.DataFrame:
    return history.reset_index(drop=True)


def test_same_seed_same_history(unconstrained, tmp_path):
    again = run_tune(kp_plan(), tmp_path, plot=False)
    pd.testing.assert_frame_equal(_comparable(again.history), _comparable(unconstrained.history))
    other = run_tune(kp_plan(seed=4), tmp_path, plot=False)
    assert not other.history["u_0"].equals(unconstrained.history["u_0"])


def test_rerun_replays_without_simulating(unconstrained):
    plan = kp_plan()
    again = run_tune(plan, unconstrained.folder.parent, plot=False)
    assert again.simulated == 0 and again.replayed == unconstrained.manifest["simulations"]
    pd.testing.assert_frame_equal(again.history, unconstrained.history)


def test_resume_refuses_another_spec(unconstrained):
    plan = kp_plan()
    manifest = unconstrained.folder / "manifest.json"
    text = manifest.read_text()
    manifest.write_text(text.replace(plan.fingerprint(), "0000000000"))
    try:
        with pytest.raises(TuneError, match="fingerprint"):
            run_tune(plan, unconstrained.folder.parent, plot=False)
    finally:
        manifest.write_text(text)


SCRIPT = textwrap.dedent(
    """
    import sys
    sys.path[:0] = [{tests!r}, {here!r}]
    from test_tuning import kp_plan
    from quadsim.experiments.tuning import run_tune
    run_tune(kp_plan(dt=0.002, budget={budget}), {out!r}, plot=False)
    """
)


def test_kill_9_then_resume_gives_identical_history(tmp_path):
    """A run killed with SIGKILL mid-way and resumed writes the uninterrupted run's history."""
    budget = 8 * 2 * 30
    reference = run_tune(kp_plan(dt=0.002, budget=budget), tmp_path / "ref", plot=False)
    out = tmp_path / "killed"
    script = SCRIPT.format(
        tests=str(Path(__file__).resolve().parents[1]),
        here=str(Path(__file__).parent),
        budget=budget,
        out=str(out),
    )
    proc = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            batches = list(out.glob("*/evaluations/batch-*.parquet"))
            if len(batches) >= 6:
                break
            time.sleep(0.005)
        assert proc.poll() is None, "the run finished before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    folder = next(out.glob("kp-*"))
    done = len(list(folder.glob("evaluations/batch-*.parquet")))
    assert 6 <= done < reference.manifest["batches"]
    assert not (folder / "history.parquet").exists()
    resumed = run_tune(kp_plan(dt=0.002, budget=budget), out, plot=False)
    assert resumed.replayed > 0 and resumed.simulated > 0
    pd.testing.assert_frame_equal(resumed.history, reference.history)
    # (as JSON text: the aggregates hold NaN, the overshoot of a hover, and NaN != NaN)
    assert json.dumps(resumed.best, sort_keys=True) == json.dumps(reference.best, sort_keys=True)


# -- best.yaml --------------------------------------------------------------------------------


def test_best_yaml_through_quadsim_run_reproduces_objective_exactly(unconstrained, tmp_path):
    folder = unconstrained.folder
    best = yaml.safe_load((folder / "best.yaml").read_text())
    assert best["type"] == "fbl" and best["kp"]["z"] == unconstrained.best["values"]["kp.z"]
    runner = CliRunner()
    rows = []
    members = sorted((folder / "members").glob("member-*.yaml"))
    assert len(members) == len(MASSES)
    for member in members:
        out = tmp_path / member.stem
        result = runner.invoke(app, ["run", str(member), "--out", str(out), "--quiet"])
        assert result.exit_code == 0, result.output
        rows.append(pd.read_parquet(next(out.glob("*/summary.parquet"))))
    summary = pd.concat(rows, ignore_index=True)
    assert summary["plant_mass"].tolist() == list(MASSES)
    score = score_summary(kp_plan(), summary, best)
    assert score["objective"] == unconstrained.best["objective"]  # exactly
    assert score["objective"] == unconstrained.manifest["best"]["objective"]
    # and the batched search value agrees to round-off of the metric sums
    assert score["objective"] == pytest.approx(unconstrained.best["objective_search"], rel=1e-12)


def test_outputs(unconstrained):
    folder = unconstrained.folder
    manifest = unconstrained.manifest
    assert manifest["status"] == "complete" and manifest["kind"] == "tune"
    assert manifest["budget"] == {"simulations": 320, "population": 8, "members": 2,
                                  "generations": 20}  # fmt: skip
    history = pd.read_parquet(folder / "history.parquet")
    for column in ("eval", "generation", "param_kp.z", "objective", "feasible", "violation",
                   "mean(z_ss_error_abs)", "count(diverged)", "best_so_far", "sims"):  # fmt: skip
        assert column in history
    rows = pd.concat(pd.read_parquet(p) for p in sorted(folder.glob("evaluations/*.parquet")))
    assert len(rows) == 2 * len(history) and set(rows["member"]) == {0, 1}


def test_convergence_figure(tmp_path):
    pytest.importorskip("matplotlib")
    result = run_tune(kp_plan(budget=8 * 2 * 3), tmp_path)
    assert (result.folder / "convergence.png").stat().st_size > 1000


# -- the command line -------------------------------------------------------------------------


def test_cli_tune_file_and_options(tmp_path):
    scenario = tmp_path / "kp.yaml"
    scenario.write_text(
        yaml.safe_dump(
            {
                **BASE,
                "tune": {
                    "controller": "fbl",
                    "params": {"kp.z": "log(30, 300)"},
                    "objective": f"mean(z_ss_error_abs) + {C!r} * param(kp.z)",
                    "robustness": {"params": {"mass": "3, 4"}},
                    "population": 8,
                    "budget": 48,
                },
            }
        )
    )
    runner = CliRunner()
    result = runner.invoke(app, ["tune", str(scenario), "-o", str(tmp_path / "o"), "-q"])
    assert result.exit_code == 0, result.output
    assert "best:" in result.output
    bad = runner.invoke(app, ["tune", str(scenario), "--objective", "z_itae", "-q"])
    assert bad.exit_code == 2 and "needs an aggregate" in bad.output
    bad = runner.invoke(app, ["tune", str(scenario), "--optimizer", "nelder-mead", "-q"])
    assert bad.exit_code == 2 and "optimizer" in bad.output
    infeasible = runner.invoke(
        app,
        ["tune", str(scenario), "-c", "max(z_ss_error_abs) <= 0", "-o", str(tmp_path), "-q"],
    )
    assert infeasible.exit_code == 1 and "no feasible candidate" in infeasible.output


# -- what tuning needs from the scenario ------------------------------------------------------


def test_controller_preset_from_file(tmp_path):
    (tmp_path / "presets").mkdir()
    (tmp_path / "presets" / "mine.yaml").write_text("type: fbl\nname: mine\nkp: 50.0\nkd: 10.0\n")
    data = {**BASE, "controllers": ["presets/mine.yaml", {"preset": "presets/mine.yaml",
                                                          "name": "other", "kp": 3.0}]}  # fmt: skip
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(data))
    scenario = load_scenario(path)  # relative to the scenario file, not the working directory
    kp = [c.kp for c in scenario.controllers]
    assert kp[0].z == 50.0 and kp[1].z == 3.0 and scenario.controllers[1].kd.z == 10.0
    with pytest.raises(Exception, match="controller preset file missing.yaml: cannot read file"):
        scenario_from_dict({**BASE, "controllers": ["missing.yaml"]})


def test_candidates_see_common_random_numbers():
    # Streams are keyed by seed and stream name (quadsim.foundation.streams): two candidates that
    # differ only in their gains fly the same gusts, another seed flies other gusts.
    from quadsim.simulation.batch import BatchSimulation

    windy = {**BASE, "wind": {"turbulence": {"intensity": "light"}}, "seed": 5}
    a = scenario_from_dict({**windy, "controllers": ["fbl_paper"]})
    b = scenario_from_dict({**windy, "controllers": [{"preset": "fbl_paper", "kp": 50.0}]})
    series = BatchSimulation([a, b]).wind_series
    assert np.array_equal(series[:, 0], series[:, 1])
    other_seed = b.model_copy(update={"seed": 6})
    assert not np.array_equal(BatchSimulation([a, other_seed]).wind_series[:, 1], series[:, 0])


def test_shipped_study_plans():
    from quadsim.experiments.study import TABLE, load_study

    root = Path(__file__).resolve().parents[2]
    spec, base = load_study(root / "scenarios" / "studies" / "tuned_comparison.yaml")
    shared = TuneSpec.model_validate({**spec.tune, "params": {}})
    budgets = set()
    for preset, params in spec.controllers.items():
        plan = build_tune(
            TuneSpec.model_validate(
                {**shared.model_dump(), "controller": preset, "params": params}
            ),
            base,
        )
        budgets.add((plan.generations, plan.sims_per_generation))
        masses = plan.member_table["param_mass"]
        assert masses.between(1.5, 5.0).all() and plan.base.vehicle.mass == 2.0
    assert len(budgets) == 1  # the same search for every controller
    assert {c for c, _ in TABLE} >= {"altitude_error_m", "z_overshoot_pct", "u1_chattering"}


def test_windy_fosmc_best_reproduces_exactly_and_sees_common_wind(tmp_path):
    """With turbulence and a fractional controller: every candidate meets the same gusts on
    a member, and the member files flown by best.yaml give the reported objective exactly."""
    windy = {
        **BASE,
        "duration": 1.5,
        "dt": 0.005,
        "wind": {"turbulence": {"intensity": "moderate"}},
        "trajectory": {"type": "hover", "position": [0.0, 0.0, 2.0],
                       "step": {"time": 0.5, "position": [0.5, 0.0, 2.5]}},
    }  # fmt: skip
    spec = TuneSpec(
        name="windy",
        controller="fosmc",
        params={"beta": "linear(0.2, 0.8)", "lambda": "log(1, 20)"},
        objective="mean(z_itae) + 0.05 * mean(u1_chattering)",
        robustness={"params": {"mass": [2.5, 4.0], "seed": [3, 4]}, "mode": "zip"},
        population=5,
        budget=20,
    )
    plan = build_tune(spec, scenario_from_dict(windy))
    scenarios = [plan.scenarios(u)[0] for u in ([0.3, 0.1], [0.7, 1.2])]
    assert scenarios[0].fingerprint() != scenarios[1].fingerprint()
    result = run_tune(plan, tmp_path / "t", plot=False)
    rows = []
    for member in sorted((result.folder / "members").glob("member-*.yaml")):
        out = tmp_path / member.stem
        run = CliRunner().invoke(app, ["run", str(member), "--out", str(out), "--quiet"])
        assert run.exit_code == 0, run.output
        rows.append(pd.read_parquet(next(out.glob("*/summary.parquet"))))
    best = yaml.safe_load((result.folder / "best.yaml").read_text())
    score = score_summary(plan, pd.concat(rows, ignore_index=True), best)
    assert score["objective"] == result.best["objective"]


@pytest.mark.parametrize("optimizer", ["de", "cma"])
def test_resume_from_stored_batches_is_exact(optimizer, tmp_path):
    """Lose the last batches and the history (as a kill would) and resume: same history."""
    if optimizer == "cma":
        pytest.importorskip("cma")
    plan = kp_plan(optimizer=optimizer, budget=8 * 2 * 12)
    full = run_tune(plan, tmp_path / "a", plot=False)
    again = run_tune(kp_plan(optimizer=optimizer, budget=8 * 2 * 12), tmp_path / "b", plot=False)
    pd.testing.assert_frame_equal(again.history, full.history)  # same seed, same history
    batches = sorted(again.folder.glob("evaluations/batch-*.parquet"))
    assert len(batches) >= 8
    for path in [*batches[5:], again.folder / "history.parquet", again.folder / "best.yaml"]:
        path.unlink()
    resumed = run_tune(plan, tmp_path / "b", plot=False)
    assert resumed.simulated > 0 and resumed.replayed > 0
    pd.testing.assert_frame_equal(resumed.history, full.history)
    u = resumed.history["u_0"]
    assert u.between(math.log10(30), math.log10(300)).all()


def test_cma_finds_closed_form_optimum(tmp_path):
    pytest.importorskip("cma")
    result = run_tune(kp_plan(optimizer="cma"), tmp_path, plot=False)
    assert abs(result.best["values"]["kp.z"] / KP_STAR - 1) < 1e-3


def test_tied_and_per_channel_parameters():
    plan = kp_plan(params={"kp.roll+kp.pitch": "log(50, 200)", "kd.z": "linear(5, 30)"},
                   objective="mean(z_itae)")  # fmt: skip
    assert [p.search_bounds for p in plan.parameters] == [(math.log10(50), 2 + math.log10(2)),
                                                         (5.0, 30.0)]  # fmt: skip
    values = plan.values(np.array([1.9, 12.5]))
    assert values == {"kp.roll+kp.pitch": 10**1.9, "kd.z": 12.5}
    spec = plan.controller_spec(values)
    assert spec["kp"] == {"z": 100.0, "roll": 10**1.9, "pitch": 10**1.9, "yaw": 100.0}
    assert spec["kd"]["z"] == 12.5 and spec["kd"]["roll"] == 20.0
    spec["kp"]["pitch"] = 90.0
    read = plan.read_values(spec)
    assert math.isnan(read["kp.roll+kp.pitch"]) and read["kd.z"] == 12.5


def test_deep_objectives_and_constraints_get_a_message_not_a_recursion_error():
    from quadsim.experiments.objectives import ObjectiveError, parse_constraint, parse_objective

    deep = "(" * 5000 + "mean(z_rmse)" + ")" * 5000
    with pytest.raises(ObjectiveError, match="nests deeper"):
        parse_objective(deep)
    chain = " + ".join(["mean(z_rmse)"] * 5000)
    with pytest.raises(ObjectiveError, match="nests deeper"):
        parse_constraint(chain + " <= 1")
