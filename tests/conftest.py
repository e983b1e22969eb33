"""Shared fixtures; the shared helpers (short scenarios, result tables) are in ``support``."""

from __future__ import annotations

import os

# Before numpy is imported (see quadsim/__init__.py for why one BLAS thread).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# The command line's rich consoles are made when quadsim.cli.app is imported and keep the
# terminal size of the environment then (pytest-xdist's workers have COLUMNS=80, LINES=24).
# Without one, each test's terminal is what it gives the CLI runner (env={"COLUMNS": ...}).
os.environ.pop("COLUMNS", None)
os.environ.pop("LINES", None)

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import yaml  # noqa: E402
from hypothesis import settings  # noqa: E402
from support import SWEEP_BASE, TUNE_BASE, TUNE_BLOCK  # noqa: E402

from quadsim.plant.model import VehicleParams  # noqa: E402

# Property tests draw the same examples on every run (a test suite must not pass or fail by
# chance); QUADSIM_HYPOTHESIS_PROFILE=explore draws new ones, to hunt for failures.
settings.register_profile("deterministic", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("QUADSIM_HYPOTHESIS_PROFILE", "deterministic"))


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
def sweep_file(tmp_path):
    """:data:`support.SWEEP_BASE` as a scenario file (sweep it with ``-p``)."""
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(SWEEP_BASE))
    return path


@pytest.fixture
def tune_file(tmp_path):
    """A tuning file: :data:`support.TUNE_BASE` with the ``tune:`` block TUNE_BLOCK."""
    path = tmp_path / "kp.yaml"
    path.write_text(yaml.safe_dump({**TUNE_BASE, "tune": TUNE_BLOCK}))
    return path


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


def pytest_collection_finish(session: pytest.Session) -> None:
    """In a parallel run that needs every built-in loop, compile each in one worker only.

    The oracle test (tests/simulation/test_compiled_equals_oracle.py) runs every built-in
    controller, so with it in the session every built-in loop is needed. Each pytest-xdist
    worker compiles (or loads) its share of them, the costliest first (those with fractional
    operators), while the other workers compile theirs; then it loads the other shares, waiting
    for the compilations still running (quadsim.foundation.jit.compile_lock). So every
    built-in loop is in the disk cache before any test starts, and a command a test runs
    prints no compile notice. Without this, workers whose tests needed the same loops at the
    same time compiled each of them side by side.
    """
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    count = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    oracle = "test_compiled_equals_oracle.py"
    needed = any(item.path.name == oracle for item in session.items)
    if count < 2 or not worker.startswith("gw") or not needed:
        return
    from quadsim import simulate
    from quadsim.controllers import controller_types
    from quadsim.testing.completeness import check_scenario, default_entry

    builtin = [c for c in controller_types().values() if c.__module__.startswith("quadsim.")]
    builtin.sort(key=lambda c: (-c.n_fractional, c.type))
    index = int(worker[2:])
    for cls in builtin[index::count] + [c for i, c in enumerate(builtin) if i % count != index]:
        simulate(check_scenario([default_entry(cls)], duration=0.002))
