"""Closed-loop behaviour of the control laws against the theory they are built on."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from support import make_scenario

from quadsim.simulation.batch import simulate

# A pure altitude step (0.5 m, minimum-jerk over 0.5 s, starting at 0.5 s) at the hover point.
Z_STEP = {
    "type": "hover",
    "position": [0.0, 0.0, 2.0],
    "step": {"time": 0.5, "position": [0.0, 0.0, 2.5], "transition_time": 0.5},
}


def lanes(result, name: str) -> pd.DataFrame:
    ts = result.timeseries
    return ts[ts["controller"] == name].drop(columns=["controller"]).reset_index(drop=True)


# -- FOSMC at beta = 0 is classical SMC --------------------------------------------------------


@pytest.mark.parametrize(
    ("switching", "method"), [("sign", "direct"), ("sign", "partitioned"), ("tanh", "partitioned")]
)
def test_fosmc_at_beta_zero_equals_classical_smc(switching, method):
    """D^0 is the identity, so S and the reaching law of FOSMC(beta=0) are those of SMC.

    The two laws are separate code (the FOSMC one goes through the online Grunwald-Letnikov
    operators), flown here under a 2 -> 3 kg mass mismatch so that every channel is active.
    With the sign law a single round-off difference in S near 0 would flip an input by 2k, so
    agreement to round-off over 1000 steps is a strong check.
    """
    gains = {"lambda": 4.0, "eta": 7.0, "k": 3.0, "switching": switching}
    scenario = make_scenario(
        plant={"mass": 3.0},
        fractional={"method": method},
        controllers=[
            {"type": "fosmc", "name": "fosmc0", "beta": 0.0, **gains},
            {"type": "smc", "name": "smc", **gains},
        ],
    )
    result = simulate(scenario)
    fo, smc = lanes(result, "fosmc0"), lanes(result, "smc")
    numeric = fo.select_dtypes("number").columns
    np.testing.assert_allclose(fo[numeric], smc[numeric], rtol=1e-12, atol=1e-12)
    summary = result.summary.set_index("controller")
    metrics = [c for c in summary.columns if c.startswith(("x_", "y_", "z_", "u"))]
    np.testing.assert_allclose(
        summary.loc["fosmc0", metrics].astype(float),
        summary.loc["smc", metrics].astype(float),
        rtol=1e-12,
        atol=1e-12,
    )
    assert summary.loc["smc", "z_ss_error_abs"] > 0  # the comparison is not of two zeros


def test_fosmc_with_positive_beta_differs_from_smc():
    """The equality above is specific to beta = 0."""
    gains = {"lambda": 4.0, "eta": 7.0, "k": 3.0}
    scenario = make_scenario(
        plant={"mass": 3.0},
        controllers=[
            {"type": "fosmc", "name": "fosmc", "beta": 0.4, **gains},
            {"type": "smc", "name": "smc", **gains},
        ],
    )
    result = simulate(scenario)
    gap = np.abs(lanes(result, "fosmc")["u1"] - lanes(result, "smc")["u1"]).max()
    assert gap > 1e-3


# -- nominal convergence -----------------------------------------------------------------------


def test_nominal_closed_loops_converge_to_the_reference():
    """Plant = design model: every controller tracks a combined x/y/z step to a tight band.

    The step (0.5 m, -0.4 m, +0.5 m over a 1.5 s minimum-jerk move, peak acceleration
    1.3 m/s^2, i.e. tilts ~8 deg well inside the 30 deg clamp) ends at 2 s. The outer loop is
    set critically damped at 2 rad/s (Kp = 4, Kd = 4); with the attitude loop's lag the x/y
    error decays at ~1.5/s (measured), so 3 s later it is inside a 1 % band of the step. The
    z loops are much faster (10 rad/s FBL, lambda = 5 SMC/FOSMC): 0.1 % band.
    """
    outer = {"kp": 4.0, "kd": 4.0}
    trajectory = {
        "type": "hover",
        "position": [0.0, 0.0, 2.0],
        "step": {"time": 0.5, "position": [0.5, -0.4, 2.5], "transition_time": 1.5},
    }
    scenario = make_scenario(
        duration=5.0,
        trajectory=trajectory,
        controllers=[
            {"preset": "fbl_paper", "outer": outer},
            {"preset": "fosmc_paper", "outer": outer},
            {"preset": "smc_classical", "outer": outer},
        ],
    )
    result = simulate(scenario)
    for name in ("fbl", "fosmc", "smc"):
        ts = lanes(result, name)
        final = ts.iloc[-1]
        assert abs(final["z"] - 2.5) < 1e-3 * 0.5, name
        assert abs(final["x"] - 0.5) < 1e-2 * 0.5, name
        assert abs(final["y"] + 0.4) < 1e-2 * 0.4, name
        # Yaw is disturbed only by the roll/pitch manoeuvre through the Euler kinematics
        # (psi_dot = (q sin(phi) + r cos(phi))/cos(theta)), which the sliding modes' near-hover
        # law psi_ddot ~ r_dot neglects: a few mrad at most, decaying (FOSMC most slowly).
        assert np.abs(ts["psi"]).max() < 1e-2, name
        assert abs(final["psi"]) < 1e-4, name
        assert np.abs(ts[["vx", "vy", "vz"]].iloc[-1]).max() < 1e-2, name
    summary = result.summary.set_index("controller")
    assert (summary["z_ss_error_abs"] < 1e-3 * 0.5).all()
    assert not summary["diverged"].any()


# -- FBL under a mass mismatch -----------------------------------------------------------------


@pytest.mark.parametrize(("plant_mass", "kp"), [(4.0, 100.0), (3.0, 100.0), (2.5, 60.0)])
def test_fbl_altitude_error_under_mass_mismatch(plant_mass, kp):
    r"""A PD feedback linearization designed for m_hat settles at e = g (m/m_hat - 1)/Kp.

    With r = m_hat/m the altitude error obeys :math:`\ddot e + r K_d \dot e + r K_p e =
    (1 - r) g` (the drag compensation cancels exactly), whose transient decays like
    :math:`e^{-\sigma t}` with :math:`\sigma = \mathrm{Re}` of its slowest pole. The tolerance
    is that envelope at the start of the steady-state window (10 x for the constant).
    """
    m_hat, g, kd, duration = 2.0, 9.8, 20.0, 3.0
    scenario = make_scenario(
        duration=duration,
        plant={"mass": plant_mass},
        trajectory={"type": "hover", "position": [0.0, 0.0, 7.0]},
        controllers=[{"preset": "fbl_paper", "kp": {"z": kp, "roll": 100.0, "pitch": 100.0,
                                                    "yaw": 100.0}}],
    )  # fmt: skip
    result = simulate(scenario)
    expected = g * (plant_mass / m_hat - 1.0) / kp
    r = m_hat / plant_mass
    poles = np.roots([1.0, r * kd, r * kp])
    sigma = -poles.real.max()
    t_window = 0.9 * duration
    tol = 10.0 * expected * (1.0 + np.abs(poles).max() * t_window) * np.exp(-sigma * t_window)
    assert tol < 1e-2 * expected  # the test resolves the formula, not just its order
    ts = result.timeseries
    window = ts["t"] >= t_window
    error = 7.0 - ts.loc[window, "z"]  # positive: the heavier plant sags
    np.testing.assert_allclose(error, expected, rtol=0, atol=tol)
    assert result.summary["z_ss_error_abs"].iloc[0] == pytest.approx(expected, abs=tol)
    assert result.summary["z_ss_error_pct"].iloc[0] == pytest.approx(
        100 * expected / 7.0, abs=100 * tol / 7.0
    )


def test_fbl_integral_action_removes_the_mass_error():
    """With Ki > 0 the steady-state error of the same mismatch vanishes (the PD formula is
    specific to Ki = 0)."""
    scenario = make_scenario(
        duration=4.0,
        plant={"mass": 3.0},
        trajectory={"type": "hover", "position": [0.0, 0.0, 7.0]},
        controllers=[{"preset": "fbl_paper", "ki": {"z": 200.0, "roll": 0.0, "pitch": 0.0,
                                                    "yaw": 0.0}}],
    )  # fmt: skip
    error = simulate(scenario).summary["z_ss_error_abs"].iloc[0]
    assert error < 0.05 * 9.8 * 0.5 / 100.0
