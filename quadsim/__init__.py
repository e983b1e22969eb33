"""quadsim: batch experiment runner for quadrotor control research.

Library API (what the command line uses)::

    import quadsim
    scenario = quadsim.load_scenario("scenarios/paper_square.yaml")
    result = quadsim.simulate(scenario)
    result.summary      # pandas.DataFrame, one row per controller
    result.timeseries   # pandas.DataFrame, long table

The names load on first use (PEP 562), so ``quadsim --version`` or ``validate`` import neither
pandas nor numba.
"""

import importlib
import os
from typing import Any

# The batch axis is quadsim's parallelism. Multi-threaded BLAS inside the per-chunk FFT and
# summary work was measured 5-20x slower and erratic on a loaded 2-core machine (threads
# contend with each other, with sweep process pools and Dask workers), so one thread is the
# default; set OPENBLAS_NUM_THREADS before importing quadsim to override. It only takes effect
# if numpy has not been imported yet.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__version__ = "0.2.0"

_EXPORTS = {
    "Scenario": ".schema",
    "ScenarioError": ".foundation.errors",
    "SimulationResult": ".simulation.batch",
    "load_scenario": ".schema",
    "simulate": ".simulation.batch",
    "sweep": ".experiments.sweep_run",
    "write_run": ".results.folders",
}

__all__ = ["__version__", *sorted(_EXPORTS)]


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    globals()[name] = value
    return value
