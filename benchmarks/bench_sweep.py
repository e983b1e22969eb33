"""Benchmark of ``quadsim sweep``: a beta sweep, locally and on a 2-worker Dask LocalCluster.

The reference size is the issue's: 1000 points of a 20 s scenario at dt = 1 ms (local and
Dask), and the peak memory of a 10 000-point sweep. Both take long on a small shared machine,
so ``--points`` and ``--duration`` shrink them; the cost scales linearly in steps (duration/dt)
and, once the per-step Python overhead is amortised, in lanes.

Run::

    .venv/bin/python benchmarks/bench_sweep.py --points 200 --duration 5
    .venv/bin/python benchmarks/bench_sweep.py --points 1000 --duration 20 --dask   # full size

Peak memory is the resident-set high-water mark of this process (``ru_maxrss``) plus, for a
process pool or Dask, that of the workers as reported by the executor's processes.
"""

from __future__ import annotations

import argparse
import json
import resource
import tempfile
import time
from pathlib import Path

from quadsim.experiments.run_options import parse_memory
from quadsim.experiments.sweep import SweepSpec, expand
from quadsim.experiments.sweep_run import plan_line, run_sweep
from quadsim.schema import scenario_from_dict


def base(duration: float, dt: float) -> dict:
    return {
        "name": "bench",
        "duration": duration,
        "dt": dt,
        "vehicle": "paper_2kg",
        "plant": {"mass": 4.0},
        "trajectory": {
            "type": "hover",
            "position": [0.0, 0.0, 2.0],
            "step": {"time": 1.0, "position": [1.0, 0.0, 3.0], "transition_time": 1.0},
        },
        "controllers": ["fosmc_paper"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=1000)
    parser.add_argument("--duration", type=float, default=20.0, help="[s]")
    parser.add_argument("--dt", type=float, default=0.001, help="[s]")
    parser.add_argument("--max-memory", default="2GiB")
    parser.add_argument("--dask", action="store_true", help="also run on a 2-worker cluster")
    parser.add_argument("--workers", type=int, default=1, help="local process-pool workers")
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args()
    found: dict = {"points": None, "steps": None, "runs": []}

    plan = expand(
        SweepSpec(name="bench", params={"beta": f"linspace(0.05,0.95,{args.points})"}),
        scenario_from_dict(base(args.duration, args.dt)),
    )
    budget = parse_memory(args.max_memory)
    print(plan_line(plan, budget // max(1, args.workers)))
    steps = sum(s.n_steps * len(s.controllers) for s in plan.scenarios)
    found["points"], found["steps"] = plan.n_points, plan.scenarios[0].n_steps

    runs = [("local", {"workers": args.workers})]
    if args.dask:
        runs.append(("dask", {}))
    for label, options in runs:
        with tempfile.TemporaryDirectory() as out:
            cluster = None
            if label == "dask":
                from distributed import LocalCluster

                cluster = LocalCluster(
                    n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
                )
                options = {"executor": "dask", "scheduler": cluster.scheduler_address}
            start = time.perf_counter()
            result = run_sweep(plan, out, max_memory=budget, **options)
            wall = time.perf_counter() - start
            if cluster is not None:
                cluster.close()
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB -> MiB (Linux)
        children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        print(
            f"{label:>6} ({options.get('workers', 2)} worker(s)): {plan.n_points} points, "
            f"{result.chunks_run} chunk(s), wall {wall:.1f} s, "
            f"{steps / wall:,.0f} vehicle-steps/s, peak RSS driver {peak:.0f} MiB, "
            f"largest child {children:.0f} MiB"
        )
        found["runs"].append(
            {
                "executor": label,
                "workers": options.get("workers", 2),
                "chunks": result.chunks_run,
                "wall_s": wall,
                "vehicle_steps_per_s": steps / wall,
                "peak_rss_driver_mib": peak,
                "peak_rss_child_mib": children,
            }
        )
    if args.json is not None:
        args.json.write_text(json.dumps(found, indent=1) + "\n")


if __name__ == "__main__":
    main()
