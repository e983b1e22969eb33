r"""Fixed-step explicit Runge–Kutta integrators for batched states.

The controller runs at a fixed sample time and holds its output (zero-order hold), so the plant
is integrated between samples with a fixed step; adaptive step control would only add cost.
:class:`ExplicitRungeKutta` does the bookkeeping of a Butcher tableau; a method is one tableau.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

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
        # Zero coefficients are skipped: the classical RK4 tableau is mostly zeros and each
        # skipped term saves a full (B, 12) array operation per stage.
        self._stage_terms = [
            [(j, float(self.A[i, j])) for j in range(i) if self.A[i, j] != 0.0] for i in range(n)
        ]
        self._weights = [(i, float(w)) for i, w in enumerate(self.b) if w != 0.0]

    def step(self, fun: Derivative, t: float, y: np.ndarray, h: float) -> np.ndarray:
        """Advance ``y`` from ``t`` to ``t + h``; ``fun(t, y)`` returns dy/dt of y's shape."""
        k: list[np.ndarray] = []
        for i, terms in enumerate(self._stage_terms):
            y_stage = y
            for j, a in terms:
                y_stage = y_stage + (h * a) * k[j]
            k.append(fun(t + float(self.c[i]) * h, y_stage))
        increment = sum((w * k[i] for i, w in self._weights), np.zeros_like(y))
        return y + h * increment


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
