"""Control laws. Every controller maps a batch of states and references to (u1, u_phi, u_theta,
u_psi); :data:`CONTROLLER_TYPES` maps a scenario's ``type`` to its class."""

from .base import CHANNEL_NAMES, CascadedController, CommandFilter, ReferenceSample, wrap_angle
from .fbl import FeedbackLinearization
from .pid import PID
from .robust import AdaptiveFractionalSlidingMode, RobustFractionalSlidingMode
from .sliding_mode import FractionalSlidingMode, SlidingMode

CONTROLLER_TYPES: dict[str, type[CascadedController]] = {
    "fbl": FeedbackLinearization,
    "fosmc": FractionalSlidingMode,
    "smc": SlidingMode,
    "robust_fosmc": RobustFractionalSlidingMode,
    "adaptive_fosmc": AdaptiveFractionalSlidingMode,
    "pid": PID,
}

__all__ = [
    "PID",
    "AdaptiveFractionalSlidingMode",
    "RobustFractionalSlidingMode",
    "CHANNEL_NAMES",
    "CONTROLLER_TYPES",
    "CascadedController",
    "CommandFilter",
    "FeedbackLinearization",
    "FractionalSlidingMode",
    "ReferenceSample",
    "SlidingMode",
    "wrap_angle",
]
