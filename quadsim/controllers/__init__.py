"""Control laws, each declared once (:class:`Controller`) and found through the registry.

``controller_types()`` maps a scenario's ``type`` to its declaration: the built-ins below and
every plugin of the entry-point group ``quadsim.controllers``. See :mod:`.base` for the rules
of writing one and ``docs/controllers.md`` for a worked example.
"""

from . import fbl, fixed_time, fopid, pid, robust, sliding_mode  # noqa: F401  (built-ins register)
from .base import (
    CHANNEL_NAMES,
    Controller,
    ControllerSpecBase,
    OuterLoopSpec,
    ParamLayout,
)
from .fbl import FBLSpec, FeedbackLinearization
from .fixed_time import FixedTimeFOSMCSpec, FixedTimeFractionalSlidingMode
from .fopid import FOPID, FOPIDSpec
from .pid import PID, PIDSpec
from .registry import ENTRY_POINT_GROUP, controller_types, get, register, spec_union, sweep_names
from .robust import (
    AdaptiveFOSMCSpec,
    AdaptiveFractionalSlidingMode,
    RobustFOSMCSpec,
    RobustFractionalSlidingMode,
    UncertaintyBoundsSpec,
)
from .sliding_mode import FOSMCSpec, FractionalSlidingMode, SlidingMode, SMCSpec

__all__ = [
    "CHANNEL_NAMES",
    "ENTRY_POINT_GROUP",
    "FOPID",
    "PID",
    "AdaptiveFOSMCSpec",
    "AdaptiveFractionalSlidingMode",
    "Controller",
    "ControllerSpecBase",
    "FBLSpec",
    "FixedTimeFOSMCSpec",
    "FixedTimeFractionalSlidingMode",
    "FOPIDSpec",
    "FOSMCSpec",
    "FeedbackLinearization",
    "FractionalSlidingMode",
    "OuterLoopSpec",
    "PIDSpec",
    "ParamLayout",
    "RobustFOSMCSpec",
    "RobustFractionalSlidingMode",
    "SMCSpec",
    "SlidingMode",
    "UncertaintyBoundsSpec",
    "controller_types",
    "get",
    "register",
    "spec_union",
    "sweep_names",
]
