"""quadsim: batch experiment runner for quadrotor control research.

Library API (what the command line uses)::

    import quadsim
    scenario = quadsim.load_scenario("scenarios/paper_square.yaml")
    result = quadsim.simulate(scenario)
    result.summary      # pandas.DataFrame, one row per controller
    result.timeseries   # pandas.DataFrame, long table
"""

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
