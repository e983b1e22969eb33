"""The batched engine: a batch equals its single runs, and a diverging lane stays isolated."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from support import make_scenario

from quadsim.simulation.batch import BatchSimulation, simulate

#: Columns that legitimately differ between a batch and a single run (the lane's position).
POSITION_COLUMNS = ["run_index"]


def varied_scenarios():
    """Four runs differing in plant mass, gains, beta, trajectory, wind and disturbances."""
    return [
        make_scenario(name="a", plant={"mass": 3.0}),
        make_scenario(
            name="b",
            plant={"mass": 2.5, "inertia_scale": 1.3},
            wind={"constant": [2.0, -1.0, 0.0]},
            controllers=[
                {
                    "preset": "fosmc_paper",
                    "beta": {"z": 0.3, "roll": 0.6, "pitch": 0.6, "yaw": 0.2},
                },
                {"preset": "fbl_paper", "kp": 80.0, "kd": 18.0},
            ],
        ),  # fmt: skip
        make_scenario(
            name="c",
            vehicle="os4",
            trajectory={"type": "circle", "radius": 1.0, "period": 4.0, "altitude": 3.0},
            initial={"position": [1.0, 0.0, 3.0]},
            disturbances=[
                {
                    "kind": "step",
                    "target": "force",
                    "axis": "x",
                    "magnitude": 0.3,
                    "t_start": 0.5,
                    "t_end": 1.5,
                },
            ],
            controllers=[{"preset": "smc_classical", "k": 2.0}, "fosmc_paper"],
        ),  # fmt: skip
        make_scenario(
            name="d",
            plant={"mass_scale": 0.8},
            disturbances=[
                {
                    "kind": "sinusoid",
                    "target": "torque",
                    "axis": "y",
                    "amplitude": 0.2,
                    "frequency": 1.5,
                    "t_start": 0.3,
                },
            ],
            controllers=[{"preset": "fosmc_paper", "beta": 0.7, "lambda": 3.0}],
        ),  # fmt: skip
    ]


def assert_frames_match(batch: pd.DataFrame, single: pd.DataFrame, tol: float) -> None:
    batch = batch.drop(columns=POSITION_COLUMNS, errors="ignore").reset_index(drop=True)
    single = single.drop(columns=POSITION_COLUMNS, errors="ignore").reset_index(drop=True)
    assert list(batch.columns) == list(single.columns)
    numeric = batch.select_dtypes("number").columns
    others = batch.columns.difference(numeric)
    pd.testing.assert_frame_equal(batch[others], single[others])
    np.testing.assert_allclose(
        batch[numeric].to_numpy(float), single[numeric].to_numpy(float), rtol=tol, atol=tol
    )


def test_batch_equals_single_runs():
    """One simulate([...]) call of B scenarios equals B separate calls, lane by lane.

    Every operation of the time loop is elementwise over lanes, so the only admissible
    difference is round-off from vectorised reductions (none are expected): 1e-12.
    """
    scenarios = varied_scenarios()
    batch = simulate(scenarios)
    assert len(batch.summary) == sum(len(s.controllers) for s in scenarios)
    for index, scenario in enumerate(scenarios):
        single = simulate(scenario)
        rows = batch.summary["run_index"] == index
        assert_frames_match(batch.summary[rows], single.summary, 1e-12)
        run_id = scenario.fingerprint()
        ts = batch.timeseries[batch.timeseries["run_id"] == run_id]
        assert len(ts) == len(single.timeseries) > 0
        assert_frames_match(ts, single.timeseries, 1e-12)
    # The runs really differ, so the equality above is not between copies.
    assert batch.summary["z_rmse"].nunique() == len(batch.summary)


def test_batch_rejects_incompatible_time_grids():
    with pytest.raises(ValueError, match="dt"):
        simulate([make_scenario(), make_scenario(dt=0.001)])


@pytest.mark.parametrize(
    "breakage",
    [
        pytest.param(
            {"disturbances": [{"kind": "step", "target": "force", "axis": "z",
                               "magnitude": 1e7, "t_start": 0.5}]},
            id="huge-force",
        ),
        pytest.param(
            {"disturbances": [{"kind": "step", "target": "torque", "axis": "x",
                               "magnitude": 1e4, "t_start": 0.5}]},
            id="huge-torque",
        ),
        pytest.param(
            {"controllers": [{"type": "fbl", "name": "absurd", "kp": 1e6, "kd": 1e-3}]},
            id="absurd-gains",
        ),
    ],
)  # fmt: skip
def test_diverging_lane_is_isolated(breakage):
    """A lane that leaves the envelope is flagged with a time, its metrics and later samples
    are NaN, and the healthy lane of the same batch equals its own single run."""
    healthy = make_scenario(name="healthy", controllers=["fbl_paper"])
    broken = make_scenario(name="broken", **{"controllers": ["fbl_paper"], **breakage})
    result = simulate([healthy, broken])
    summary = result.summary.set_index("scenario")
    bad = summary.loc["broken"]
    assert bool(bad["diverged"])
    t_div = float(bad["t_diverged"])
    assert 0.0 < t_div <= 2.0
    if "disturbances" in breakage:
        assert t_div > 0.5  # nothing can diverge before the disturbance starts
    for metric in ("z_rmse", "x_iae", "z_ss_error_abs", "u1_effort", "u1_chattering",
                   "max_tilt_deg"):  # fmt: skip
        assert np.isnan(bad[metric]), metric
    ts = result.timeseries
    bad_ts = ts[ts["run_id"] == broken.fingerprint()]
    after = bad_ts["t"] >= t_div - 1e-12
    assert after.any()
    assert bad_ts.loc[after, ["x", "z", "u1"]].isna().all().all()
    assert np.isfinite(bad_ts.loc[bad_ts["t"] < t_div - 1e-12, ["x", "z", "u1"]]).all().all()

    good = summary.loc["healthy"]
    assert not bool(good["diverged"]) and np.isnan(good["t_diverged"])
    single = simulate(healthy)
    assert_frames_match(result.summary[result.summary["scenario"] == "healthy"],
                        single.summary, 1e-12)  # fmt: skip
    assert_frames_match(ts[ts["run_id"] == healthy.fingerprint()], single.timeseries, 1e-12)


def test_progress_callback_reaches_the_end():
    calls = []
    scenario = make_scenario(duration=0.2, controllers=["fbl_paper"])
    simulate(scenario, progress=lambda k, n: calls.append((k, n)))
    assert calls[-1] == (scenario.n_steps, scenario.n_steps)
    steps = [k for k, _ in calls]
    assert steps == sorted(steps)


def test_online_metrics_are_independent_of_the_threads(monkeypatch):
    """The accumulators are per lane and per chunk, so splitting the lanes over two threads
    changes no arithmetic: the summary is bitwise that of one thread."""
    from quadsim.simulation import batch as simulation
    from quadsim.simulation import driver

    scenarios = varied_scenarios() * 2  # 12 lanes in three controller groups
    monkeypatch.setattr(driver, "MIN_LANES_PER_THREAD", 1)
    try:
        driver.set_threads(2)
        sim = simulation.BatchSimulation(scenarios)
        threaded = simulation.summarize(sim, sim.integrate())
        driver.set_threads(1)
        sim = simulation.BatchSimulation(scenarios)
        serial = simulation.summarize(sim, sim.integrate())
    finally:
        driver.set_threads(None)
    pd.testing.assert_frame_equal(threaded, serial)
    assert serial["z_rmse"].notna().all()


def test_input_range_columns_cover_the_decimation_windows():
    """``<input>_min``/``_max`` of a decimated table are the extremes of the full-rate inputs
    over [k, k + decimation), checked against an undecimated run of the same scenario
    (identical arithmetic, so the values are equal exactly). FOSMC's sgn switching makes the
    range visibly wider than the sampled value says."""
    decimation = 10
    coarse = simulate(make_scenario(controllers=["fosmc_paper"], output={"decimation": 10}))
    fine = simulate(make_scenario(controllers=["fosmc_paper"], output={"decimation": 1}))
    full = fine.timeseries.sort_values("step")
    window = full["step"].to_numpy() // decimation
    table = coarse.timeseries.sort_values("step").reset_index(drop=True)
    assert (table["step"].to_numpy() == np.arange(0, 1001, decimation)).all()
    for name in ("u1", "u_phi", "u_theta", "u_psi"):
        expected_low = full.groupby(window)[name].min().to_numpy()
        expected_high = full.groupby(window)[name].max().to_numpy()
        np.testing.assert_array_equal(table[f"{name}_min"], expected_low)
        np.testing.assert_array_equal(table[f"{name}_max"], expected_high)
        assert (table[f"{name}_min"] <= table[name]).all()
        assert (table[name] <= table[f"{name}_max"]).all()
    # undecimated, the range is the sample itself
    np.testing.assert_array_equal(full["u_psi_min"], full["u_psi"])
    # the pitch torque switches between samples (this step is in x): its range is far wider
    # than the change from one kept sample to the next (measured: 1.68 vs 0.042 N m)
    spread = (table["u_theta_max"] - table["u_theta_min"]).to_numpy()
    assert np.median(spread) > 10 * np.median(np.abs(np.diff(table["u_theta"].to_numpy())))


_DEVIATION_VALUES = {
    "mass": st.floats(0.5, 8.0),
    "mass_scale": st.floats(0.1, 5.0),
    "inertia": st.tuples(*[st.floats(0.01, 3.0)] * 3),
    "inertia_scale": st.floats(0.1, 5.0),
    "drag": st.tuples(*[st.floats(0.0, 1.0)] * 3),
    "drag_scale": st.floats(0.0, 5.0),
    "rot_drag": st.tuples(*[st.floats(0.0, 1.0)] * 3),
    "rotor_inertia": st.floats(0.0, 1e-3),
}


@st.composite
def _plant_deviations(draw):
    """A plant block: any of the absolute values or scales, never both of one quantity."""
    block = {}
    for quantity in ("mass", "inertia", "drag"):
        kind = draw(st.sampled_from(["", quantity, f"{quantity}_scale"]))
        if kind:
            block[kind] = draw(_DEVIATION_VALUES[kind])
    for name in ("rot_drag", "rotor_inertia"):
        if draw(st.booleans()):
            block[name] = draw(_DEVIATION_VALUES[name])
    return block


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["paper_2kg", "os4"]), _plant_deviations()),
                min_size=1, max_size=6))  # fmt: skip
def test_each_lane_flies_the_plant_the_schema_describes(runs):
    """The batch's plant parameters, read field by field, are the schema's own plant model
    (PlantSpec.apply of the run's design), exactly."""
    scenarios = [make_scenario(vehicle=v, plant=p) for v, p in runs]
    sim = BatchSimulation(scenarios)
    for lane, (run, _) in enumerate(sim.lanes):
        want, design = scenarios[run].plant_vehicle, scenarios[run].vehicle
        for name in ("mass", "inertia", "drag", "rot_drag", "rotor_inertia", "gravity"):
            assert np.array_equal(getattr(sim.plant, name)[lane], getattr(want, name)), name
            assert np.array_equal(getattr(sim.design, name)[lane], getattr(design, name)), name
