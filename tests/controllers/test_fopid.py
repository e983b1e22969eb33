"""FOPID: at lambda = mu = 1 it is the PID; on a double integrator it matches an independent
closed-loop recursion (exact GL convolution, and a state-space Oustaloup filter of scipy's)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from quadsim import simulate
from quadsim.fractional import gl_weights, oustaloup_zpk
from quadsim.schema import scenario_from_dict
from quadsim.simulation.batch import BatchSimulation

GAINS = {"kp": 60.0, "kd": 14.0, "ki": {"z": 300.0, "roll": 5.0, "pitch": 5.0, "yaw": 5.0}}


def scenario(controllers, method="partitioned", options=None, **extra):
    data = {
        "name": "fopid",
        "duration": 2.0,
        "dt": 0.001,
        "vehicle": "paper_2kg",
        "plant": {"mass": 3.0},
        "trajectory": {
            "type": "hover",
            "position": [0, 0, 1],
            "step": {"time": 0.1, "position": [0.3, -0.2, 1.5], "transition_time": 0.5},
        },
        "controllers": controllers,
        "fractional": {"method": method, "options": options or {}},
        "output": {"decimation": 1},
        **extra,
    }
    return scenario_from_dict(data)


METHODS = [
    ("partitioned", {}),
    ("direct", {}),
    ("soe", {}),
    ("oustaloup", {"w_b": 1e-3, "w_h": 1e3, "n": 4}),
    ("refined_oustaloup", {"w_b": 1e-2, "w_h": 1e2, "n": 3}),
]


@pytest.mark.parametrize("limit", [40.0, 0.3], ids=["free", "clamped"])
@pytest.mark.parametrize(("method", "options"), METHODS, ids=[m for m, _ in METHODS])
def test_lambda_mu_one_is_the_pid(method, options, limit):
    """GL of order -1 is the rectangle sum dt sum_{j<=n} x_j and of order 0 the identity, and
    the band-limited methods realise integer orders as those same sums. The FOPID uses its
    integral one sample late, dt sum_{j<n} e_j, which is the PID's forward-Euler integral, and
    gates it with the PID's conditional-integration rule; so the two laws are the same
    arithmetic except that the integral is summed by the operator instead of a running sum.
    Difference allowed: 1e-12 of each signal's scale (round-off of two summation orders over
    2000 samples, measured <= 5e-15), with the clamp active (limit 0.3 m/s^2) and not.
    """
    pid = {"type": "pid", "name": "pid", **GAINS, "integral_limit": limit}
    fopid = {"type": "fopid", "name": "fopid", **GAINS, "integral_limit": limit}
    fopid.update(i_order=1.0, d_order=1.0)
    result = simulate(scenario([pid, fopid], method, options))
    series = result.timeseries.set_index(["controller", "t"]).sort_index()
    a, b = series.loc["pid"], series.loc["fopid"]
    numeric = [c for c in a.columns if a[c].dtype.kind == "f"]
    scale = np.maximum(np.abs(a[numeric]).max(), 1e-12)
    assert ((a[numeric] - b[numeric]).abs().max() / scale).max() < 1e-12
    if limit < 1:
        # the clamp mattered: the same PID without it flies differently
        free = simulate(scenario([{**pid, "integral_limit": 40.0}], method, options))
        z_free = free.timeseries["z"].to_numpy()
        assert np.abs(z_free - a["z"].to_numpy()).max() > 1e-3


def run_double_integrator(method, options, lam, mu, limit, duration=3.0):
    """The altitude loop of a level vehicle whose plant equals its design model without drag:
    z'' = u1 / m - g = v_z, a double integrator with v_z held over each step (RK4 is exact for
    it). Returns t and z from the simulator."""
    gains = {"kp": 40.0, "kd": 9.0, "ki": 30.0, "integral_limit": limit}
    data = {
        "name": "double_integrator",
        "duration": duration,
        "dt": 0.001,
        "vehicle": "paper_2kg",
        "plant": {"drag": 0.0},
        "trajectory": {"type": "hover", "position": [0, 0, 1]},
        "initial": {"position": [0, 0, 0.4], "velocity": [0, 0, 0.3]},
        "controllers": [{"type": "fopid", "name": "fopid", **gains, "i_order": lam, "d_order": mu}],
        "fractional": {"method": method, "options": options},
        "output": {"timeseries": False},
    }
    sim = BatchSimulation([scenario_from_dict(data)])
    records = sim.run()
    return sim.t, records["states"][:, 0, 2], gains


def gl_operator(order, dt):
    """The GL sum by its definition: dt^-a sum_j w_j x_{n-j}, over the whole history."""
    weights = gl_weights(order, 20_000)
    history = []

    def step(x):
        history.append(x)
        n = len(history)
        return dt**-order * np.dot(weights[:n], history[::-1])

    return step


def ss_operator(order, dt, w_b, w_h, n):
    """Oustaloup's filter by another route: scipy's controllable canonical realisation of the
    zpk (zpk2ss) and its ZOH (cont2discrete), stepped as a dense state space."""
    a, b, c, d, _ = scipy.signal.cont2discrete(
        scipy.signal.zpk2ss(*oustaloup_zpk(order, n, w_b, w_h)), dt, method="zoh"
    )
    state = np.zeros(a.shape[0])

    def step(x):
        nonlocal state
        y = float(c[0] @ state + d[0, 0] * x)
        state = a @ state + b[:, 0] * x
        return y

    return step


def reference(make_operator, lam, mu, gains, t, z0, w0, r=1.0):
    """The closed loop as its own recursion: e = r - z, e_dot = -z_dot (constant reference),
    v = kp e + kd D^(mu-1) e_dot + clip(ki I_{n-1}), then the exact update of the double
    integrator for v held over the step."""
    dt = t[1] - t[0]
    integral_op, derivative_op = make_operator(-lam), make_operator(mu - 1.0)
    z, w, previous = z0, w0, 0.0
    out = np.empty_like(t)
    kp, kd, ki, limit = (gains[k] for k in ("kp", "kd", "ki", "integral_limit"))
    for k in range(len(t)):
        out[k] = z
        e, e_dot = r - z, -w
        held = abs(ki * previous) >= limit and np.sign(e) == np.sign(previous)
        v = kp * e + kd * derivative_op(e_dot) + np.clip(ki * previous, -limit, limit)
        previous = integral_op(0.0 if held else e)
        z, w = z + w * dt + 0.5 * v * dt * dt, w + v * dt
    return out


@pytest.mark.parametrize(
    ("lam", "mu", "limit"), [(0.5, 0.7, 100.0), (0.8, 0.4, 100.0), (0.9, 0.9, 0.5)]
)
def test_double_integrator_closed_loop_matches_exact_gl_recursion(lam, mu, limit):
    """Simulator (compiled loop, partitioned GL, RK4 plant, cascade) against a plain numpy
    recursion with the GL sums written out; agreement 1e-12 of the initial error (round-off of
    two evaluations over 3000 samples, measured <= 3e-15), clamp active in the last case."""
    t, z, gains = run_double_integrator("partitioned", {}, lam, mu, limit)
    expected = reference(lambda a: gl_operator(a, 1e-3), lam, mu, gains, t, 0.4, 0.3)
    np.testing.assert_allclose(z, expected, rtol=0, atol=1e-12 * 0.6)
    assert abs(z[-1] - 1.0) < 0.15  # and the loop does its job (from 0.6 off)


def test_double_integrator_closed_loop_with_oustaloup_matches_scipy_state_space():
    """The same with the oustaloup method against scipy's own realisation of the filter
    (polynomial canonical form, dense ZOH): agreement 1e-11 of the initial error, allowing for
    the conditioning of the canonical form at N = 4 on six decades (measured 4e-15)."""
    options = {"w_b": 1e-3, "w_h": 1e3, "n": 4}
    t, z, gains = run_double_integrator("oustaloup", options, 0.6, 0.8, 100.0)
    expected = reference(
        lambda a: ss_operator(a, 1e-3, options["w_b"], options["w_h"], options["n"]),
        0.6, 0.8, gains, t, 0.4, 0.3,
    )  # fmt: skip
    np.testing.assert_allclose(z, expected, rtol=0, atol=1e-11 * 0.6)


def test_fopid_orders_are_validated():
    bad = {"type": "fopid", **GAINS, "i_order": 0.0, "d_order": 0.5}
    with pytest.raises(Exception, match="i_order"):
        scenario([bad])
    with pytest.raises(Exception, match="d_order"):
        scenario([{**bad, "i_order": 0.5, "d_order": 1.2}])
