"""quadsim: batch experiment runner for quadrotor control research.

Library API (what the command line uses)::

    import quadsim
    scenario = quadsim.load_scenario("scenarios/paper_square.yaml")
    result = quadsim.simulate(scenario)
    result.summary      # pandas.DataFrame, one row per controller
    result.timeseries   # pandas.DataFrame, long table
"""

import os

# The batch axis is quadsim's parallelism. Multi-threaded BLAS inside the per-step matrix-vector
# products of the fractional operators was measured 5-20x slower and erratic on a loaded 2-core
# machine (threads contend with each other, with sweep process pools and Dask workers), so one
# thread is the default; set OPENBLAS_NUM_THREADS before importing quadsim to override. It only
# takes effect if numpy has not been imported yet.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__version__ = "0.1.0"

from .errors import ScenarioError  # noqa: E402
from .io import write_run  # noqa: E402
from .schema import Scenario, load_scenario  # noqa: E402
from .simulation import SimulationResult, simulate  # noqa: E402
from .sweeps import sweep  # noqa: E402

__all__ = [
    "Scenario",
    "ScenarioError",
    "SimulationResult",
    "__version__",
    "load_scenario",
    "simulate",
    "sweep",
    "write_run",
]
