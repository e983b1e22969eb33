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
One stream per *run*, from :func:`quadsim.foundation.streams.run_seed_sequence` with the tag
:data:`STREAM_SENSORS`: keyed by the scenario seed and the run's fingerprint, so the same
scenario gets the same noise in any batch and at any position in it. Every controller of a run
sees the same noise sequence (common random numbers), so controllers are compared on equal
terms. The twelve normals of a sample are always drawn, even for components with zero
standard deviation, so changing one group's level does not reshuffle another's draws (the
fingerprint, and with it the stream, changes anyway when the sensor spec changes).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from quadsim.foundation.streams import RunNormals

__all__ = ["STATE_GROUPS", "SensorModel"]

#: Measurement groups and their columns of the 12-state, with units.
STATE_GROUPS: dict[str, slice] = {
    "position": slice(0, 3),  # m
    "velocity": slice(3, 6),  # m/s
    "attitude": slice(6, 9),  # rad
    "rates": slice(9, 12),  # rad/s
}


class SensorModel:
    r"""Measurements of L lanes belonging to R runs (noise is drawn per run).

    Parameters
    ----------
    noise_std : array_like, shape (L, 12)
        Standard deviation of each state component's noise [m, m/s, rad, rad/s], >= 0.
    bias : array_like, shape (L, 12)
        Constant bias of each component [same units].
    delay_samples : array_like of int, shape (L,)
        Delay n >= 0 in control samples.
    run_of_lane : array_like of int, shape (L,)
        Index (into ``seeds``) of the run each lane belongs to.
    seeds : sequence of numpy.random.SeedSequence, length R
        One stream per run.
    chunk : int
        Samples of normals drawn per run at a time; the draws do not depend on it.
    """

    def __init__(
        self,
        noise_std: np.ndarray,
        bias: np.ndarray,
        delay_samples: np.ndarray,
        run_of_lane: np.ndarray,
        seeds: Sequence[np.random.SeedSequence],
        chunk: int = 1024,
    ):
        self.noise_std = np.asarray(noise_std, dtype=float)
        self.bias = np.asarray(bias, dtype=float)
        self.delay = np.asarray(delay_samples, dtype=np.int64)
        self.run_of_lane = np.asarray(run_of_lane, dtype=np.int64)
        n_lanes = self.run_of_lane.shape[0]
        if self.noise_std.shape != (n_lanes, 12) or self.bias.shape != (n_lanes, 12):
            raise ValueError("noise_std and bias must have shape (L, 12)")
        if self.delay.shape != (n_lanes,) or np.any(self.delay < 0):
            raise ValueError("delay_samples needs one non-negative entry per lane")
        if np.any(self.noise_std < 0):
            raise ValueError("noise_std must be non-negative")
        self._normals = RunNormals(seeds, 12, chunk)
        # Ring buffer of the last n_max + 1 noisy samples: slot j % size holds sample j.
        self._size = int(self.delay.max(initial=0)) + 1
        self._history = np.zeros((self._size, n_lanes, 12))
        self._k = 0
        self._lanes = np.arange(n_lanes)

    def measure(self, state: np.ndarray) -> np.ndarray:
        """The measurement (L, 12) the controllers see at this sample; call once per sample.

        Parameters
        ----------
        state : ndarray, shape (L, 12)
            True state of the current sample :math:`x_k`.
        """
        k = self._k
        sampled = state + self.bias + self.noise_std * self._normals.next()[self.run_of_lane]
        self._history[k % self._size] = sampled
        source = np.maximum(k - self.delay, 0)
        self._k += 1
        return self._history[source % self._size, self._lanes]
