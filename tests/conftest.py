"""Shared fixtures: short scenarios (a few seconds at dt = 2 ms) so the suite stays fast."""

from __future__ import annotations

import os

# Before numpy is imported (see quadsim/__init__.py for why one BLAS thread).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import copy  # noqa: E402
from typing import Any

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from quadsim.plant.model import VehicleParams  # noqa: E402
from quadsim.schema import Scenario, scenario_from_dict  # noqa: E402

#: A level hover at 2 m with a small step in x and z at 0.2 s; 2 s at 500 Hz (1000 steps).
SHORT_HOVER: dict[str, Any] = {
    "name": "short_hover",
    "duration": 2.0,
    "dt": 0.002,
    "vehicle": "paper_2kg",
    "trajectory": {
        "type": "hover",
        "position": [0.0, 0.0, 2.0],
        "step": {"time": 0.2, "position": [0.5, 0.0, 2.5], "transition_time": 0.5},
    },
    "controllers": ["fbl_paper", "fosmc_paper", "smc_classical"],
}


def make_scenario(base: dict[str, Any] | None = None, **overrides: Any) -> Scenario:
    """A validated scenario: ``base`` (default :data:`SHORT_HOVER`) with top-level overrides."""
    data = copy.deepcopy(SHORT_HOVER if base is None else base)
    data.update(copy.deepcopy(overrides))
    return scenario_from_dict(data, source="<test>")


@pytest.fixture
def paper_params() -> VehicleParams:
    """The paper_2kg airframe as plain parameters (with its drag)."""
    return VehicleParams.single(
        mass=2.0, inertia=(1.2416, 1.2416, 2.4832), drag=(0.01,) * 3, rot_drag=(0.012,) * 3,
        gravity=9.8,
    )  # fmt: skip


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20250303)
