"""CPU time per vehicle-step of the closed loop alone, on one thread.

Usage::

    python benchmarks/bench_loop_cpu.py [LANES] [CONTROLLER] [THREADS]   # 2048 fosmc_paper 1

CPU time (``time.process_time``) rather than wall time: on a machine other jobs share, wall
time measures the load as much as the code, CPU time much less. Every lane flies the hover step
of ``bench_closed_loop.py`` with its own plant mass, 500 steps at dt = 1 ms; the figure is the
minimum over 4 runs of ``BatchSimulation.integrate()`` (the loop with its online metrics,
keeping no samples) after a warm-up; a checkout without it runs ``BatchSimulation.run()``
(the loop writing full-rate records).

It runs unchanged against the checkout of a commit before the controller registry (which had
``quadsim.kernels`` instead of ``quadsim.simulation.loop``), for a same-machine comparison::

    git worktree add /tmp/before 645df2b && ln -s ../configs /tmp/before/quadsim/configs
    (cd /tmp/before && PYTHONPATH=/tmp/before python $OLDPWD/benchmarks/bench_loop_cpu.py)
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from quadsim.schema import scenario_from_dict  # noqa: E402
from quadsim.simulation.batch import BatchSimulation  # noqa: E402

try:
    from quadsim.simulation import driver as threads_module
except ImportError:  # the loop held its threads; before the registry, the kernels module
    try:
        from quadsim.simulation import loop as threads_module  # type: ignore[no-redef]
    except ImportError:
        from quadsim import kernels as threads_module  # type: ignore[no-redef]


def batch(n: int, steps: int, controller: str) -> list:
    return [
        scenario_from_dict(
            {
                "name": "bench",
                "duration": steps * 0.001,
                "dt": 0.001,
                "vehicle": "paper_2kg",
                "plant": {"mass": float(m)},
                "trajectory": {
                    "type": "hover",
                    "position": [0, 0, 1],
                    "step": {"time": 0.2, "position": [0.5, 0.0, 1.5], "transition_time": 0.5},
                },
                "controllers": [controller],
                "output": {"timeseries": False},
            }
        )
        for m in np.linspace(1.5, 5.0, n)
    ]


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 2048
    controller = sys.argv[2] if len(sys.argv) > 2 else "fosmc_paper"
    threads_module.set_threads(int(sys.argv[3]) if len(sys.argv) > 3 else 1)
    scenarios = batch(n, 500, controller)
    warm = BatchSimulation(scenarios[:2])
    getattr(warm, "integrate", warm.run)()  # warm-up: imports, compilation or cache load
    cpu = []
    for _ in range(4):
        sim = BatchSimulation(scenarios)
        loop = getattr(sim, "integrate", sim.run)
        start = time.process_time()
        loop()
        cpu.append(time.process_time() - start)
    print(f"{controller} {n} lanes x 500 steps: {min(cpu) / (n * 500) * 1e9:.0f} ns CPU per "
          "vehicle-step")  # fmt: skip


if __name__ == "__main__":
    main()
