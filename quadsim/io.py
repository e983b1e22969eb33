"""Public import path of result writing and provenance (:func:`write_run`, :func:`provenance`).

The code is in :mod:`quadsim.foundation.storage` (safe writes), :mod:`quadsim.simulation.provenance`
and :mod:`quadsim.results.folders`.
"""

from .foundation.storage import atomic_write, publish_folder, write_columns, write_json
from .results.folders import write_run
from .simulation.provenance import provenance, source_commit

__all__ = [
    "atomic_write",
    "provenance",
    "publish_folder",
    "source_commit",
    "write_columns",
    "write_json",
    "write_run",
]
