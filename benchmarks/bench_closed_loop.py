"""Closed-loop throughput: vehicle-steps per second of the batched simulation.

Usage::

    python benchmarks/bench_closed_loop.py [--batches 1,100,1000,4096] [--steps 2000]
        [--controller fosmc_paper] [--method partitioned] [--backend numpy|numba|auto]
        [--batch-repeats 3] [--threads N]
    python benchmarks/bench_closed_loop.py --paper   # wall time of scenarios/paper_square.yaml
    python benchmarks/bench_closed_loop.py --phases --batches 4096 --steps 2000  # time split

Every lane flies the same short hover step with its own plant mass, so the batch is a real
sweep (per-lane parameters), not B copies of one array element. Prints one row per batch size:
the whole ``simulate()`` (construction, loop, metrics) and the time loop alone.
"""

from __future__ import annotations

import os

# One BLAS thread, as in the quadsim command (quadsim/__init__.py), whose setting is too late
# once numpy has been imported first, as it is here.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from quadsim import kernels, load_scenario, simulate  # noqa: E402
from quadsim.schema import scenario_from_dict  # noqa: E402
from quadsim.simulation import BatchSimulation  # noqa: E402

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
    """Print, per batch size, the throughput of the whole ``simulate()`` and of the loop alone.

    ``simulate`` is construction + time loop + summary metrics (+ the empty time-series
    table); ``loop`` is :meth:`BatchSimulation.run` alone, on a freshly built batch. Both are
    medians over ``repeats`` runs in this process (the first run of a process also pays for
    fresh memory pages; see ``min``/``max``).
    """
    print(
        f"controller={controller} method={method} steps={steps} backend={backend} "
        f"kernel threads={kernels.threads()}"
    )
    print(
        f"{'batch':>6} {'simulate [s]':>12} {'(min-max)':>13} {'vehicle-steps/s':>16} "
        f"{'loop [s]':>9} {'(min-max)':>13} {'loop vehicle-steps/s':>21}  backend"
    )
    simulate(_batch(1, 100, controller, method, backend))  # warm-up: imports, JIT cache load
    for n in batches:
        scenarios = _batch(n, steps, controller, method, backend)
        whole, loop = [], []
        for _ in range(repeats):
            start = time.perf_counter()
            result = simulate(scenarios)
            whole.append(time.perf_counter() - start)
            used = result.backend
            del result
            sim = BatchSimulation(scenarios)
            start = time.perf_counter()
            records = sim.run()
            loop.append(time.perf_counter() - start)
            del records, sim
        w, lp = statistics.median(whole), statistics.median(loop)
        print(
            f"{n:>6} {w:>12.3f} {f'({min(whole):.2f}-{max(whole):.2f})':>13} "
            f"{n * steps / w:>16.3g} {lp:>9.3f} {f'({min(loop):.2f}-{max(loop):.2f})':>13} "
            f"{n * steps / lp:>21.3g}  {used}"
        )


def phases(batch: int, steps: int, controller: str, method: str, repeats: int) -> None:
    """Print where the time of ``simulate()`` goes, each phase timed on its own, per run.

    construction (``BatchSimulation``), the time loop (``run``; with the share of it the
    far-field FFT blocks take, summed over the kernel threads), ``summarize`` (of it, the
    scenario fingerprints, timed once more on their own) and the time-series table.
    """
    from quadsim import kernels as kernel_module
    from quadsim.simulation import summarize, timeseries_frame

    far_field = [0.0]
    group = kernel_module._Group
    original = group.far_field

    def timed_far_field(self, *args):
        start = time.perf_counter()
        original(self, *args)
        far_field[0] += time.perf_counter() - start

    group.far_field = timed_far_field
    simulate(_batch(1, 100, controller, method))  # warm-up
    scenarios = _batch(batch, steps, controller, method)
    print(f"batch={batch} steps={steps} controller={controller} threads={kernels.threads()}")
    print(
        f"{'run':>3} {'build [s]':>9} {'loop [s]':>8} {'(far field, thread-sum)':>23} "
        f"{'summarize [s]':>13} {'(fingerprints)':>14} {'whole [s]':>9} {'vehicle-steps/s':>16}"
    )
    for run in range(repeats):
        far_field[0] = 0.0
        t0 = time.perf_counter()
        sim = BatchSimulation(scenarios)
        t1 = time.perf_counter()
        records = sim.run()
        t2 = time.perf_counter()
        summarize(sim, records)
        t3 = time.perf_counter()
        timeseries_frame(sim, records)
        t4 = time.perf_counter()
        for scenario in scenarios:
            scenario.fingerprint()
        fingerprints = time.perf_counter() - t4
        print(
            f"{run:>3} {t1 - t0:>9.2f} {t2 - t1:>8.2f} {far_field[0]:>23.2f} {t3 - t2:>13.2f} "
            f"{fingerprints:>14.2f} {t4 - t0:>9.2f} {batch * steps / (t4 - t0):>16.3g}"
        )
        del records, sim
    group.far_field = original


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
    parser.add_argument(
        "--phases", action="store_true", help="time each phase of simulate() (first batch)"
    )
    parser.add_argument("--repeats", type=int, default=5, help="--paper runs (batches: 1)")
    parser.add_argument("--batch-repeats", type=int, default=1, help="runs per batch (median)")
    parser.add_argument(
        "--threads", type=int, default=None, help="kernel threads (default: usable cores)"
    )
    args = parser.parse_args()
    kernels.set_threads(args.threads)
    if args.paper:
        paper(args.repeats, args.backend)
    elif args.phases:
        batch = int(args.batches.split(",")[0])
        phases(batch, args.steps, args.controller, args.method, max(3, args.batch_repeats))
    else:
        batches = [int(b) for b in args.batches.split(",")]
        throughput(
            batches, args.steps, args.controller, args.method, args.backend, args.batch_repeats
        )


if __name__ == "__main__":
    main()
