r"""An independent numpy implementation of the super-twisting law, the reference of its tests.

Written from the equations of the module docstring of :mod:`quadsim_stsmc.controller`, not
from its code: vectorised over lanes, with its own design-model inversion. Per channel, with
:math:`S = \dot e + \lambda e`,

.. math::

    v = -k_1 |S|^{1/2} \operatorname{sgn} S + z, \qquad
    a = \ddot x_d + \lambda \dot e - v, \qquad z \leftarrow z - \Delta t\, k_2 \operatorname{sgn} S,

and the thrust and torques invert the design model at the commanded accelerations a:
:math:`u_1 = (\hat m (a_z + g) + \hat K_{t,z} \dot z) / (c\phi\, c\theta)` and
:math:`u_\phi = \hat I_x (a_\phi - \hat f_\phi(\omega))`, with the drift
:math:`\hat f_\phi = ((\hat I_y - \hat I_z) q r - \hat K_{r,x} p) / \hat I_x` and its cyclic
counterparts. :func:`quadsim.testing.compare_law` feeds it the samples the compiled law sees.
"""

from __future__ import annotations

import numpy as np

from quadsim.testing import LawInputs

VZ, P, Q, R = 5, 9, 10, 11  # offsets in the 12-state (quadsim.plant.model order)


def per_channel(specs: list, field: str) -> np.ndarray:
    """A per-channel gain of every lane as an (L, 4) array, channels z, roll, pitch, yaw."""
    return np.array([getattr(s, field).as_tuple() for s in specs], dtype=float)


class SuperTwistingReference:
    """Super-twisting SMC for a batch of lanes; the integral terms z are an (L, 4) array."""

    def __init__(self, specs: list, design, dt: float):
        self.lam = per_channel(specs, "lam")
        self.k1 = per_channel(specs, "k1")
        self.k2 = per_channel(specs, "k2")
        self.design = design
        self.integral = np.zeros((len(specs), 4))

    def step(self, x: LawInputs) -> tuple[np.ndarray, np.ndarray]:
        surface = x.error_rate + self.lam * x.error
        direction = np.sign(surface)
        used = self.integral.copy()
        v = -self.k1 * np.sqrt(np.abs(surface)) * direction + used
        acc = x.desired_acc + self.lam * x.error_rate - v
        self.integral = used - x.dt * self.k2 * direction
        d, state = self.design, x.state
        p, q, r = state[:, P], state[:, Q], state[:, R]
        ix, iy, iz = d.inertia[:, 0], d.inertia[:, 1], d.inertia[:, 2]
        drift = np.column_stack([
            ((iy - iz) * q * r - d.rot_drag[:, 0] * p) / ix,
            ((iz - ix) * p * r - d.rot_drag[:, 1] * q) / iy,
            ((ix - iy) * p * q - d.rot_drag[:, 2] * r) / iz,
        ])  # fmt: skip
        u = np.empty((len(surface), 4))
        u[:, 0] = (d.mass * (acc[:, 0] + d.gravity) + d.drag[:, 2] * state[:, VZ]) / x.cos_tilt
        u[:, 1:] = d.inertia * (acc[:, 1:] - drift)
        return u, np.concatenate([surface, used], axis=1)
