"""Closed-loop throughput: vehicle-steps per second of the batched simulation.

Usage::

    python benchmarks/bench_closed_loop.py            # the figures of docs/benchmarks.md
    python benchmarks/bench_closed_loop.py --batches 1,100,1000,4096 --steps 2000
        [--controller fosmc_paper] [--method partitioned] [--batch-repeats 3] [--threads N]
    python benchmarks/bench_closed_loop.py --paper   # wall time of scenarios/paper_square.yaml
    python benchmarks/bench_closed_loop.py --phases --batches 4096 --steps 2000  # time split

Without arguments it prints the figures docs/benchmarks.md records: FOSMC and robust FOSMC at
4096 lanes x 500 steps, paper_square with all six built-in controllers against FBL and FOSMC
alone (same run), and the OS4 rotors + sensors scenario.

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
import json  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from quadsim import load_scenario, simulate  # noqa: E402
from quadsim.schema import scenario_from_dict  # noqa: E402
from quadsim.simulation import loop as kernels  # noqa: E402
from quadsim.simulation.batch import BatchSimulation  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _batch(n: int, steps: int, controller: str, method: str) -> list:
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
            }
        )
        for m in np.linspace(1.5, 5.0, n)
    ]


def throughput(batches: list[int], steps: int, controller: str, method: str, repeats: int) -> None:
    """Print, per batch size, the throughput of the whole ``simulate()`` and of the loop alone.

    ``simulate`` is construction + time loop + summary metrics (+ the empty time-series
    table); ``loop`` is :meth:`BatchSimulation.run` alone, on a freshly built batch. Both are
    medians over ``repeats`` runs in this process (the first run of a process also pays for
    fresh memory pages; see ``min``/``max``).
    """
    print(
        f"controller={controller} method={method} steps={steps} kernel threads={kernels.threads()}"
    )
    print(
        f"{'batch':>6} {'simulate [s]':>12} {'(min-max)':>13} {'vehicle-steps/s':>16} "
        f"{'loop [s]':>9} {'(min-max)':>13} {'loop vehicle-steps/s':>21}"
    )
    simulate(_batch(1, 100, controller, method))  # warm-up: imports, JIT cache load
    for n in batches:
        scenarios = _batch(n, steps, controller, method)
        whole, loop = [], []
        for _ in range(repeats):
            start = time.perf_counter()
            result = simulate(scenarios)
            whole.append(time.perf_counter() - start)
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
            f"{n * steps / lp:>21.3g}"
        )


def phases(batch: int, steps: int, controller: str, method: str, repeats: int) -> None:
    """Print where the time of ``simulate()`` goes, each phase timed on its own, per run.

    construction (``BatchSimulation``), the time loop (``run``; with the share of it the
    far-field FFT blocks take, summed over the kernel threads), ``summarize`` (of it, the
    scenario fingerprints, timed once more on their own) and the time-series table.
    """
    from quadsim.fractional import PartitionedOperator
    from quadsim.simulation.batch import summarize, timeseries_frame

    far_field = [0.0]
    group = PartitionedOperator
    original = group.after_chunk

    def timed_far_field(self, *args):
        start = time.perf_counter()
        original(self, *args)
        far_field[0] += time.perf_counter() - start

    group.after_chunk = timed_far_field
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
    group.after_chunk = original


def paper(repeats: int) -> None:
    scenario = load_scenario(ROOT / "scenarios" / "paper_square.yaml")
    simulate(scenario)  # warm-up: imports, FFT plans, JIT cache load
    walls = []
    for _ in range(repeats):
        start = time.perf_counter()
        simulate(scenario)
        walls.append(time.perf_counter() - start)
    print(
        f"paper_square: median {statistics.median(walls):.2f} s over {repeats} runs "
        f"(min {min(walls):.2f}, max {max(walls):.2f})"
    )


def _median_wall(scenarios, repeats: int) -> float:
    simulate(scenarios)  # warm-up (compilation or cache load)
    walls = []
    for _ in range(repeats):
        start = time.perf_counter()
        simulate(scenarios)
        walls.append(time.perf_counter() - start)
    return statistics.median(walls)


def figures(repeats: int) -> dict:
    """The figures docs/benchmarks.md quotes, in one run (ratios measured side by side)."""
    print(f"kernel threads={kernels.threads()}, median of {repeats} runs after a warm-up")
    out: dict = {"threads": kernels.threads(), "repeats": repeats, "batch": {}}
    for controller in ("fosmc_paper", "robust_fosmc"):
        scenarios = _batch(4096, 500, controller, "partitioned")
        wall = _median_wall(scenarios, repeats)
        out["batch"][controller] = {"lanes": 4096, "steps": 500, "wall_s": wall}
        print(f"{controller:>14} 4096 lanes x 500 steps: simulate {wall:.2f} s, "
              f"{4096 * 500 / wall:.3g} vehicle-steps/s")  # fmt: skip
    base = load_scenario(ROOT / "scenarios" / "paper_square.yaml")
    two = _median_wall(base, repeats)
    data = base.resolved()
    data["controllers"] = [
        *data["controllers"],
        *({"preset": p} for p in ("smc_classical", "pid", "robust_fosmc", "adaptive_fosmc")),
    ]
    six = _median_wall(scenario_from_dict(data), repeats)
    print(f"paper_square FBL + FOSMC {two:.2f} s, all six built-ins {six:.2f} s: "
          f"ratio {six / two:.2f}")  # fmt: skip
    out["paper_square"] = {"two_s": two, "six_s": six}
    os4 = load_scenario(ROOT / "scenarios" / "os4_rotors_sensors.yaml")
    from quadsim.simulation.batch import BatchSimulation as Batch

    sim = Batch([os4])
    hardware = "rotors" if sim.rotor_lanes.size else "no rotors"
    hardware += " + sensors" if sim.sensor_lanes.size else ", no sensors"
    wall = _median_wall(os4, repeats)
    print(f"{os4.name} ({hardware}, compiled loop): simulate {wall:.2f} s")
    out["os4"] = {"hardware": hardware, "wall_s": wall}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", default=None)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--controller", default="fosmc_paper")
    parser.add_argument("--method", default="partitioned")
    parser.add_argument("--paper", action="store_true")
    parser.add_argument(
        "--phases", action="store_true", help="time each phase of simulate() (first batch)"
    )
    parser.add_argument("--repeats", type=int, default=5, help="--paper runs (batches: 1)")
    parser.add_argument("--batch-repeats", type=int, default=1, help="runs per batch (median)")
    parser.add_argument(
        "--threads", type=int, default=None, help="kernel threads (default: usable cores)"
    )
    parser.add_argument("--json", type=Path, help="write the default figures to this JSON file")
    args = parser.parse_args()
    kernels.set_threads(args.threads)
    if args.paper:
        paper(args.repeats)
    elif args.phases:
        batch = int((args.batches or "4096").split(",")[0])
        phases(batch, args.steps, args.controller, args.method, max(3, args.batch_repeats))
    elif args.batches is None:
        found = figures(max(3, args.batch_repeats))
        if args.json is not None:
            args.json.write_text(json.dumps(found, indent=1) + "\n")
    else:
        batches = [int(b) for b in args.batches.split(",")]
        throughput(batches, args.steps, args.controller, args.method, args.batch_repeats)


if __name__ == "__main__":
    main()
