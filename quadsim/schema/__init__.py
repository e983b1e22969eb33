"""Scenario schema (pydantic v2): every field with its unit and range, unknown keys rejected.

The names below load on first use (PEP 562): the controller specs live with their laws in
:mod:`quadsim.controllers`, which itself builds on :mod:`quadsim.foundation.fields`, so importing
the building blocks must not import the scenario (and with it every controller) first.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "ControllerSpec": ".controllers",
    "FBLSpec": ".controllers",
    "FOSMCSpec": ".controllers",
    "OuterLoopSpec": ".controllers",
    "SMCSpec": ".controllers",
    "load_scenario": ".loading",
    "scenario_from_dict": ".loading",
    "scenarios_from_dicts": ".loading",
    "Scenario": ".scenario",
    "PlantSpec": ".vehicle",
    "VehicleSpec": ".vehicle",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    globals()[name] = value
    return value
