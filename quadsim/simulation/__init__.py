"""Simulating scenarios: the compiled time loop, lane assembly, metrics and result tables.

``quadsim.simulation`` keeps the public names of the library API (:func:`simulate`,
:class:`SimulationResult`, :class:`BatchSimulation`, :func:`summarize`); they load on first use
(PEP 562), so importing :mod:`quadsim.simulation.loop` or :mod:`.provenance` loads no more than
they need.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "BatchSimulation": ".batch",
    "SimulationResult": ".batch",
    "simulate": ".batch",
    "summarize": ".batch",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    globals()[name] = value
    return value
