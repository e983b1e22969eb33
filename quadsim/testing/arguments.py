"""One call of a law in Python, for debugging it: its arguments, made as the first-use check
makes them (:mod:`quadsim.controllers.dry_run`)."""

from __future__ import annotations

import numpy as np

from ..controllers import registry
from ..controllers.base import Controller, ControllerSpecBase
from ..controllers.dry_run import lane_arguments, random_signals
from ..plant.model import VehicleParams
from .law import lanes_design, make_spec

__all__ = ["law_arguments"]


def law_arguments(
    controller: str | type[Controller],
    spec: ControllerSpecBase | dict | None = None,
    *,
    design: VehicleParams | None = None,
    dt: float = 0.001,
    k: int = 0,
    seed: int = 0,
) -> tuple:
    """The arguments of one call of a law at sample ``k`` of one lane, random signals.

    ``law_python_form(cls)(*law_arguments(cls))`` runs the law once in Python: each array is
    of exactly its declared size and raises naming itself when indexed outside, and
    ``print`` or a breakpoint inside the law work. The state is ``init``'s; call again with
    the same ``state`` (the second item) to step on.

    Parameters
    ----------
    controller : str or type of Controller
    spec : spec or mapping, optional
        The spec, or fields over the type's preset (or defaults).
    design : VehicleParams, optional
        Default: the paper's 2 kg airframe.
    dt : float
        Sample time [s].
    k : int
        Sample index.
    seed : int
        Seed of the random signals.
    """
    cls = registry.get(controller) if isinstance(controller, str) else controller
    spec = make_spec(cls, spec)
    lane = lanes_design(1, design)
    params = np.asarray(cls.params([spec], lane, dt), dtype=float)
    state = np.asarray(cls.init(params), dtype=float).reshape(1, cls.state_size)
    signals = random_signals(lane, dt, k + 1, np.random.default_rng(seed))
    return lane_arguments(cls, params[0], state[0], signals[k, 0], 0, k)
