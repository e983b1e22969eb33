r"""Fixed-step explicit Runge–Kutta integrators for batched states.

The controller runs at a fixed sample time and holds its output (zero-order hold), so the plant
is integrated between samples with a fixed step; adaptive step control would only add cost.
:class:`ExplicitRungeKutta` does the bookkeeping of a Butcher tableau; a method is one tableau.
The stage arithmetic is written once, as compiled scalar loops (:func:`stage_state`,
:func:`combine`): the closed-loop simulation steps the plant with them, and
:meth:`ExplicitRungeKutta.step` applies them to any Python right-hand side.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..foundation.jit import jit

Derivative = Callable[[float, np.ndarray], np.ndarray]


class ExplicitRungeKutta:
    r"""Explicit Runge–Kutta method given by its Butcher tableau.

    .. math::

        k_i = f\big(t + c_i h,\; y + h \textstyle\sum_{j<i} a_{ij} k_j\big), \qquad
        y_{n+1} = y_n + h \textstyle\sum_i b_i k_i

    Attributes
    ----------
    order : int
        Classical order of accuracy (global error :math:`O(h^{order})`).
    A, b, c : ndarray
        The tableau (strictly lower-triangular ``A``).
    """

    order: int
    A: np.ndarray
    b: np.ndarray
    c: np.ndarray

    def __init__(self) -> None:
        n = len(self.b)
        if self.A.shape != (n, n) or np.any(np.triu(self.A) != 0):
            raise ValueError("A must be strictly lower triangular with the size of b")

    def step(self, fun: Derivative, t: float, y: np.ndarray, h: float) -> np.ndarray:
        """Advance ``y`` from ``t`` to ``t + h``; ``fun(t, y)`` returns dy/dt of y's shape.

        The arithmetic is that of the compiled loop (:func:`stage_state`, :func:`combine`).
        """
        flat = np.ascontiguousarray(y, dtype=float).reshape(-1)
        k = np.empty((len(self.b), flat.size))
        y_stage = np.empty_like(flat)
        for i in range(len(self.b)):
            stage_state(flat, k, i, h, self.A, y_stage)
            k[i] = np.reshape(fun(t + float(self.c[i]) * h, y_stage.reshape(y.shape)), -1)
        out = np.empty_like(flat)
        combine(flat, k, h, self.b, out)
        return out.reshape(y.shape)


@jit(inline="always")
def stage_state(y, k, stage, h, a, out):
    """The state of one stage, ``out = y + sum_{j < stage} (h a[stage, j]) k[j]``.

    Zero coefficients are skipped (the classical RK4 tableau is mostly zeros); the terms are
    added in order of j, so any caller gets the same rounding.
    """
    for i in range(y.shape[0]):
        out[i] = y[i]
    for j in range(stage):
        coefficient = a[stage, j]
        if coefficient != 0.0:
            scaled = h * coefficient
            for i in range(y.shape[0]):
                out[i] = out[i] + scaled * k[j, i]


@jit(inline="always")
def combine(y, k, h, b, out):
    """The step's result, ``out = y + h sum_i b_i k[i]`` (zero weights skipped, in order)."""
    for i in range(y.shape[0]):
        increment = 0.0
        for j in range(b.shape[0]):
            if b[j] != 0.0:
                increment += b[j] * k[j, i]
        out[i] = y[i] + h * increment


class RK4(ExplicitRungeKutta):
    """The classical fourth-order Runge–Kutta method."""

    order = 4
    A = np.array(
        [[0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
    )
    b = np.array([1.0, 2.0, 2.0, 1.0]) / 6.0
    c = np.array([0.0, 0.5, 0.5, 1.0])


class ExplicitEuler(ExplicitRungeKutta):
    """Forward Euler, first order; for convergence-order comparisons only."""

    order = 1
    A = np.zeros((1, 1))
    b = np.array([1.0])
    c = np.array([0.0])


INTEGRATORS: dict[str, type[ExplicitRungeKutta]] = {"rk4": RK4, "euler": ExplicitEuler}


def integrate_fixed_step(
    method: ExplicitRungeKutta, fun: Derivative, t0: float, y0: np.ndarray, h: float, n_steps: int
) -> np.ndarray:
    """Integrate ``n_steps`` fixed steps; the trajectory has shape ``(n_steps + 1,) + y0.shape``."""
    out = np.empty((n_steps + 1,) + y0.shape)
    out[0] = y0
    y = y0
    for n in range(n_steps):
        y = method.step(fun, t0 + n * h, y, h)
        out[n + 1] = y
    return out
