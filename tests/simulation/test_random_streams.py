"""Common random numbers: every random stream is keyed by an explicit seed and a stream name.

The first test is the defect of issue 12: before named streams, turbulence was seeded from the
scenario's fingerprint, so the same ``seed`` with another plant mass flew different gusts.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from support import make_scenario

from quadsim.plant.wind import scenario_wind_series
from quadsim.simulation.batch import simulate

WIND = {"constant": [1.0, 0.0, 0.0], "turbulence": {"intensity": "moderate"}}


def _windy(**overrides):
    return make_scenario(**{"duration": 1.0, "seed": 7, "wind": WIND, **overrides})


def _series(scenarios):
    first = scenarios[0]
    t = np.arange(first.n_steps + 1) * first.dt
    return scenario_wind_series(scenarios, t, np.full(len(scenarios), 2.0))


def test_same_seed_gives_the_same_wind_whatever_the_mass_or_gains():
    # Fails before named streams: wind_x(0) was 3.76 m/s at 3 kg and -1.92 m/s at 4 kg.
    light = _windy(plant={"mass": 3.0})
    heavy = _windy(plant={"mass": 4.0})
    retuned = _windy(
        plant={"mass": 3.0}, controllers=[{"preset": "fosmc_paper", "beta": 0.7}, "fbl_paper"]
    )
    series = _series([light, heavy, retuned])
    np.testing.assert_array_equal(series[:, 0], series[:, 1])
    np.testing.assert_array_equal(series[:, 0], series[:, 2])
    # ... and it is turbulence, not a constant: it varies over the run.
    assert np.ptp(series[:, 0, 0]) > 0.1


def test_simulated_wind_is_shared_by_every_controller_and_mass():
    light, heavy = _windy(plant={"mass": 3.0}), _windy(plant={"mass": 4.0})
    ts = simulate([light, heavy]).timeseries
    columns = ["wind_x", "wind_y", "wind_z"]
    lanes = [lane[columns].to_numpy() for _, lane in ts.groupby(["run_id", "controller"])]
    assert len(lanes) == 6  # two masses x three controllers
    for lane in lanes[1:]:
        np.testing.assert_array_equal(lane, lanes[0])
    # The plants do differ: the same wind acts on different vehicles.
    z = ts.groupby("run_id")["z"].apply(lambda s: s.to_numpy())
    assert not np.allclose(*z.to_list())


def test_other_seeds_give_independent_wind():
    a, b = _windy(seed=7), _windy(seed=8)
    series = _series([a, b])
    assert np.abs(series[:, 0] - series[:, 1]).max() > 0.1
    # The streams behind them: 10^5 normals per seed, correlation ~ N(0, 1/sqrt(n)).
    from quadsim.foundation.streams import TURBULENCE, stream_seed_sequence

    x, y = (
        np.random.default_rng(stream_seed_sequence(s, TURBULENCE)).standard_normal(100_000)
        for s in (7, 8)
    )
    assert abs(np.corrcoef(x, y)[0, 1]) < 5 / np.sqrt(x.size)


def test_streams_are_keyed_by_seed_and_name_only():
    from quadsim.foundation.streams import SENSORS, TURBULENCE, stream_key, stream_seed_sequence

    # Pinned: a change of the key derivation would silently change every published result.
    assert stream_key(TURBULENCE) == 0x5800768B32A54C54
    assert stream_key(SENSORS) == 0xE22DFB01A00B99A1
    a = np.random.default_rng(stream_seed_sequence(3, TURBULENCE)).standard_normal(4)
    b = np.random.default_rng(stream_seed_sequence(3, TURBULENCE)).standard_normal(4)
    c = np.random.default_rng(stream_seed_sequence(3, SENSORS)).standard_normal(4)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    with pytest.raises(ValueError):
        stream_seed_sequence(-1, TURBULENCE)


def test_sensor_noise_is_shared_across_masses_with_one_seed():
    sensors = {"noise_std": {"position": 0.01, "velocity": 0.05}}
    light = make_scenario(duration=0.5, sensors=sensors, plant={"mass": 3.0}, seed=2)
    heavy = make_scenario(duration=0.5, sensors=sensors, plant={"mass": 4.0}, seed=2)
    ts = simulate([light, heavy]).timeseries
    noise = [
        (lane["x_meas"] - lane["x"]).to_numpy()
        for _, lane in ts[ts["controller"] == "fbl"].groupby("run_id")
    ]
    # x_meas - x loses the last bits of the noise relative to |x| ~ 2 m.
    np.testing.assert_allclose(noise[0], noise[1], rtol=0, atol=1e-14)
    assert np.std(noise[0]) > 0.005


# -- sweeps: replicates, chunking, order --------------------------------------------------------


def _sweep(tmp_path, masses, **kw):
    from quadsim.experiments.sweep import SweepSpec, expand
    from quadsim.experiments.sweep_run import run_sweep

    base = _windy(duration=0.6, controllers=["fbl_paper", "fosmc_paper"])
    spec = SweepSpec(name="crn", params={"mass": masses}, replicates=3)
    plan = expand(spec, base)
    return plan, run_sweep(plan, tmp_path, timeseries=True, decimation=10, **kw)


def _wind_by_lane(folder):
    series = pd.read_parquet(folder / "timeseries")
    points = pd.read_parquet(folder / "summary.parquet")[["point", "param_mass", "param_seed"]]
    series = series.merge(points.drop_duplicates("point"), on="point")
    return {
        (float(m), int(s), str(c)): lane.sort_values("step")[
            ["wind_x", "wind_y", "wind_z"]
        ].to_numpy()
        for (m, s, c), lane in series.groupby(["param_mass", "param_seed", "controller"])
    }


def test_replicates_give_every_point_the_same_realisations(tmp_path):
    plan, result = _sweep(tmp_path, "2,3,4")
    assert plan.n_points == 9
    # Replicates vary fastest; seeds are s0 .. s0 + 2 with s0 = 7, the base scenario's seed.
    assert plan.points["param_seed"].tolist() == [7, 8, 9] * 3
    assert plan.group_columns() == ["param_mass"]
    wind = _wind_by_lane(result.folder)
    for seed in (7, 8, 9):
        reference = wind[(2.0, seed, "fbl")]
        for mass in (2.0, 3.0, 4.0):
            for controller in ("fbl", "fosmc"):
                np.testing.assert_array_equal(wind[(mass, seed, controller)], reference)
    assert not np.allclose(wind[(2.0, 7, "fbl")], wind[(2.0, 8, "fbl")])
    stats = pd.read_parquet(result.folder / "statistics.parquet")
    assert set(stats["n_runs"]) == {3}  # three replicates in every (mass, controller) group


def test_results_do_not_depend_on_chunking_or_point_order(tmp_path):
    _, one_chunk = _sweep(tmp_path / "a", "2,3,4")
    _, per_point = _sweep(tmp_path / "b", "2,3,4", max_points=1)
    _, reversed_ = _sweep(tmp_path / "c", "4,3,2", max_points=2)
    assert per_point.chunks_run == 9 and one_chunk.chunks_run == 1
    reference = _wind_by_lane(one_chunk.folder)
    for other in (per_point, reversed_):
        wind = _wind_by_lane(other.folder)
        assert wind.keys() == reference.keys()
        for key, value in reference.items():
            np.testing.assert_array_equal(wind[key], value, err_msg=str(key))
    columns = ["param_mass", "param_seed", "controller", "z_rmse", "x_rmse", "u1_chattering"]
    a = one_chunk.summary[columns].sort_values(columns[:3]).reset_index(drop=True)
    c = reversed_.summary[columns].sort_values(columns[:3]).reset_index(drop=True)
    pd.testing.assert_frame_equal(a, c, check_exact=False, rtol=1e-12, atol=1e-12)


def test_monte_carlo_draws_have_a_stream_per_parameter(tmp_path):
    from quadsim.experiments.sweep import SweepSpec, expand

    base = _windy()
    alone = expand(SweepSpec(params={"mass": "uniform(1.5,5)"}, samples=50, seed=4), base)
    both = expand(
        SweepSpec(
            params={"mass": "uniform(1.5,5)", "beta": "uniform(0.2,0.8)"}, samples=50, seed=4
        ),
        base,
    )
    # Adding a drawn parameter leaves the other's draws as they were.
    np.testing.assert_array_equal(alone.points["param_mass"], both.points["param_mass"])
    assert not np.allclose(both.points["param_mass"], both.points["param_beta"])
    # sample_seeds: draw i flies seed s0 + i, the same at every grid point.
    spec = SweepSpec(
        params={"mass": "uniform(1.5,5)", "k": "0.5,1"}, samples=4, seed=4, sample_seeds=True
    )
    plan = expand(spec, base)
    assert plan.points["param_seed"].tolist() == [7, 8, 9, 10] * 2
    assert plan.points["param_mass"].tolist()[:4] == plan.points["param_mass"].tolist()[4:]
    assert [s.seed for s in plan.scenarios] == [7, 8, 9, 10] * 2
    assert plan.group_columns() == ["param_k"]


@pytest.mark.parametrize(
    "kw, fragment",
    [
        ({"params": {"mass": "2,3", "seed": "1,2"}, "replicates": 2}, "seed is swept"),
        ({"params": {"mass": "2,3"}, "sample_seeds": True}, "needs Monte Carlo"),
        (
            {
                "params": {"mass": "uniform(1,2)"},
                "samples": 3,
                "sample_seeds": True,
                "replicates": 2,
            },
            "not replicates",
        ),
        ({"params": {"mass": "2,3"}, "paired": ["fosmc-pid"]}, "paired"),
    ],
)
def test_bad_seed_options_are_reported(kw, fragment):
    from quadsim.experiments.sweep import SweepSpec, expand
    from quadsim.foundation.errors import ScenarioError

    with pytest.raises(ScenarioError, match=fragment):
        expand(SweepSpec(**kw), _windy())


def test_unset_options_leave_old_sweep_folders_unchanged():
    from quadsim.experiments.sweep import SweepSpec, expand

    # The folder name of a sweep written before replicates existed (digest of its spec).
    plan = expand(SweepSpec(name="old", params={"mass": "2,3"}), _windy(name="short"))
    assert "replicates" not in plan.definition() and "sample_seeds" not in plan.definition()
    with_pairs = expand(
        SweepSpec(name="old", params={"mass": "2,3"}, paired=["fosmc-fbl"]), _windy(name="short")
    )
    assert with_pairs.folder_name() == plan.folder_name()
