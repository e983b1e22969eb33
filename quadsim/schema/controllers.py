"""The controller part of the scenario schema.

Each controller's spec is declared with its law in :mod:`quadsim.controllers` (one module per
type); the scenario accepts the discriminated union of every registered spec, built-in or
plugin (:func:`quadsim.controllers.spec_union`).
"""

from __future__ import annotations

from ..controllers import (
    AdaptiveFOSMCSpec,
    FBLSpec,
    FOSMCSpec,
    OuterLoopSpec,
    PIDSpec,
    RobustFOSMCSpec,
    SMCSpec,
    UncertaintyBoundsSpec,
    spec_union,
)

__all__ = [
    "AdaptiveFOSMCSpec",
    "ControllerSpec",
    "FBLSpec",
    "FOSMCSpec",
    "OuterLoopSpec",
    "PIDSpec",
    "RobustFOSMCSpec",
    "SMCSpec",
    "UncertaintyBoundsSpec",
]

#: The union the scenario's ``controllers`` list validates against (rebuilt on registration).
ControllerSpec = spec_union()
