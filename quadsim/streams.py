"""Seeded random streams: one per run and random source, independent of batch composition."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def run_seed_sequence(seed: int, fingerprint: str, stream: int) -> np.random.SeedSequence:
    """The SeedSequence of one random source (``stream``) of one run.

    Keyed by the scenario seed and the run's fingerprint (a hex digest of its resolved
    scenario), never by the run's position in a batch.
    """
    return np.random.SeedSequence(entropy=seed, spawn_key=(int(fingerprint, 16), stream))


class RunNormals:
    """Standard normals for R runs, ``width`` per sample, each run drawn from its own stream.

    Draws are made in blocks of ``chunk`` samples per run (one generator call per run and
    block instead of one per sample); the values and their order within each run's stream are
    the same as drawing sample by sample.
    """

    def __init__(self, seeds: Sequence[np.random.SeedSequence], width: int, chunk: int = 4096):
        self._rngs = [np.random.default_rng(s) for s in seeds]
        self._chunk = chunk
        self._buffer = np.empty((len(self._rngs), chunk, width))
        self._used = chunk

    def next(self) -> np.ndarray:
        """The normals of the next sample, shape (R, width)."""
        if self._used == self._chunk:
            for r, rng in enumerate(self._rngs):
                self._buffer[r] = rng.standard_normal((self._chunk, self._buffer.shape[2]))
            self._used = 0
        out = self._buffer[:, self._used]
        self._used += 1
        return out
