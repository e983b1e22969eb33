r"""Sensor model: bias, white Gaussian noise and a whole-sample delay on the measured state.

The controllers of a run with sensors see, at control sample :math:`k`,

.. math:: \tilde x_k = x_{\max(k - n, 0)} + b + \sigma \odot \varepsilon_{\max(k - n, 0)},
          \qquad \varepsilon_j \sim N(0, I_{12}) \text{ i.i.d.},

where :math:`x` is the true 12-state, :math:`b` the constant bias, :math:`\sigma` the noise
standard deviations and :math:`n = \text{delay}/\Delta t` a whole number of samples. The noise
belongs to the instant the state was *sampled*, so a delayed measurement is exactly the
undelayed one shifted by :math:`n` samples; until :math:`n` samples exist, the first one is
held (the sensor has delivered nothing newer). Between control samples the measurement is held
(zero-order hold), like every input of the loop. The noise is white at the control rate: its
standard deviation per sample is :math:`\sigma`, whatever dt.

Random streams
--------------
One stream per *run*, :func:`sensor_seed_sequence`: keyed by the scenario's ``seed`` and the
stream name ``"sensors"`` alone (:func:`quadsim.foundation.streams.stream_seed_sequence`), so runs
with the same seed get the same noise in any batch, at any position in it, and whatever their mass,
gains or sensor levels (common random numbers, ``docs/random_streams.md``). Every controller of
a run sees the same noise sequence. The twelve normals of a sample are always drawn, even for
components with zero standard deviation, so changing one group's level does not reshuffle
another's draws.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..foundation.jit import jit
from ..foundation.streams import SENSORS, RunNormals, stream_seed_sequence

__all__ = [
    "STATE_GROUPS",
    "SensorNoise",
    "sensor_measure",
    "sensor_seed_sequence",
]

#: Measurement groups and their columns of the 12-state, with units.
STATE_GROUPS: dict[str, slice] = {
    "position": slice(0, 3),  # m
    "velocity": slice(3, 6),  # m/s
    "attitude": slice(6, 9),  # rad
    "rates": slice(9, 12),  # rad/s
}


def sensor_seed_sequence(scenario) -> np.random.SeedSequence:
    """The sensor-noise stream of one run (a :class:`quadsim.schema.Scenario`).

    Keyed by the scenario's ``seed`` and the stream name ``"sensors"`` only
    (:func:`quadsim.foundation.streams.stream_seed_sequence`), never by the scenario's fingerprint:
    runs with the same seed get the same noise sequence whatever their mass, gains or sensor levels
    (common random numbers; see ``docs/random_streams.md``).
    """
    return stream_seed_sequence(scenario.seed, SENSORS)


@jit(inline="always")
def sensor_measure(y, k, bias, noise_std, normals, delay, ring, out):
    r"""The measurement of one lane at control sample ``k`` (into ``out``).

    Parameters
    ----------
    y : ndarray, shape (12,)
        True state :math:`x_k`.
    k : int
        Sample index; called once per sample, in order.
    bias, noise_std : ndarray, shape (12,)
        Constant bias and noise standard deviation [m, m/s, rad, rad/s].
    normals : ndarray, shape (12,)
        This sample's standard normals of the lane's run, :math:`\varepsilon_k`.
    delay : int
        Delay n >= 0 in samples.
    ring : ndarray, shape (S, 12)
        The lane's last S >= n + 1 noisy samples, slot ``j % S`` holding sample j.
    out : ndarray, shape (12,)
        Written with :math:`x_{\max(k-n, 0)} + b + \sigma \odot \varepsilon_{\max(k-n, 0)}`.
    """
    size = ring.shape[0]
    slot = k % size
    for i in range(12):
        ring[slot, i] = (y[i] + bias[i]) + noise_std[i] * normals[i]
    source = k - delay
    if source < 0:
        source = 0
    for i in range(12):
        out[i] = ring[source % size, i]


class SensorNoise:
    """Standard normals of the sensor noise, 12 per sample and run, a block of samples at a time.

    Parameters
    ----------
    seeds : sequence of numpy.random.SeedSequence, length R
        One stream per run (:func:`sensor_seed_sequence`).
    """

    def __init__(self, seeds: Sequence[np.random.SeedSequence]):
        self._normals = RunNormals(seeds, 12)

    def block(self, n_samples: int) -> np.ndarray:
        """The normals of the next ``n_samples`` samples, shape (n_samples, R, 12)."""
        return np.ascontiguousarray(np.stack([self._normals.next() for _ in range(n_samples)]))
