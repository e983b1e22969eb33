"""The super-twisting plugin: registration, its compiled law against an independent numpy
implementation, and closed-loop properties with closed forms.

The oracle loop is quadsim's own (``tests/oracle`` of the quadsim checkout this example lives
in); set ``QUADSIM_CHECKOUT`` to the checkout if the plugin was moved out of it.
"""

from __future__ import annotations

import math
import os
import sys
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
from quadsim_stsmc.controller import DEFAULT_K1, DEFAULT_K2, DEFAULT_L, SuperTwisting

from quadsim.controllers import ENTRY_POINT_GROUP, controller_types
from quadsim.io import provenance
from quadsim.schema import scenario_from_dict
from quadsim.simulation import BatchSimulation, summarize

CHECKOUT = Path(os.environ.get("QUADSIM_CHECKOUT", Path(__file__).resolve().parents[4]))
if not (CHECKOUT / "tests" / "oracle" / "loop.py").is_file():
    pytest.skip(f"no quadsim checkout with tests/oracle at {CHECKOUT}", allow_module_level=True)
sys.path.insert(0, str(CHECKOUT / "tests"))

from oracle.loop import ORACLE_CONTROLLERS, oracle_records  # noqa: E402
from stsmc_oracle import SuperTwistingOracle  # noqa: E402

ORACLES = {**ORACLE_CONTROLLERS, "stsmc": SuperTwistingOracle}
DESIGN_MASS = 2.0  # [kg], paper_2kg


def _scenario(controllers: list, **extra) -> object:
    data = {
        "name": "stsmc_test",
        "duration": 0.6,
        "dt": 0.001,
        "vehicle": "paper_2kg",
        "trajectory": {
            "type": "hover",
            "position": [0, 0, 1],
            "step": {"time": 0.05, "position": [0.4, 0.2, 1.3], "transition_time": 0.3},
        },
        "controllers": controllers,
        "output": {"timeseries": False},
        **extra,
    }
    return scenario_from_dict(data)


def _assert_equals_oracle(scenarios: list) -> dict:
    """Compiled records equal the numpy oracle's: 1e-12 relative to each record's peak."""
    sim = BatchSimulation(scenarios)
    out = sim.run()
    ref = oracle_records(BatchSimulation(scenarios), ORACLES)
    assert set(ref) == set(out)
    np.testing.assert_array_equal(ref["diverged_at"], out["diverged_at"])
    for key in ref:
        a, b = ref[key], out[key]
        if a.dtype.kind != "f":
            continue
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=key)
        scale = np.nanmax(np.abs(a), axis=0, initial=0.0) + 1e-300
        rel = np.nanmax(np.abs(a - b) / scale, initial=0.0)
        assert rel <= 1e-12, f"{key}: relative difference {rel:.2e}"
    s_ref, s_out = summarize(sim, ref), summarize(sim, out)
    numeric = s_ref.select_dtypes("number").columns
    np.testing.assert_allclose(
        s_out[numeric].to_numpy(float), s_ref[numeric].to_numpy(float), rtol=1e-9, atol=1e-9
    )
    return out


# -- registration -------------------------------------------------------------------------------


def test_registered_through_the_entry_point():
    names = {e.name: e.value for e in metadata.entry_points(group=ENTRY_POINT_GROUP)}
    assert names.get("stsmc") == "quadsim_stsmc.controller:SuperTwisting"
    assert controller_types()["stsmc"] is SuperTwisting
    # Results computed by the plugin name its distribution and version in their manifest.
    version = metadata.version("quadsim-stsmc")
    assert provenance()["controller_plugins"]["stsmc"] == f"quadsim-stsmc {version}"


def test_default_gains_are_levants_choice():
    # k1 = 1.5 sqrt(L), k2 = 1.1 L (Levant 1998), to the three digits the defaults keep.
    spec = _scenario([{"type": "stsmc"}]).controllers[0]
    for channel, bound in DEFAULT_L.items():
        assert getattr(spec.k1, channel) == pytest.approx(1.5 * math.sqrt(bound), rel=5e-3)
        assert getattr(spec.k2, channel) == pytest.approx(1.1 * bound, rel=5e-3)
    assert spec.k1.as_tuple() == tuple(DEFAULT_K1.values())
    assert spec.k2.as_tuple() == tuple(DEFAULT_K2.values())


# -- compiled law == numpy oracle ---------------------------------------------------------------


def test_compiled_law_equals_numpy_oracle_per_lane_parameters():
    # Three runs of different plant masses; per-lane, per-channel gains; an FOSMC lane in the
    # same batch (a second controller group, interleaved lanes).
    controllers = [
        [{"type": "stsmc"}, {"preset": "fosmc_paper"}],
        [{"type": "stsmc", "lambda": 3.0, "k1": 4.0, "k2": {"z": 9.0, "roll": 30.0,
                                                            "pitch": 25.0, "yaw": 5.0}}],
        [{"type": "stsmc", "name": "soft", "k1": {"z": 2.0, "roll": 8.0, "pitch": 7.0,
                                                  "yaw": 1.0}, "k2": 3.0,
          "outer": {"kp": 1.5, "kd": 2.5, "filter_bandwidth": 30.0}}],
    ]  # fmt: skip
    scenarios = [
        _scenario(c, name=f"run{i}", plant={"mass": 2.0 + 0.9 * i})
        for i, c in enumerate(controllers)
    ]
    out = _assert_equals_oracle(scenarios)
    # The comparison covered the law's switching: S changed sign and z moved on some lane.
    assert np.any(np.diff(np.sign(out["s_z"]), axis=0) != 0)
    assert np.nanmax(np.abs(out["integral_theta"])) > 0


def test_compiled_law_equals_numpy_oracle_with_sensors_wind_and_a_disturbance():
    extra = {
        "sensors": {"noise_std": {"position": 0.01, "rates": 0.02}, "delay": 0.002},
        "seed": 7,
        "wind": {"constant": [1.0, -0.5, 0.0]},
        "disturbances": [{"kind": "step", "target": "force", "axis": "z", "magnitude": 3.0,
                          "t_start": 0.2}],
    }  # fmt: skip
    _assert_equals_oracle([_scenario([{"type": "stsmc"}], **extra)])


# -- closed-loop properties ---------------------------------------------------------------------

FORCE = 4.0  # [N], upward step force on the z axis from t = 1 s
LAMBDA, ETA, K, EPS = 5.0, 10.0, 5.0, 0.05  # SMC of the comparison, sat boundary layer


def _force_step(dt: float, controllers: list, duration: float = 6.0) -> dict:
    """Nominal plant (2 kg, design = plant) hovering at 2 m, a constant z force from 1 s."""
    data = {
        "name": "force_step",
        "duration": duration,
        "dt": dt,
        "vehicle": "paper_2kg",
        "trajectory": {"type": "hover", "position": [0.0, 0.0, 2.0]},
        "controllers": controllers,
        "disturbances": [{"kind": "step", "target": "force", "axis": "z", "magnitude": FORCE,
                          "t_start": 1.0}],
        "output": {"timeseries": False},
    }  # fmt: skip
    return BatchSimulation([scenario_from_dict(data)]).run()


def _last_second(values: np.ndarray, dt: float) -> np.ndarray:
    return values[-round(1.0 / dt) :]


def test_constant_force_rejected_without_steady_state_error_unlike_smc():
    # With the design model exact, S_dot = v - F/m for super-twisting: S = 0 needs z = F/m,
    # which the integral term reaches, so e -> 0. SMC with the same lambda and a sat boundary
    # layer settles inside the layer where eta S + k S / eps = -F/m, i.e. at the closed form
    # e_ss = -(F/m) / (lambda (eta + k/eps)) (e = reference - measured, the force lifts).
    dt = 0.001
    smc = {"preset": "smc_classical", "lambda": LAMBDA, "eta": ETA, "k": K,
           "switching": "sat", "boundary_layer": EPS}  # fmt: skip
    rec = _force_step(dt, [{"type": "stsmc", "lambda": LAMBDA}, smc])
    error = _last_second(2.0 - rec["states"][:, :, 2], dt)
    e_smc = -(FORCE / DESIGN_MASS) / (LAMBDA * (ETA + K / EPS))
    # SMC: a linear first-order loop 5 s after the step, transients below e^-5 of e_ss.
    np.testing.assert_allclose(error[:, 1], e_smc, rtol=1e-6)
    # Super-twisting: the error is only the discrete sliding accuracy, |e| <= max|S| / lambda
    # once e_dot averages out; about a thousandth of SMC's here (3.8e-6 m at dt = 1 ms).
    surface = _last_second(rec["s_z"][:, 0], dt)
    assert np.max(np.abs(error[:, 0])) <= np.max(np.abs(surface)) / LAMBDA * 1.1
    assert np.max(np.abs(error[:, 0])) < 1e-2 * abs(e_smc)
    # The integral term carries the disturbance: mean v = F/m over a window where S stays
    # bounded, and |k1 |S|^1/2| <= k1 sqrt(max|S|) bounds the part of v that is not z.
    z_mean = _last_second(rec["integral_z"][:, 0], dt).mean()
    bound = DEFAULT_K1["z"] * math.sqrt(np.max(np.abs(surface)))
    assert abs(z_mean - FORCE / DESIGN_MASS) <= bound


def test_sliding_accuracy_is_second_order_in_the_sample_time():
    # Levant (1993): with sampling dt the super-twisting keeps |S| = O(dt^2); first-order SMC
    # with sgn keeps only O(dt). The observed order between dt = 1, 0.5, 0.25 ms is about
    # 1.8 and 2.4 for super-twisting and 1.0 for SMC; 1.5 separates the two with margin.
    steps = (0.001, 0.0005, 0.00025)
    peaks = []
    for dt in steps:
        rec = _force_step(dt, [{"type": "stsmc"}, {"preset": "smc_classical"}])
        peaks.append(np.max(np.abs(_last_second(rec["s_z"], dt)), axis=0))
    peaks = np.array(peaks)
    orders = np.log2(peaks[:-1] / peaks[1:])  # (halvings, controllers)
    assert np.all(orders[:, 0] > 1.5), orders
    assert np.all(np.abs(orders[:, 1] - 1.0) < 0.2), orders


def test_nominal_hover_step_converges():
    # Design = plant: the altitude step of 0.5 m is tracked and the error decays to the
    # sliding accuracy; the surface's decay after the step is that of e = S/lambda.
    dt = 0.001
    data = {
        "name": "nominal_step",
        "duration": 5.0,
        "dt": dt,
        "vehicle": "paper_2kg",
        "trajectory": {
            "type": "hover",
            "position": [0.0, 0.0, 2.0],
            "step": {"time": 0.5, "position": [0.5, 0.0, 2.5], "transition_time": 1.0},
        },
        "controllers": [{"type": "stsmc"}],
        "output": {"timeseries": False},
    }
    rec = BatchSimulation([scenario_from_dict(data)]).run()
    error = 2.5 - rec["states"][:, 0, 2]
    assert np.all(np.isfinite(error))
    assert np.max(np.abs(_last_second(error, dt))) < 1e-5
    # During the transition the reference moves but the design model is exact: S stays in a
    # small neighbourhood of zero throughout (no reaching phase after t = 0).
    assert np.max(np.abs(rec["s_z"][:, 0])) < 1e-3
