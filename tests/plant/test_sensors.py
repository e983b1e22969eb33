"""Sensor model: noise statistics, bias, whole-sample delay, seeding and batch independence."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from oracle.sensors import SensorModel
from support import make_scenario

from quadsim.foundation.errors import ScenarioError
from quadsim.plant.model import STATE_NAMES
from quadsim.simulation.batch import simulate

NOISE = {"position": 0.01, "velocity": 0.05, "attitude": 0.002, "rates": [0.01, 0.02, 0.03]}
BIAS = {"position": [0.02, -0.01, 0.005], "attitude": 0.001}
STD = np.array([0.01] * 3 + [0.05] * 3 + [0.002] * 3 + [0.01, 0.02, 0.03])
OFFSET = np.array([0.02, -0.01, 0.005] + [0.0] * 3 + [0.001] * 3 + [0.0] * 3)
MEAS = [f"{n}_meas" for n in STATE_NAMES]


def _model(n_lanes=1, delay=0, std=STD, bias=OFFSET, seed=7, runs=None):
    runs = np.zeros(n_lanes, dtype=int) if runs is None else np.asarray(runs)
    seeds = [np.random.SeedSequence(seed + r) for r in range(runs.max() + 1)]
    return SensorModel(
        np.tile(std, (n_lanes, 1)),
        np.tile(bias, (n_lanes, 1)),
        np.full(n_lanes, delay),
        runs,
        seeds,
    )


def test_noise_mean_and_std_match_the_spec():
    n = 40_000
    sensor = _model()
    truth = np.zeros((1, 12))
    errors = np.array([sensor.measure(truth)[0] for _ in range(n)])
    # Sample mean ~ N(bias, s^2/n), sample std ~ N(s, s^2/2n): 5 standard errors each, so a
    # correct model fails with probability ~1e-5 over the 24 checks (the seed is fixed anyway).
    np.testing.assert_array_less(np.abs(errors.mean(axis=0) - OFFSET), 5 * STD / np.sqrt(n))
    np.testing.assert_array_less(np.abs(errors.std(axis=0) - STD), 5 * STD / np.sqrt(2 * n))
    # White: lag-1 autocorrelation of each component within 5/sqrt(n) of zero.
    centred = errors - errors.mean(axis=0)
    lag1 = (centred[1:] * centred[:-1]).mean(axis=0) / centred.var(axis=0)
    np.testing.assert_array_less(np.abs(lag1), 5 / np.sqrt(n))


def test_delay_shifts_the_measurement_by_exactly_n_samples():
    n, delay = 300, 7
    truth = np.cumsum(np.random.default_rng(1).standard_normal((n, 1, 12)), axis=0)
    undelayed, delayed = _model(delay=0), _model(delay=delay)
    a = np.array([undelayed.measure(x)[0] for x in truth])
    b = np.array([delayed.measure(x)[0] for x in truth])
    # The noise belongs to the sampling instant: the delayed stream is the same one, shifted.
    np.testing.assert_array_equal(b[delay:], a[:-delay])
    np.testing.assert_array_equal(b[:delay], np.repeat(a[:1], delay, axis=0))  # first one held


def test_zero_noise_measurement_is_delayed_truth_plus_bias_in_closed_loop():
    scenario = make_scenario(
        duration=1.0,
        sensors={"bias": BIAS, "delay": 0.01},  # 5 samples at dt = 2 ms
        output={"decimation": 1},
    )
    ts = simulate(scenario).timeseries
    for _, lane in ts.groupby("controller"):
        true, seen = lane[list(STATE_NAMES)].to_numpy(), lane[MEAS].to_numpy()
        np.testing.assert_array_equal(seen[5:], true[:-5] + OFFSET)
        np.testing.assert_array_equal(seen[:5], np.repeat(true[:1] + OFFSET, 5, axis=0))


def test_closed_loop_noise_statistics_and_common_noise_across_controllers():
    scenario = make_scenario(duration=2.0, sensors={"noise_std": NOISE, "bias": BIAS})
    ts = simulate(scenario).timeseries
    errors = {
        c: (g[MEAS].to_numpy() - g[list(STATE_NAMES)].to_numpy())
        for c, g in ts.groupby("controller")
    }
    first = next(iter(errors.values()))
    n = first.shape[0]  # 101 kept samples (decimation 10)
    np.testing.assert_array_less(np.abs(first.mean(axis=0) - OFFSET), 5 * STD / np.sqrt(n))
    np.testing.assert_array_less(np.abs(first.std(axis=0) - STD), 5 * STD / np.sqrt(2 * n))
    # Every controller of a run is flown with the same sensor noise (common random numbers);
    # tolerance: x + e - x loses the last bits of e relative to |x| ~ 2 m.
    for e in errors.values():
        np.testing.assert_allclose(e, first, rtol=0, atol=1e-14)


def test_same_seed_same_result_other_seed_other_noise():
    spec = {"noise_std": NOISE, "delay": 0.004}
    a = simulate(make_scenario(duration=1.0, sensors=spec)).timeseries
    b = simulate(make_scenario(duration=1.0, sensors=spec)).timeseries
    c = simulate(make_scenario(duration=1.0, sensors=spec, seed=1)).timeseries
    pd.testing.assert_frame_equal(a.drop(columns="run_id"), b.drop(columns="run_id"))
    assert np.abs(a["x_meas"] - c["x_meas"]).max() > 1e-3


def test_noise_does_not_depend_on_batch_order_or_company():
    spec = {"noise_std": NOISE}
    one = make_scenario(name="one", duration=1.0, sensors=spec)
    two = make_scenario(name="two", duration=1.0, sensors=spec, plant={"mass": 2.5})
    calm = make_scenario(name="calm", duration=1.0)  # no sensors: sees the truth
    alone = simulate(one).timeseries
    forward = simulate([one, two, calm]).timeseries
    backward = simulate([calm, two, one]).timeseries
    for batch in (forward, backward):
        mine = batch[batch["run_id"] == one.fingerprint()].reset_index(drop=True)
        pd.testing.assert_frame_equal(mine[alone.columns], alone, check_exact=True)
    # The run without sensors has no measurement columns of its own.
    assert forward.loc[forward["run_id"] == calm.fingerprint(), "x_meas"].isna().all()
    # Runs with the same seed draw the same noise whatever their mass (common random numbers);
    # a run with another seed draws independent noise.
    other = make_scenario(name="other", duration=1.0, sensors=spec, seed=5)
    mixed = simulate([one, two, other]).timeseries

    def noise(s):
        rows = mixed[(mixed["run_id"] == s.fingerprint()) & (mixed["controller"] == "fbl")]
        return (rows["x_meas"] - rows["x"]).to_numpy()

    # x_meas - x loses the last bits of the noise relative to |x| ~ 2 m.
    np.testing.assert_allclose(noise(one), noise(two), rtol=0, atol=1e-14)
    r = np.corrcoef(noise(one), noise(other))[0, 1]
    assert abs(r) < 5 / np.sqrt(len(noise(one)))


def test_sensors_off_changes_nothing():
    plain = make_scenario(duration=1.0)
    zero = make_scenario(duration=1.0, sensors={})
    assert "sensors" not in plain.resolved()
    a, b = simulate(plain).timeseries, simulate(zero).timeseries
    pd.testing.assert_frame_equal(a[list(STATE_NAMES)], b[list(STATE_NAMES)], check_exact=True)


def test_delay_must_be_whole_samples():
    with pytest.raises(ScenarioError) as info:
        make_scenario(sensors={"delay": 0.003})  # dt = 2 ms
    assert "sensors.delay" in str(info.value) and "0.004" in str(info.value)
