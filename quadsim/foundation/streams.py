"""Named random streams keyed by an explicit seed: common random numbers across runs.

Every random source of quadsim draws from one stream identified by two things only:

* an explicit integer ``seed`` (a scenario's ``seed`` field, or a sweep's ``seed`` for its
  Monte Carlo draws), and
* a stream *name* (:data:`TURBULENCE`, :data:`SENSORS`, ``"sweep.draws.<parameter>"``, ...).

The stream is ``SeedSequence(entropy=seed, spawn_key=(stream_key(name),))``. Nothing else
enters it: not the rest of the scenario, not the run's position in a batch, not the chunk it
runs in. So two runs that differ only in plant mass or controller gains see the *same* wind
and sensor noise when their seed is the same (common random numbers, CRN), and a difference
between them is the effect of the parameter, not of a different gust. Before this module keyed
streams by the scenario's fingerprint, every parameter change also changed the noise, which
confounds a parameter study with its wind and inflates the variance of every difference.

Different names give statistically independent streams of the same seed (``SeedSequence``
hashes its entropy and spawn key together); different seeds give independent realisations.
See ``docs/random_streams.md``.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence

import numpy as np

__all__ = [
    "MAX_SEED",
    "SENSORS",
    "TURBULENCE",
    "RunNormals",
    "stream_key",
    "stream_seed_sequence",
]

#: Largest seed of a sweep's or a tuning run's draws and of its optimiser: the top of numpy's
#: legacy seed range (``numpy.random.seed`` takes 0 .. 2**32 - 1), which ``cma`` seeds. A
#: ``SeedSequence`` would take more, but one range for every such seed keeps them
#: interchangeable, and a seed past 32 bits is a typo far more often than a choice.
MAX_SEED = 2**32 - 1

#: Stream name of the Dryden turbulence of a run (:mod:`quadsim.plant.wind`).
TURBULENCE = "turbulence"
#: Stream name of the sensor noise of a run (:mod:`quadsim.plant.sensors`).
SENSORS = "sensors"


def stream_key(name: str) -> int:
    """A stable 64-bit integer for a stream name (first 8 bytes of its SHA-256).

    Python's ``hash()`` is salted per process, so it cannot name a stream reproducibly.
    """
    if not name:
        raise ValueError("a random stream needs a non-empty name")
    return int.from_bytes(hashlib.sha256(name.encode("utf-8")).digest()[:8], "big")


def stream_seed_sequence(seed: int, name: str) -> np.random.SeedSequence:
    """The SeedSequence of random stream ``name`` under ``seed``.

    Parameters
    ----------
    seed : int
        Explicit non-negative seed (e.g. ``Scenario.seed``).
    name : str
        Stream name, e.g. :data:`TURBULENCE`.

    Returns
    -------
    numpy.random.SeedSequence
        Depends on ``seed`` and ``name`` only.
    """
    if seed < 0:
        raise ValueError(f"seeds are non-negative integers, got {seed}")
    return np.random.SeedSequence(entropy=int(seed), spawn_key=(stream_key(name),))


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
