"""The compiled (numba) backend equals the numpy reference loop to round-off."""

from __future__ import annotations

import numpy as np
import pytest

from quadsim import ScenarioError, simulate
from quadsim.schema import scenario_from_dict
from quadsim.simulation import BatchSimulation, summarize

pytest.importorskip("numba")

DURATION = 0.6  # 600 samples: near field (64) plus far-field segments 64, 128, 256


def _scenario(i: int, controller: dict, backend: str, **extra) -> object:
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
        "backend": backend,
        **extra,
    }
    return scenario_from_dict(data)


def _batch(controllers: list[dict], backend: str, extras: list[dict] | None = None) -> list:
    extras = extras or [{} for _ in controllers]
    return [
        _scenario(i, c, backend, **e)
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
    "fosmc_tanh": [
        {"preset": "fosmc_paper", "switching": "tanh", "boundary_layer": 0.05},
        {"preset": "fosmc_paper", "switching": "tanh", "beta": 0.8, "k": 2.0},
    ],
}


def _records(scenarios: list) -> tuple[BatchSimulation, dict]:
    sim = BatchSimulation(scenarios)
    return sim, sim.run()


def _assert_same(scenarios_np: list, scenarios_nb: list) -> None:
    sim_np, ref = _records(scenarios_np)
    sim_nb, out = _records(scenarios_nb)
    assert (sim_np.backend, sim_nb.backend) == ("numpy", "numba")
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
        assert rel <= 1e-12, f"{key}: relative difference {rel:.2e}"
    s_np, s_nb = summarize(sim_np, ref), summarize(sim_nb, out)
    numeric = s_np.select_dtypes("number").columns
    np.testing.assert_allclose(
        s_nb[numeric].to_numpy(float), s_np[numeric].to_numpy(float), rtol=1e-9, atol=1e-9
    )
    assert s_np.drop(columns=numeric).equals(s_nb.drop(columns=numeric))


@pytest.mark.parametrize("case", sorted(CASES))
def test_numba_equals_numpy_per_lane_parameters(case):
    controllers = CASES[case]
    _assert_same(_batch(controllers, "numpy"), _batch(controllers, "numba"))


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

    _assert_same(batch("numpy"), batch("numba"))


def test_numba_equals_numpy_when_a_lane_diverges():
    # A tight velocity envelope makes the third lane leave it during the step.
    controllers = CASES["fosmc"]
    extras = [{}, {}, {"envelope": {"velocity": 0.3}}]
    scen_np, scen_nb = _batch(controllers, "numpy", extras), _batch(controllers, "numba", extras)
    _assert_same(scen_np, scen_nb)
    sim = BatchSimulation(scen_nb)
    assert sim.run()["diverged_at"][2] > 0


def test_auto_backend_selection_and_errors():
    fosmc = _batch([{"preset": "fosmc_paper"}], "auto")
    assert BatchSimulation(fosmc).backend == "numba"
    adaptive_spec = {"type": "adaptive_fosmc", "beta": 0.5, "lambda": 5.0, "eta": 10.0,
                     "k": 1.0, "gamma": 50.0}  # fmt: skip
    adaptive = scenario_from_dict(
        {**fosmc[0].model_dump(by_alias=True), "controllers": [adaptive_spec]}
    )
    assert BatchSimulation([adaptive]).backend == "numpy"
    with pytest.raises(ScenarioError, match="numba cannot run this scenario"):
        BatchSimulation([adaptive.model_copy(update={"backend": "numba"})])
    direct = scenario_from_dict(
        {**fosmc[0].model_dump(by_alias=True), "fractional": {"method": "direct"}}
    )
    assert BatchSimulation([direct]).backend == "numpy"
    # The backend is not part of what is computed: same fingerprint, and simulate reports it.
    assert fosmc[0].fingerprint() == fosmc[0].model_copy(update={"backend": "numpy"}).fingerprint()
    assert simulate(fosmc).backend == "numba"


@pytest.fixture
def lane_threads(monkeypatch):
    """The kernels split even these few lanes over two threads."""
    from quadsim import kernels

    monkeypatch.setattr(kernels, "MIN_LANES_PER_THREAD", 1)
    kernels.set_threads(2)
    yield
    kernels.set_threads(None)


@pytest.mark.parametrize("case", ["fosmc", "smc_sat"])
def test_threaded_lane_ranges_equal_numpy(lane_threads, case):
    # Lane ranges of 1 and 2 lanes run in two threads, each with its own far-field rows.
    controllers = CASES[case]
    _assert_same(_batch(controllers, "numpy"), _batch(controllers, "numba"))


def test_threaded_records_equal_serial_exactly(lane_threads):
    # Splitting lanes changes no arithmetic: the records are bitwise those of one thread,
    # here with two controller groups (each split in two) and a diverging lane.
    from quadsim import kernels

    controllers = [*CASES["fosmc"], *CASES["fbl"]]
    extras = [{}, {}, {"envelope": {"velocity": 0.3}}, {}, {}, {}]
    threaded = BatchSimulation(_batch(controllers, "numba", extras)).run()
    kernels.set_threads(1)
    serial = BatchSimulation(_batch(controllers, "numba", extras)).run()
    assert set(threaded) == set(serial)
    for key in serial:
        np.testing.assert_array_equal(threaded[key], serial[key], err_msg=key)


def test_set_threads_rejects_zero():
    from quadsim import kernels

    with pytest.raises(ValueError, match="at least one thread"):
        kernels.set_threads(0)
