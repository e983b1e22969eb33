"""Closed-loop throughput: vehicle-steps per second of the batched simulation.

Usage::

    python benchmarks/bench_closed_loop.py [--batches 1,100,1000,4096] [--steps 2000]
        [--controller fosmc_paper] [--method partitioned] [--backend numpy|numba|auto]
    python benchmarks/bench_closed_loop.py --paper   # wall time of scenarios/paper_square.yaml

Every lane flies the same short hover step with its own plant mass, so the batch is a real
sweep (per-lane parameters), not B copies of one array element. Prints one row per batch size.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from quadsim import load_scenario, simulate
from quadsim.schema import scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]


def _batch(n: int, steps: int, controller: str, method: str, backend: str = "auto") -> list:
    dt = 0.001
    return [
        scenario_from_dict(
            {
                "name": "bench",
                "duration": steps * dt,
                "dt": dt,
                "vehicle": "paper_2kg",
                "plant": {"mass": float(m)},
                "trajectory": {
                    "type": "hover",
                    "position": [0, 0, 1],
                    "step": {"time": 0.2, "position": [0.5, 0.0, 1.5], "transition_time": 0.5},
                },
                "controllers": [controller],
                "fractional": {"method": method},
                "output": {"timeseries": False},
                "backend": backend,
            }
        )
        for m in np.linspace(1.5, 5.0, n)
    ]


def throughput(
    batches: list[int], steps: int, controller: str, method: str, backend: str, repeats: int
) -> None:
    print(f"controller={controller} method={method} steps={steps} backend={backend}")
    print(f"{'batch':>6} {'wall [s]':>9} {'us/step':>9} {'vehicle-steps/s':>16}  backend")
    simulate(_batch(1, 100, controller, method, backend))  # warm-up: imports, JIT cache load
    for n in batches:
        scenarios = _batch(n, steps, controller, method, backend)
        walls = []
        for _ in range(repeats):
            start = time.perf_counter()
            result = simulate(scenarios)
            walls.append(time.perf_counter() - start)
        wall = statistics.median(walls)
        print(
            f"{n:>6} {wall:>9.3f} {1e6 * wall / steps:>9.1f} {n * steps / wall:>16.3g}  "
            f"{result.backend}"
        )


def paper(repeats: int, backend: str = "auto") -> None:
    scenario = load_scenario(ROOT / "scenarios" / "paper_square.yaml")
    scenario = scenario.model_copy(update={"backend": backend})
    simulate(scenario)  # warm-up: imports, FFT plans, JIT cache load
    walls = []
    for _ in range(repeats):
        start = time.perf_counter()
        simulate(scenario)
        walls.append(time.perf_counter() - start)
    print(
        f"paper_square ({backend}): median {statistics.median(walls):.2f} s over {repeats} runs "
        f"(min {min(walls):.2f}, max {max(walls):.2f})"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", default="1,100,1000,4096")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--controller", default="fosmc_paper")
    parser.add_argument("--method", default="partitioned")
    parser.add_argument("--backend", default="auto", choices=["auto", "numpy", "numba"])
    parser.add_argument("--paper", action="store_true")
    parser.add_argument("--repeats", type=int, default=5, help="--paper runs (batches: 1)")
    parser.add_argument("--batch-repeats", type=int, default=1, help="runs per batch (median)")
    args = parser.parse_args()
    if args.paper:
        paper(args.repeats, args.backend)
    else:
        batches = [int(b) for b in args.batches.split(",")]
        throughput(
            batches, args.steps, args.controller, args.method, args.backend, args.batch_repeats
        )


if __name__ == "__main__":
    main()
