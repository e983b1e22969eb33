r"""An independent numpy implementation of the super-twisting law, for the oracle loop.

Written from the equations of the module docstring of :mod:`quadsim_stsmc.controller`, not
from its code: vectorised over lanes, on top of the numpy cascade of quadsim's test oracle
(``tests/oracle/cascade.py``), with its own design-model inversion. Per channel, with
:math:`S = \dot e + \lambda e`,

.. math::

    v = -k_1 |S|^{1/2} \operatorname{sgn} S + z, \qquad
    a = \ddot x_d + \lambda \dot e - v, \qquad z \leftarrow z - \Delta t\, k_2 \operatorname{sgn} S,

and the thrust and torques invert the design model at the commanded accelerations a.
"""

from __future__ import annotations

import numpy as np
from oracle.cascade import CascadedController, rotational_drift

from quadsim.model import VZ

CHANNELS = ("z", "phi", "theta", "psi")


class SuperTwistingOracle(CascadedController):
    """Super-twisting SMC for a batch of lanes; the integral terms z are an (L, 4) array."""

    kind = "stsmc"

    def __init__(self, specs, design, dt, n_steps, **options):
        super().__init__(specs, design, dt, n_steps, **options)
        self.lam = self.per_channel(specs, "lam")
        self.k1 = self.per_channel(specs, "k1")
        self.k2 = self.per_channel(specs, "k2")
        self.integral = np.zeros((self.n_lanes, 4))

    def reset(self, state):
        super().reset(state)
        self.integral[...] = 0.0

    def channel_inputs(self, error, error_rate, desired_acc, state, attitude_rates, cos_tilt):
        surface = error_rate + self.lam * error
        direction = np.sign(surface)
        used = self.integral.copy()
        v = -self.k1 * np.sqrt(np.abs(surface)) * direction + used
        acc = desired_acc + self.lam * error_rate - v
        self.integral = used - self.dt * self.k2 * direction
        design = self.design
        out = np.empty((self.n_lanes, 4))
        out[:, 0] = (
            design.mass * (acc[:, 0] + design.gravity) + design.drag[:, 2] * state[:, VZ]
        ) / cos_tilt
        out[:, 1:] = design.inertia * (acc[:, 1:] - rotational_drift(state, design))
        self._surface, self._used = surface, used
        return out

    def compute(self, state, ref):
        inputs = super().compute(state, ref)
        for i, channel in enumerate(CHANNELS):
            self.diagnostics[f"s_{channel}"] = self._surface[:, i].copy()
            self.diagnostics[f"integral_{channel}"] = self._used[:, i].copy()
        return inputs
