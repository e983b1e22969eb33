"""Shared fixtures; the shared helpers (short scenarios, result tables) are in ``support``."""

from __future__ import annotations

import os

# Before numpy is imported (see quadsim/__init__.py for why one BLAS thread).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from quadsim.plant.model import VehicleParams  # noqa: E402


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


@pytest.fixture
def scratch_registry():
    """Controller types registered inside the test are gone afterwards (the schema rebuilt)."""
    from quadsim.controllers import registry

    saved = dict(registry.controller_types())
    yield registry
    registry._types.clear()
    registry._types.update(saved)
    for callback in registry._listeners:
        callback()
