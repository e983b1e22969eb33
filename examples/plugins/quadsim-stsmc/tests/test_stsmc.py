"""The super-twisting plugin: registration and completeness, its compiled law against an
independent numpy implementation, a hover check, and closed-loop properties with closed forms.

Only an installed quadsim is needed (its public :mod:`quadsim.testing`), not its checkout.
"""

from __future__ import annotations

import hashlib
import math
from importlib import metadata

import numpy as np
import pytest
from quadsim_stsmc.controller import DEFAULT_K1, DEFAULT_K2, DEFAULT_L, SuperTwisting
from stsmc_reference import SuperTwistingReference

from quadsim.controllers import ENTRY_POINT_GROUP, controller_types
from quadsim.io import provenance
from quadsim.schema import scenario_from_dict
from quadsim.simulation import BatchSimulation
from quadsim.testing import check_controller, compare_law, hover_check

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


# -- registration -------------------------------------------------------------------------------


def test_registered_through_the_entry_point():
    names = {e.name: e.value for e in metadata.entry_points(group=ENTRY_POINT_GROUP)}
    assert names.get("stsmc") == "quadsim_stsmc.controller:SuperTwisting"
    assert controller_types()["stsmc"] is SuperTwisting
    # Results computed by the plugin name its distribution, version and source in their
    # manifest: the digest covers the package's modules, so an edited editable install shows.
    recorded = provenance()["controller_plugins"]["stsmc"]
    assert recorded["distribution"] == "quadsim-stsmc"
    assert recorded["version"] == metadata.version("quadsim-stsmc")
    assert len(recorded["source_sha256"]) == len(hashlib.sha256().hexdigest())


def test_complete():
    # What quadsim checks of its own built-ins: defaults that make a complete entry, a spec
    # with a unit in every field, sweep names that resolve, consistent sizes, the law's
    # first-use check, the memory estimate, a loop that compiles and runs.
    check_controller("stsmc")


def test_default_gains_are_levants_choice():
    # k1 = 1.5 sqrt(L), k2 = 1.1 L (Levant 1998), to the three digits the defaults keep.
    spec = _scenario([{"type": "stsmc"}]).controllers[0]
    for channel, bound in DEFAULT_L.items():
        assert getattr(spec.k1, channel) == pytest.approx(1.5 * math.sqrt(bound), rel=5e-3)
        assert getattr(spec.k2, channel) == pytest.approx(1.1 * bound, rel=5e-3)
    assert spec.k1.as_tuple() == tuple(DEFAULT_K1.values())
    assert spec.k2.as_tuple() == tuple(DEFAULT_K2.values())


# -- compiled law == numpy reference --------------------------------------------------------------

#: Lanes of the comparison: the defaults, per-channel gains, soft gains.
LANES = [
    {},
    {"lambda": 3.0, "k1": 4.0, "k2": {"z": 9.0, "roll": 30.0, "pitch": 25.0, "yaw": 5.0}},
    {"k1": {"z": 2.0, "roll": 8.0, "pitch": 7.0, "yaw": 1.0}, "k2": 3.0},
]


def test_compiled_law_equals_numpy_reference():
    # Round-off agreement (1e-12 of each output's peak) over 400 random samples of three lanes
    # with their own gains and design models.
    result = compare_law("stsmc", SuperTwistingReference, LANES, samples=400)
    # The samples reached the law's switching: S changed sign and z moved on every lane.
    s_z = result.compiled[:, :, result.names.index("s_z")]
    integral = result.compiled[:, :, result.names.index("integral_theta")]
    assert np.all(np.any(np.diff(np.sign(s_z), axis=0) != 0, axis=0))
    assert np.all(np.abs(integral[-1]) > 0)


class _StepsBeforeUse(SuperTwistingReference):
    """The reference with z stepped before it is used: a plausible slip of a real author."""

    def step(self, x):
        self.integral = self.integral - x.dt * self.k2 * np.sign(x.error_rate + self.lam * x.error)
        return super().step(x)


def test_the_comparison_catches_a_state_stepped_before_use():
    with pytest.raises(AssertionError, match="integral_z"):
        compare_law("stsmc", _StepsBeforeUse, LANES, samples=50)


def test_holds_hover_with_thrust_equal_to_weight():
    # Nominal vehicle: after the step it rests at the reference within 1 cm, where the thrust
    # must balance the weight (1 % of m g) and the torques vanish.
    hover_check({"type": "stsmc"})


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
