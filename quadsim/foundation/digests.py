"""Fingerprints: the one short digest of JSON-like data that names folders and guards resumes.

A scenario's fingerprint (:meth:`quadsim.schema.Scenario.fingerprint`), a sweep's and a tuning
run's folder names and fingerprints are all :func:`digest` of plain data: the SHA-256 of its
canonical JSON text (keys sorted, no spaces), cut to :data:`DIGEST_LENGTH` hexadecimal digits.
One function, so two places can never hash the same data two ways.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

__all__ = ["DIGEST_LENGTH", "canonical_json", "digest"]

#: Hexadecimal digits of a fingerprint: 40 bits, so a clash among a million folders has a
#: probability of about 5e-7 (n^2 / 2^41).
DIGEST_LENGTH = 10


def canonical_json(data: Any) -> str:
    """The canonical JSON text of ``data``: keys sorted, no spaces, other objects as ``str``."""
    return json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)


def digest(data: Any, length: int = DIGEST_LENGTH) -> str:
    """The first ``length`` hexadecimal digits of the SHA-256 of :func:`canonical_json`.

    Parameters
    ----------
    data : JSON-like
        Mappings, lists, strings, numbers, booleans and None (anything else is hashed as its
        ``str``).
    length : int
        Digits kept (at most 64).

    Returns
    -------
    str
    """
    return hashlib.sha256(canonical_json(data).encode()).hexdigest()[:length]
