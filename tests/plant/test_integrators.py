"""RK4: tableau order conditions, observed convergence order on the model, and agreement with
an independent adaptive integrator (scipy's DOP853)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from quadsim.plant.integrators import RK4, ExplicitEuler, integrate_fixed_step
from quadsim.plant.model import Exogenous, VehicleParams, state_derivative


def order_conditions(method) -> dict[str, tuple[float, float]]:
    """(value, required) of the Butcher order conditions up to order 4."""
    A, b, c = method.A, method.b, method.c
    return {
        "sum b = 1": (b.sum(), 1.0),
        "b.c = 1/2": (b @ c, 1 / 2),
        "b.c^2 = 1/3": (b @ c**2, 1 / 3),
        "b.Ac = 1/6": (b @ A @ c, 1 / 6),
        "b.c^3 = 1/4": (b @ c**3, 1 / 4),
        "b.(c*Ac) = 1/8": (b @ (c * (A @ c)), 1 / 8),
        "b.Ac^2 = 1/12": (b @ A @ c**2, 1 / 12),
        "b.AAc = 1/24": (b @ A @ A @ c, 1 / 24),
    }


def test_rk4_tableau_satisfies_order_conditions_to_four():
    method = RK4()
    np.testing.assert_allclose(method.A.sum(axis=1), method.c, rtol=0, atol=1e-15)
    for name, (value, required) in order_conditions(method).items():
        assert value == pytest.approx(required, abs=1e-15), name
    assert np.all(np.triu(method.A) == 0)


def test_euler_fails_second_order_condition():
    """The check above can fail: forward Euler meets sum b = 1 but not b.c = 1/2."""
    conditions = order_conditions(ExplicitEuler())
    assert conditions["sum b = 1"][0] == 1.0
    assert conditions["b.c = 1/2"][0] != pytest.approx(0.5)


# An aggressive open-loop manoeuvre on the full model: excess thrust, torques on all three
# axes, drag, wind, a force and torque disturbance and a spinning rotor (gyroscopic term).
PARAMS = VehicleParams.single(
    mass=1.3,
    inertia=(0.02, 0.03, 0.05),
    drag=(0.3, 0.4, 0.5),
    rot_drag=(0.002, 0.003, 0.004),
    rotor_inertia=2e-5,
    gravity=9.81,
)
EXO = Exogenous(
    wind=np.array([[2.0, -1.0, 0.3]]),
    force=np.array([[0.4, 0.2, -0.6]]),
    torque=np.array([[1e-3, -2e-3, 5e-4]]),
    rotor_residual=np.array([80.0]),
)
Y0 = np.array([[0.5, -0.2, 3.0, 1.0, 0.0, -0.5, 0.1, -0.05, 0.2, 0.5, -0.3, 0.8]])


def input_at(t: float) -> np.ndarray:
    """Piecewise-constant input, switching at t = 0.5 s and 1.0 s (multiples of every h used)."""
    u1 = 1.3 * 9.81
    if t < 0.5 - 1e-12:
        return np.array([[1.1 * u1, 4e-3, -2e-3, 1e-3]])
    if t < 1.0 - 1e-12:
        return np.array([[0.9 * u1, -6e-3, 3e-3, 0.0]])
    return np.array([[1.05 * u1, 2e-3, 2e-3, -2e-3]])


def rk4_held(h: float, t_end: float) -> np.ndarray:
    """RK4 with the input sampled at the start of each step and held over it (the simulator's
    zero-order hold)."""
    method = RK4()
    y = Y0.copy()
    for k in range(round(t_end / h)):
        u = input_at(k * h)
        y = method.step(lambda _t, s, u=u: state_derivative(s, u, PARAMS, EXO), k * h, y, h)
    return y[0]


def reference_solution(t_end: float) -> np.ndarray:
    """DOP853 at rtol 1e-12 segment by segment (restarting at each input switch)."""
    y = Y0[0].copy()
    edges = [0.0, 0.5, 1.0, t_end]
    for t0, t1 in zip(edges, edges[1:], strict=False):
        u = input_at(t0)
        sol = solve_ivp(
            lambda _t, s, u=u: state_derivative(s[None, :], u, PARAMS, EXO)[0],
            (t0, t1),
            y,
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
        )
        assert sol.success
        y = sol.y[:, -1]
    return y


T_END = 1.5


@pytest.fixture(scope="module")
def reference() -> np.ndarray:
    return reference_solution(T_END)


def test_rk4_agrees_with_dop853(reference):
    """RK4 at h = 1 ms matches DOP853 within RK4's own error estimate.

    The Richardson estimate |y_h - y_{h/2}| 16/15 of RK4's error at h is computed from RK4
    alone; DOP853 at rtol 1e-12 is far more accurate, so the difference must be within a
    small multiple of that estimate (plus the reference's tolerance).
    """
    y_h, y_half = rk4_held(0.002, T_END), rk4_held(0.001, T_END)
    estimate_half = np.abs(y_h - y_half) / 15.0  # error of the h/2 solution
    scale = np.maximum(np.abs(reference), 1.0)
    err = np.abs(y_half - reference)
    assert np.all(err <= 3.0 * estimate_half + 1e-10 * scale), (err, estimate_half)
    assert np.max(err / scale) < 1e-9
    assert np.ptp([Y0[0], reference], axis=0).max() > 0.5  # the manoeuvre moved the state


@pytest.mark.parametrize(("method", "order"), [(RK4(), 4), (ExplicitEuler(), 1)])
def test_observed_convergence_order(method, order, reference):
    """log(error) against log(h) has slope equal to the method's order; halving h divides the
    RK4 error by ~16."""
    steps = (0.05, 0.025, 0.0125, 0.00625) if order == 4 else (0.01, 0.005, 0.0025, 0.00125)
    errors = []
    for h in steps:
        n = round(T_END / h)
        y = Y0.copy()
        for k in range(n):
            u = input_at(k * h)
            y = method.step(lambda _t, s, u=u: state_derivative(s, u, PARAMS, EXO), k * h, y, h)
        errors.append(np.linalg.norm(y[0] - reference))
    errors = np.asarray(errors)
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    print(f"order {order}: slope {slope:.3f}, errors {errors}, ratios {errors[:-1] / errors[1:]}")
    assert slope == pytest.approx(order, abs=0.15), (slope, errors)
    ratios = errors[:-1] / errors[1:]
    assert np.all(np.abs(ratios / 2**order - 1) < 0.15), ratios


def test_integrate_fixed_step_returns_the_trajectory():
    """Linear test equation y' = -y: the trajectory is y0 R(h)^n with RK4's stability
    polynomial R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24."""
    h, n = 0.1, 20
    traj = integrate_fixed_step(RK4(), lambda _t, y: -y, 0.0, np.array([[2.0, -1.0]]), h, n)
    z = -h
    growth = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
    expected = np.array([2.0, -1.0]) * growth ** np.arange(n + 1)[:, None]
    np.testing.assert_allclose(traj[:, 0], expected, rtol=1e-13)
