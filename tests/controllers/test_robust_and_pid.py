r"""Robust and adaptive FOSMC and the PID baseline in closed loop (short hovers, dt = 2 ms).

One batched simulation flies every controller on plants of 1.5-5 kg around a 2 kg design,
starting 0.2 m below a 2 m hover. The steady-state error is the mean |e_z| over the final 10 %
(0.6 s) of the run.
"""

from __future__ import annotations

import numpy as np
import pytest
from support import make_scenario

from quadsim.simulation.batch import simulate

MASSES = (1.5, 2.0, 3.0, 4.0, 5.0)
M_MIN, M_MAX, ETA0 = 1.5, 5.0, 0.5
ROBUST = {
    "type": "robust_fosmc",
    "name": "robust",
    "beta": 0.5,
    "lambda": 5.0,
    "eta": 10.0,
    "eta0": ETA0,
    "bounds": {"mass": [M_MIN, M_MAX], "inertia_scale": [0.8, 1.25], "force": 1.0},
}
ADAPTIVE = {
    "type": "adaptive_fosmc",
    "name": "adaptive",
    "beta": 0.5,
    "lambda": 5.0,
    "eta": 10.0,
    "k": 1.0,
    "gamma": 50.0,
    "dead_zone": 0.005,
    "k_max": 20.0,
}
PID = {
    "type": "pid",
    "name": "pid",
    "kp": 100.0,
    "kd": 20.0,
    "ki": {"z": 200.0, "roll": 0.0, "pitch": 0.0, "yaw": 0.0},
    "integral_limit": 40.0,
}


@pytest.fixture(scope="module")
def sweep():
    runs = [
        make_scenario(
            name=f"mass_{m}",
            duration=6.0,
            plant={"mass": m},
            controllers=[ROBUST, ADAPTIVE, PID, "fosmc_paper"],
            trajectory={"type": "hover", "position": [0.0, 0.0, 2.0]},
            initial={"position": [0.0, 0.0, 1.8]},
            output={"decimation": 1, "signals": ["state", "diagnostics"]},
        )
        for m in MASSES
    ]
    return simulate(runs)


def _rows(result, controller):
    s = result.summary
    return s[s.controller == controller].sort_values("plant_mass")


def test_robust_fosmc_altitude_error_below_0p2_percent_over_the_declared_mass_range(sweep):
    rows = _rows(sweep, "robust")
    np.testing.assert_allclose(rows.plant_mass, MASSES)
    assert not rows.diverged.any()
    assert np.all(rows.z_ss_error_pct < 0.2), rows[["plant_mass", "z_ss_error_pct"]]
    # The paper's FOSMC with its fixed k = 1 does not manage that at the range's heavy end in
    # the same time: the robust gain is what makes the difference.
    plain = _rows(sweep, "fosmc")
    assert plain.z_ss_error_pct.iloc[-1] > 0.2


def test_robust_gain_is_never_below_the_slotine_li_bound(sweep):
    ts = sweep.timeseries
    robust = ts[ts.controller == "robust"]
    zeta = np.sqrt(M_MAX / M_MIN)
    m_hat = np.sqrt(M_MIN * M_MAX)
    kt = 0.01  # paper_2kg drag, no declared drag range: only the 1/m spread remains
    drag_spread = max(abs(kt / M_MIN - kt / m_hat), abs(kt / M_MAX - kt / m_hat))
    f_bar = 1.0 / M_MIN + drag_spread * np.abs(robust.vz.to_numpy())
    bound = zeta * (f_bar + ETA0) + (zeta - 1) * np.abs(robust.ueq_z.to_numpy())
    assert np.all(robust.k_z.to_numpy() >= bound * (1 - 1e-12))
    # Near hover u_eq ~ g, so k_z is at least about (zeta - 1) g + zeta eta0.
    assert robust.k_z.min() > (zeta - 1) * 9.0 + zeta * ETA0


def test_adaptive_gain_grows_from_k0_and_stays_bounded(sweep):
    ts = sweep.timeseries
    adaptive = ts[ts.controller == "adaptive"]
    for _, run in adaptive.groupby("run_id"):
        k = run.k_z.to_numpy()
        assert k[0] >= 1.0 and np.all(np.diff(k) >= 0) and k.max() <= 20.0
        assert k[-1] > 1.0  # the 0.2 m initial error made it adapt
    rows = _rows(sweep, "adaptive")
    plain = _rows(sweep, "fosmc")
    heavy = rows.plant_mass == M_MAX
    assert rows.z_ss_error_pct[heavy].iloc[0] < plain.z_ss_error_pct.iloc[-1]


def test_pid_integral_action_removes_the_mass_mismatch_offset(sweep):
    rows = _rows(sweep, "pid")
    assert not rows.diverged.any()
    # Without the integrator the PD part would settle at g (m / m_hat - 1) / kp, e.g. 0.147 m
    # (7.4 %) at 5 kg; the clamped integral (40 m/s^2 > the largest needed, 14.7) removes it.
    assert np.all(rows.z_ss_error_pct < 0.5), rows[["plant_mass", "z_ss_error_pct"]]
