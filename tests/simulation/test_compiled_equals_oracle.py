"""The compiled loop equals the numpy oracle (tests/oracle) for every registered controller,
fractional method and hardware block: 1e-12 relative on records (ft_fosmc 1e-10, see
TOLERANCE), 1e-9 on metrics.

The oracle is quadsim's former numpy loop, an independent implementation (vectorised over
lanes, one class per controller); only the two sums of a fractional operator and the
near-hover divisions are ordered differently, so agreement is round-off, not bitwise.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from oracle.loop import ORACLE_CONTROLLERS, oracle_records

from quadsim import simulate
from quadsim.controllers import controller_types
from quadsim.schema import scenario_from_dict
from quadsim.simulation import driver
from quadsim.simulation.batch import BatchSimulation, summarize

ROOT = Path(__file__).resolve().parents[2]

DURATION = 0.6  # 600 samples: near field (64) plus far-field segments 64, 128, 256


def _scenario(i: int, controller: dict, backend: str = "auto", **extra) -> object:
    data = {
        "name": f"k{i}",
        "duration": DURATION,
        "dt": 0.001,
        "vehicle": "paper_2kg",
        "plant": {"mass": 2.0 + 0.7 * i},
        "trajectory": {
            "type": "hover",
            "position": [0, 0, 1],
            "step": {"time": 0.05, "position": [0.4 - 0.1 * i, 0.2, 1.3], "transition_time": 0.3},
        },
        "controllers": [controller],
        "output": {"timeseries": False},
        **extra,
    }
    return scenario_from_dict(data)


def _batch(controllers: list[dict], extras: list[dict] | None = None, **common) -> list:
    extras = extras or [{} for _ in controllers]
    return [
        _scenario(i, c, **{**common, **e})
        for i, (c, e) in enumerate(zip(controllers, extras, strict=True))
    ]


# Per-lane different parameters; FOSMC lanes have distinct orders (several weight groups).
CASES = {
    "fbl": [
        {"preset": "fbl_paper"},
        {"preset": "fbl_paper", "kp": {"z": 80.0, "roll": 120.0, "pitch": 90.0, "yaw": 60.0}},
        {"preset": "fbl_paper", "ki": 2.0, "outer": {"kp": 1.5, "kd": 2.5}},
    ],
    "smc": [
        {"preset": "smc_classical"},
        {"preset": "smc_classical", "lambda": 4.0, "k": 2.0},
        {"preset": "smc_classical", "eta": 6.0, "outer": {"filter_bandwidth": 30.0}},
    ],
    "smc_sat": [
        {"preset": "smc_classical", "switching": "sat", "boundary_layer": 0.1},
        {"preset": "smc_classical", "switching": "sat", "boundary_layer": 0.02, "k": 3.0},
    ],
    "fosmc": [
        {"preset": "fosmc_paper"},
        {"preset": "fosmc_paper", "beta": 0.3, "lambda": 4.0},
        {"preset": "fosmc_paper", "beta": {"z": 0.7, "roll": 0.2, "pitch": 0.4, "yaw": 0.6}},
    ],
    "pid": [
        {"type": "pid", "kp": 100.0, "kd": 20.0, "ki": 5.0},
        # a tight clamp that the integral reaches: the anti-windup branches both run
        {"type": "pid", "kp": 80.0, "kd": 15.0, "ki": 400.0, "integral_limit": 0.05},
        {
            "type": "pid",
            "kp": {"z": 60.0, "roll": 150.0, "pitch": 120.0, "yaw": 40.0},
            "kd": 12.0,
            "ki": 0.0,
        },
    ],
    "fopid": [
        {"preset": "fopid"},
        # a tight clamp that the integral reaches: the conditional integration runs
        {"preset": "fopid", "ki": 400.0, "integral_limit": 0.05, "i_order": 0.5, "d_order": 0.7},
        {
            "preset": "fopid",
            "i_order": {"z": 1.0, "roll": 0.3, "pitch": 0.6, "yaw": 0.95},
            "d_order": {"z": 1.0, "roll": 0.8, "pitch": 0.5, "yaw": 0.2},
            "ki": 2.0,
        },
    ],
    "ft_fosmc": [
        {"preset": "ft_fosmc"},
        {"preset": "ft_fosmc", "beta": 0.3, "a": 0.3, "b": 2.0, "k1": 8.0, "k2": 0.5, "k": 0.0},
        {
            "preset": "ft_fosmc",
            "switching": "sat",
            "boundary_layer": 0.1,
            "eta": 3.0,
            "beta": {"z": 0.7, "roll": 0.2, "pitch": 0.4, "yaw": 0.6},
            "k1": {"z": 2.0, "roll": 6.0, "pitch": 6.0, "yaw": 3.0},
        },
    ],
    "fosmc_tanh": [
        {"preset": "fosmc_paper", "switching": "tanh", "boundary_layer": 0.05},
        {"preset": "fosmc_paper", "switching": "tanh", "beta": 0.8, "k": 2.0},
    ],
    "robust_fosmc": [
        {"preset": "robust_fosmc"},
        {
            "preset": "robust_fosmc",
            "beta": 0.3,
            "eta0": 1.0,
            "bounds": {"mass": [1.0, 6.0], "drag": [0.0, 0.05], "force": 2.0, "torque": 0.1},
        },
        {
            "preset": "robust_fosmc",
            "switching": "sat",
            "boundary_layer": 0.1,
            "beta": {"z": 0.7, "roll": 0.2, "pitch": 0.4, "yaw": 0.6},
        },
    ],  # fmt: skip
    "adaptive_fosmc": [
        {"preset": "adaptive_fosmc"},
        # a low k_max that the adaptation reaches: the projection runs
        {"preset": "adaptive_fosmc", "beta": 0.3, "gamma": 400.0, "k_max": 2.0},
        {"preset": "adaptive_fosmc", "switching": "tanh", "dead_zone": 0.0, "k": 0.0},
    ],
    # mixed switching laws in one group: each lane has its own code
    "smc_mixed": [
        {"preset": "smc_classical"},
        {"preset": "smc_classical", "switching": "sat", "boundary_layer": 0.1},
        {"preset": "smc_classical", "switching": "tanh", "boundary_layer": 0.02},
    ],
}


# Relative tolerance on records per case (default 1e-12). ft_fosmc: near S = 0 the discrete
# finite-time term S -> S - dt k1 |S|^a sgn S has slope 1 - dt k1 a |S|^(a-1), below -1 for
# |S| < (dt k1 a / 2)^(1/(1-a)) (7e-5 for the case a = 0.3, k1 = 8): the chattering there
# expands round-off differences by up to that factor per sample (measured 1.5e-11 after
# 600 samples with the oustaloup method, <= 1e-13 otherwise).
TOLERANCE = {"ft_fosmc": 1e-10}


def _assert_same(scenarios: list, oracles: dict | None = None, rtol: float = 1e-12) -> dict:
    """Run the batch compiled and in the oracle; compare records and metrics."""
    sim = BatchSimulation(scenarios)
    out = sim.run()
    ref = oracle_records(BatchSimulation(scenarios), oracles)
    assert set(ref) == set(out)
    np.testing.assert_array_equal(ref["diverged_at"], out["diverged_at"])
    for key in ref:
        a, b = ref[key], out[key]
        if a.dtype.kind != "f":
            continue
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=key)
        with np.errstate(invalid="ignore"):
            scale = np.nanmax(np.abs(a), axis=0, initial=0.0) + 1e-300
        rel = np.nanmax(np.abs(a - b) / scale, initial=0.0)
        assert rel <= rtol, f"{key}: relative difference {rel:.2e}"
    s_ref, s_out = summarize(sim, ref), summarize(sim, out)
    numeric = s_ref.select_dtypes("number").columns
    np.testing.assert_allclose(
        s_out[numeric].to_numpy(float), s_ref[numeric].to_numpy(float), rtol=1e-9, atol=1e-9
    )
    assert s_ref.drop(columns=numeric).equals(s_out.drop(columns=numeric))
    return out


@pytest.mark.parametrize("case", sorted(CASES))
def test_compiled_equals_oracle_per_lane_parameters(case):
    _assert_same(_batch(CASES[case]), rtol=TOLERANCE.get(case, 1e-12))


def test_every_builtin_controller_is_covered():
    # A new built-in controller needs an oracle and a case here; plugins test their own.
    builtin = {t for t, cls in controller_types().items() if cls.__module__.startswith("quadsim.")}
    assert builtin == set(ORACLE_CONTROLLERS)
    assert builtin <= set(CASES)


METHODS = {
    "direct": {"method": "direct"},
    "partitioned_32": {"method": "partitioned", "options": {"near_field": 32}},
    "soe": {"method": "soe"},
    "window": {"method": "window", "options": {"length": 100}},
    "oustaloup": {"method": "oustaloup", "options": {"w_b": 1e-3, "w_h": 1e3, "n": 4}},
    "refined_oustaloup": {
        "method": "refined_oustaloup",
        "options": {"w_b": 1e-2, "w_h": 1e2, "n": 3},
    },
}


@pytest.mark.parametrize("method", sorted(METHODS))
@pytest.mark.parametrize("case", ["fosmc", "robust_fosmc", "adaptive_fosmc", "fopid", "ft_fosmc"])
def test_compiled_equals_oracle_for_every_fractional_method(method, case):
    _assert_same(_batch(CASES[case], fractional=METHODS[method]), rtol=TOLERANCE.get(case, 1e-12))


HARDWARE = {
    # saturating rotors with a motor lag (the OS4 airframe carries rotor data)
    "rotors_lag": {"vehicle": "os4", "rotors": {"enabled": True, "max_speed": 330.0,
                                                 "time_constant": 0.02}},
    "rotors_instant": {"vehicle": "os4", "rotors": {"enabled": True}},
    "sensors": {"sensors": {"noise_std": {"position": 0.01, "rates": 0.02},
                            "bias": {"attitude": 0.002}, "delay": 0.003}, "seed": 3},
    "thrust_limit": {"thrust_limit": 21.0},
}  # fmt: skip


@pytest.mark.parametrize("block", sorted(HARDWARE))
@pytest.mark.parametrize("case", ["fbl", "fosmc", "robust_fosmc"])
def test_compiled_equals_oracle_with_hardware(block, case):
    # Only the first two lanes get the block: lanes with and without it share one group.
    extras = [HARDWARE[block], HARDWARE[block], {}]
    if block.startswith("rotors"):
        extras[2] = {"vehicle": "os4"}
    out = _assert_same(_batch(CASES[case], extras))
    if block == "thrust_limit":
        assert np.nanmax(out["inputs"][:, :2, 0]) <= 21.0


def test_numba_equals_numpy_with_wind_disturbances_and_mixed_controllers():
    # Two controller groups per run (FBL and FOSMC lanes interleaved: non-contiguous lanes),
    # constant wind, Dryden turbulence, a step force and a sinusoid torque.
    extras = [
        {
            "wind": {"constant": [1.0, -0.5, 0.0]},
            "disturbances": [
                {
                    "kind": "step",
                    "target": "force",
                    "axis": "x",
                    "magnitude": 2.0,
                    "t_start": 0.2,
                    "t_end": 0.4,
                },
                {
                    "kind": "sinusoid",
                    "target": "torque",
                    "axis": "y",
                    "amplitude": 0.05,
                    "frequency": 3.0,
                    "t_start": 0.1,
                },
            ],  # fmt: skip
        },
        {"wind": {"turbulence": {"intensity": "light"}}},
    ]
    pair = [{"preset": "fbl_paper"}, {"preset": "fosmc_paper", "beta": 0.4}]
    both = [{"preset": "fbl_paper"}, {"preset": "fosmc_paper"}]

    def batch(backend):
        return [
            _scenario(0, pair[0], backend, **extras[0]) .model_copy(
                update={"controllers": [
                    _scenario(0, c, backend).controllers[0] for c in pair
                ]}
            ),
            _scenario(1, both[0], backend, **extras[1]).model_copy(
                update={"controllers": [
                    _scenario(1, c, backend).controllers[0] for c in both
                ]}
            ),
        ]  # fmt: skip

    _assert_same(batch("auto"))


def test_compiled_equals_oracle_when_a_lane_diverges():
    # A tight velocity envelope makes the third lane leave it during the step.
    extras = [{}, {}, {"envelope": {"velocity": 0.3}}]
    out = _assert_same(_batch(CASES["fosmc"], extras))
    assert out["diverged_at"][2] > 0


def test_backend_is_recorded_and_not_fingerprinted():
    fosmc = _batch([{"preset": "fosmc_paper"}])
    assert fosmc[0].fingerprint() == fosmc[0].model_copy(update={"backend": "numba"}).fingerprint()
    assert simulate(fosmc).backend == "numba"


@pytest.fixture
def lane_threads(monkeypatch):
    """The loop splits even these few lanes over two threads."""
    monkeypatch.setattr(driver, "MIN_LANES_PER_THREAD", 1)
    driver.set_threads(2)
    yield
    driver.set_threads(None)


@pytest.mark.parametrize("case", ["fosmc", "smc_sat"])
def test_threaded_lane_ranges_equal_oracle(lane_threads, case):
    # Lane ranges of 1 and 2 lanes run in two threads, each with its own far-field rows.
    _assert_same(_batch(CASES[case]))


def test_threaded_records_equal_serial_exactly(lane_threads):
    # Splitting lanes changes no arithmetic: the records are bitwise those of one thread,
    # here with two controller groups (each split in two) and a diverging lane.
    controllers = [*CASES["fosmc"], *CASES["fbl"]]
    extras = [{}, {}, {"envelope": {"velocity": 0.3}}, {}, {}, {}]
    threaded = BatchSimulation(_batch(controllers, extras)).run()
    driver.set_threads(1)
    serial = BatchSimulation(_batch(controllers, extras)).run()
    assert set(threaded) == set(serial)
    for key in serial:
        np.testing.assert_array_equal(threaded[key], serial[key], err_msg=key)


def test_groups_on_threads_equal_serial_exactly(monkeypatch):
    # Too few lanes to split: each thread takes whole controller groups through every chunk
    # (driver._run_groups_concurrently). The six built-ins with sensor noise (drawn per chunk,
    # in order, whichever group asks first) give bitwise the records of one thread.
    from quadsim import load_scenario

    scenario = load_scenario(ROOT / "scenarios" / "all_controllers_sensors.yaml")
    scenario = scenario_from_dict({**scenario.resolved(), "duration": 1.5})
    calls = []
    concurrent = driver._run_groups_concurrently
    monkeypatch.setattr(driver, "_run_groups_concurrently",
                        lambda *a, **k: calls.append(1) or concurrent(*a, **k))  # fmt: skip
    driver.set_threads(2)
    try:
        threaded = BatchSimulation([scenario]).run()
        assert calls, "the batch did not run its groups on threads"
        driver.set_threads(1)
        serial = BatchSimulation([scenario]).run()
    finally:
        driver.set_threads(None)
    assert len(calls) == 1
    assert set(threaded) == set(serial)
    for key in serial:
        np.testing.assert_array_equal(threaded[key], serial[key], err_msg=key)


def test_set_threads_rejects_zero():
    with pytest.raises(ValueError, match="at least one thread"):
        driver.set_threads(0)
