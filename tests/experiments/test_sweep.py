"""Sweeps: targets, expansion, chunking, equivalence with single runs, resume and the CLI."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import yaml
from support import SWEEP_BASE as BASE

from quadsim.experiments.chunks import plan_chunks
from quadsim.experiments.run_options import parse_memory
from quadsim.experiments.sweep import SweepSpec, expand
from quadsim.experiments.sweep_run import build_spec, run_sweep
from quadsim.foundation.errors import ScenarioError
from quadsim.fractional.factory import memory_per_sample
from quadsim.schema import scenario_from_dict
from quadsim.schema.targets import TargetError, resolve_target
from quadsim.simulation.batch import bytes_per_lane, simulate
from quadsim.simulation.memory import LANE_BYTES, batch_bytes

#: A short step response (300 control steps) under the paper's 2 kg -> 4 kg mismatch.


@pytest.fixture
def base():
    return scenario_from_dict(BASE)


def _plan(base, params, **kw):
    return expand(SweepSpec(name="t", params=params, **kw), base)


# -- targets ----------------------------------------------------------------------------------


def test_short_names_and_dotted_paths(base):
    data = base.resolved()
    assert resolve_target("beta", data).dotted() == ["controllers[1].beta"]
    assert resolve_target("beta.z", data).dotted() == ["controllers[1].beta.z"]
    assert resolve_target("controllers.fosmc.beta.z", data).dotted() == ["controllers[1].beta.z"]
    assert resolve_target("kp", data).dotted() == ["controllers[0].kp"]
    assert resolve_target("mass", data).dotted() == ["plant.mass"]
    assert resolve_target("disturbances[0].magnitude", data).dotted() == [
        "disturbances[0].magnitude"
    ]
    assert resolve_target("disturbances.0.magnitude", data).dotted() == [
        "disturbances[0].magnitude"
    ]


@pytest.mark.parametrize(
    "name, listed",
    [
        ("bta", "controllers, description"),
        ("controllers.fosmc.bta", "beta, boundary_layer"),
        ("controllers.pid.kp", "fbl, fosmc"),
        ("trajectory.altitude", "position, step"),  # hover has no altitude
        ("disturbances[3].magnitude", "out of range"),
    ],
)
def test_unknown_path_lists_the_valid_ones(base, name, listed):
    with pytest.raises(TargetError, match=listed):
        resolve_target(name, base.resolved())


def test_values_land_in_the_scenario(base):
    plan = _plan(base, {"beta": "0.3,0.7", "mass": [3.0], "controllers.fbl.kp.z": 50})
    assert [s.controllers[1].beta.as_tuple() for s in plan.scenarios] == [(0.3,) * 4, (0.7,) * 4]
    assert all(s.plant_vehicle.mass == 3.0 for s in plan.scenarios)
    assert all(
        s.controllers[0].kp.z == 50 and s.controllers[0].kp.roll == 100 for s in plan.scenarios
    )
    # everything not swept is the base scenario's
    rest = plan.scenarios[0].resolved()
    rest["controllers"][1]["beta"] = base.resolved()["controllers"][1]["beta"]
    rest["controllers"][0]["kp"]["z"] = 100.0
    rest["plant"]["mass"] = 4.0
    assert rest == base.resolved()


# -- expansion --------------------------------------------------------------------------------


def test_grid_is_the_cartesian_product_last_fastest(base):
    plan = _plan(base, {"beta": "linspace(0.2,0.6,3)", "mass": "2,4"})
    assert plan.n_points == 6
    assert plan.points["param_beta"].tolist() == [0.2, 0.2, 0.4, 0.4, 0.6, 0.6]
    assert plan.points["param_mass"].tolist() == [2, 4] * 3
    assert len({s.fingerprint() for s in plan.scenarios}) == 6


def test_zip_pairs_values_and_rejects_unequal_lengths(base):
    plan = _plan(base, {"beta": "0.2,0.4", "mass": "2,4"}, mode="zip")
    pairs = plan.points[["param_beta", "param_mass"]].to_numpy().tolist()
    assert pairs == [[0.2, 2], [0.4, 4]]
    with pytest.raises(ScenarioError, match="unequal lengths.*beta: 2, mass: 3"):
        _plan(base, {"beta": "0.2,0.4", "mass": "2,3,4"}, mode="zip")


def test_zip_pairs_each_draw_with_one_list_value(base):
    # zip with --samples pairs the 4 seeds with the 4 draws (4 points), not crossed (16).
    zipped = _plan(base, {"seed": "range(0,4,1)", "mass": "uniform(3,5)"}, mode="zip", samples=4)
    crossed = _plan(base, {"seed": "range(0,4,1)", "mass": "uniform(3,5)"}, samples=4)
    assert zipped.n_points == 4 and crossed.n_points == 16
    assert zipped.points["param_seed"].tolist() == [0, 1, 2, 3]
    # The same draws as a plain Monte Carlo sweep of mass alone (same seed), in order.
    alone = _plan(base, {"mass": "uniform(3,5)"}, samples=4)
    assert zipped.points["param_mass"].tolist() == alone.points["param_mass"].tolist()
    assert [s.seed for s in zipped.scenarios] == [0, 1, 2, 3]
    assert [s.plant.mass for s in zipped.scenarios] == alone.points["param_mass"].tolist()
    with pytest.raises(ScenarioError, match=r"(?s)--mode zip.*--samples 5.*seed: 4"):
        _plan(base, {"seed": "range(0,4,1)", "mass": "uniform(3,5)"}, mode="zip", samples=5)


def test_monte_carlo_is_seeded_and_lhs_is_stratified(base):
    a = _plan(base, {"mass": "uniform(1,6)"}, samples=20, seed=3)
    b = _plan(base, {"mass": "uniform(1,6)"}, samples=20, seed=3)
    c = _plan(base, {"mass": "uniform(1,6)"}, samples=20, seed=4)
    assert a.points.equals(b.points) and not a.points.equals(c.points)
    masses = a.points["param_mass"].to_numpy()
    assert masses.min() >= 1 and masses.max() < 6
    lhs = _plan(base, {"mass": "uniform(1,6)", "beta": "uniform(0.1,0.9)"}, samples=10, lhs=True)
    # A Latin hypercube puts exactly one draw in each of the n equal strata of every axis.
    for column, (lo, hi) in (("param_mass", (1, 6)), ("param_beta", (0.1, 0.9))):
        strata = np.floor((lhs.points[column] - lo) / (hi - lo) * 10).astype(int)
        assert sorted(strata) == list(range(10))
    crossed = _plan(base, {"mass": "loguniform(1,6)", "beta": "0.3,0.6"}, samples=5)
    assert crossed.n_points == 10


@pytest.mark.parametrize(
    "params, kw, fragment",
    [
        ({"bta": "1,2"}, {}, "--param bta"),
        ({"beta": "range(0.5,0.1,0.1)"}, {}, "--param beta.*empty"),
        ({"beta": "linspace(0.1,0.9)"}, {}, "--param beta.*3 arguments"),
        ({"beta": "0.5,1.5"}, {}, "beta=1.5.*less than 1"),
        ({"mass": "-1"}, {}, "mass=-1.*plant.mass"),
        ({"mass": "uniform(1,6)"}, {}, "--samples"),
        ({"mass": "2,3"}, {"samples": 4}, "no parameter is a distribution"),
        ({}, {}, "no parameters"),
    ],
)
def test_bad_specs_name_the_parameter(base, params, kw, fragment):
    with pytest.raises(ScenarioError, match=f"(?s){fragment}"):
        _plan(base, params, **kw)


def test_out_of_range_monte_carlo_draw_names_the_point(base):
    # normal draws of beta fall outside [0, 1) for some seeds: the point is reported
    with pytest.raises(ScenarioError, match=r"(?s)point \d+ \(beta=.*controllers\[1\]\.beta"):
        _plan(base, {"beta": "normal(0.5,2)"}, samples=50, seed=1)


# -- chunking ---------------------------------------------------------------------------------


def test_memory_budget_and_grouping_by_time_grid(base):
    plan = _plan(base, {"beta": "linspace(0.1,0.9,9)", "dt": "0.005,0.01"})
    lane = {c.type: bytes_per_lane(plan.scenarios[0], c.type, None) for c in base.controllers}
    # From the declarations, without a time series: a fixed part per lane, and for FOSMC its
    # two 4-channel partitioned operators (history and far field per channel, the weight
    # spectra of the lane's order).
    assert lane["fbl"] == LANE_BYTES
    fractional = plan.scenarios[0].fractional
    per_channel, per_order = memory_per_sample(fractional.method, 301, fractional.options)
    assert lane["fosmc"] == LANE_BYTES + 2 * (4 * per_channel + per_order) * 301
    # the batch holds the references of its one trajectory once (points of one dt: every
    # other point, the dt varying fastest)
    per_point = lane["fbl"] + lane["fosmc"]
    assert batch_bytes(plan.scenarios[0:8:2], None) == 4 * per_point + 8 * 12 * 301
    chunks = plan_chunks(plan.scenarios, 4 * per_point + 8 * 12 * 301)
    dt_of = [{plan.scenarios[i].dt for i in c} for c in chunks]
    assert all(len(d) == 1 for d in dt_of)  # one time grid per batch
    sizes = [len(c) for c in chunks if plan.scenarios[c[0]].dt == 0.005]
    assert sizes == [4, 4, 1]
    assert sorted(i for c in chunks for i in c) == list(range(18))
    assert plan_chunks(plan.scenarios, 1) == [[i] for c in chunks for i in c]  # one point min
    assert parse_memory("2GiB") == 2 * 1024**3 and parse_memory("512MB") == 512 * 1024**2
    assert parse_memory(1000) == 1000
    with pytest.raises(ValueError):
        parse_memory("lots")


# -- execution --------------------------------------------------------------------------------


METRICS_SKIP = {"run_id", "scenario", "run_index", "controller", "controller_type"}


def test_point_of_a_batched_sweep_equals_its_single_run(base, tmp_path):
    plan = _plan(base, {"beta": "0.2,0.5,0.8", "mass": "2.5,4"})
    result = run_sweep(plan, tmp_path, max_points=4)
    assert result.chunks_run == 2 and len(result.summary) == 12
    for i in (0, 3, 5):  # first chunk, both ends of the second
        single = simulate(plan.scenarios[i]).summary
        rows = result.summary[result.summary["point"] == i].reset_index(drop=True)
        assert (rows["run_id"] == plan.scenarios[i].fingerprint()).all()
        assert rows["controller"].tolist() == single["controller"].tolist()
        for column in single.columns:
            if column in METRICS_SKIP:
                continue
            np.testing.assert_allclose(
                rows[column].astype(float),
                single[column].astype(float),
                rtol=1e-12,
                atol=1e-12,
                err_msg=column,
            )


def test_outputs_and_resume_and_refusal(base, tmp_path):
    plan = _plan(base, {"beta": "0.3,0.6", "k": "0.5,1"})
    first = run_sweep(plan, tmp_path, max_points=2, timeseries=True, decimation=30)
    folder = first.folder
    assert folder.name == plan.folder_name() and folder.parent == tmp_path
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["fingerprint"] == plan.fingerprint()
    assert [c["status"] for c in manifest["chunks"]] == ["done", "done"]
    assert manifest["provenance"]["numpy"] == np.__version__
    summary = pd.read_parquet(folder / "summary.parquet")
    pd.testing.assert_frame_equal(summary, first.summary)
    assert {"param_beta", "param_k", "status", "z_rmse"} <= set(summary.columns)
    assert summary["point"].tolist() == [0, 0, 1, 1, 2, 2, 3, 3]
    series = pd.read_parquet(folder / "timeseries")
    assert set(series["controller"]) == {"fbl", "fosmc"}
    assert len(series) == 8 * (300 // 30 + 1)
    assert series["step"].max() == 300

    same = {"timeseries": True, "decimation": 30}  # another value is refused on resume
    again = run_sweep(plan, tmp_path, max_points=2, **same)
    assert again.chunks_run == 0 and again.chunks_reused == 2
    pd.testing.assert_frame_equal(again.summary, first.summary)

    (folder / "chunks" / "chunk-00001.parquet").unlink()  # as if killed before chunk 1
    resumed = run_sweep(plan, tmp_path, max_points=2, **same)
    assert resumed.chunks_run == 1
    pd.testing.assert_frame_equal(resumed.summary, first.summary)

    changed = scenario_from_dict({**BASE, "plant": {"mass": 3.0}})
    with pytest.raises(ScenarioError, match="Refusing to mix"):
        run_sweep(expand(plan.spec, changed), tmp_path)


def test_sweep_file_with_base_and_cli_overrides(tmp_path):
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(BASE))
    sweeps = tmp_path / "sweeps"
    sweeps.mkdir()
    (sweeps / "s.yaml").write_text(
        "sweep:\n  name: s\n  base: ../base.yaml\n  params:\n    beta: linspace(0.1,0.5,3)\n"
    )
    spec, base, _ = build_spec(sweeps / "s.yaml", {"mass": "2,3"})
    assert spec.name == "s" and base.name == "short"
    assert expand(spec, base).n_points == 6
    inline = tmp_path / "inline.yaml"
    inline.write_text(yaml.safe_dump({**BASE, "sweep": {"params": {"mass": [2, 3]}}}))
    spec, base, _ = build_spec(inline)
    assert spec.name == "inline" and expand(spec, base).n_points == 2
