"""Closed-loop throughput: vehicle-steps per second of the batched simulation.

Usage::

    python benchmarks/bench_closed_loop.py            # the figures of docs/benchmarks.md
    python benchmarks/bench_closed_loop.py --targets  # the online-metrics targets
        [--repeats 5] [--floor /work/shared/tools/numba_floor.py] [--against CHECKOUT]
    python benchmarks/bench_closed_loop.py --batches 1,100,1000,4096 --steps 2000
        [--controller fosmc_paper] [--method partitioned] [--batch-repeats 3] [--threads N]
    python benchmarks/bench_closed_loop.py --paper   # wall time of scenarios/paper_square.yaml
    python benchmarks/bench_closed_loop.py --phases --batches 4096 --steps 2000  # time split

Without a mode it measures the throughput table of docs/benchmarks.md. With ``--targets``
it measures, in one invocation and interleaved so that the ratios are taken in the same
minutes: the whole ``simulate()`` against the time loop alone (``BatchSimulation.integrate``)
at 4096 lanes x 500 steps, FBL and FOSMC; the same against the bare compiled loop of
``--floor`` (run before and after, in a subprocess); one vehicle x 500 steps; building 4096
scenarios from dicts and fingerprinting them (with ``--against``, the same with another
checkout's quadsim, interleaved). It prints every figure with its ratio; ``--json PATH``
writes them (``python -m tools.gendocs measure bench_online_metrics`` records them with the
machine, load, date and commit in docs/results/).

Every lane flies the same short hover step with its own plant mass, so the batch is a real
sweep (per-lane parameters), not B copies of one array element.
"""

from __future__ import annotations

import os

# One BLAS thread, as in the quadsim command (quadsim/__init__.py), whose setting is too late
# once numpy has been imported first, as it is here.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import re  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from quadsim import load_scenario, simulate  # noqa: E402
from quadsim.foundation.allocator import POOL, owner  # noqa: E402
from quadsim.schema import scenario_from_dict  # noqa: E402
from quadsim.simulation import driver as kernels  # noqa: E402
from quadsim.simulation import records as kept  # noqa: E402
from quadsim.simulation.batch import BatchSimulation  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _dicts(n: int, steps: int, controller: str, method: str) -> list[dict]:
    """The plain data of the benchmark's scenarios (what a Python API user writes)."""
    dt = 0.001
    return [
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
        for m in np.linspace(1.5, 5.0, n)
    ]


def _batch(n: int, steps: int, controller: str, method: str) -> list:
    return [scenario_from_dict(d) for d in _dicts(n, steps, controller, method)]


def _loop_alone(scenarios: list) -> float:
    """Seconds of :meth:`BatchSimulation.integrate` on a freshly built batch. Its large arrays
    then go back to the pool, as ``simulate()`` gives back its own: the next ``simulate()``
    finds the memory a batch of one shape reuses, as in a sweep, not pages to fault in anew."""
    sim = BatchSimulation(scenarios)
    start = time.perf_counter()
    result = sim.integrate()
    seconds = time.perf_counter() - start
    owners = [] if result.series is None else [owner(a) for a in kept.arrays(result.series)]
    POOL.give(owners + sim.release_buffers())
    return seconds


def throughput(batches: list[int], steps: int, controller: str, method: str, repeats: int) -> None:
    """Print, per batch size, the throughput of the whole ``simulate()`` and of the loop alone.

    ``simulate`` is construction + time loop + summary metrics (+ the empty time-series
    table); ``loop`` is :meth:`BatchSimulation.integrate` alone (the compiled loop with its
    online metrics), on a freshly built batch. Both are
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
            loop.append(_loop_alone(scenarios))
        w, lp = statistics.median(whole), statistics.median(loop)
        print(
            f"{n:>6} {w:>12.3f} {f'({min(whole):.2f}-{max(whole):.2f})':>13} "
            f"{n * steps / w:>16.3g} {lp:>9.3f} {f'({min(loop):.2f}-{max(loop):.2f})':>13} "
            f"{n * steps / lp:>21.3g}"
        )


def phases(batch: int, steps: int, controller: str, method: str, repeats: int) -> None:
    """Print where the time of ``simulate()`` goes, each phase timed on its own, per run.

    construction (``BatchSimulation``), the time loop (``integrate``; with the share of it
    the far-field FFT blocks take, summed over the kernel threads), ``summary_columns`` (of
    it, the scenario fingerprints, timed once more on their own) and the time-series table.
    """
    from quadsim.fractional import PartitionedOperator
    from quadsim.simulation.batch import summary_columns, timeseries_columns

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
        records = sim.integrate()
        t2 = time.perf_counter()
        summary_columns(sim, records)
        t3 = time.perf_counter()
        timeseries_columns(sim, records)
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
    """FOSMC and robust FOSMC at 4096 lanes x 500 steps, paper_square with all six built-ins
    against FBL and FOSMC alone, and the OS4 rotors + sensors scenario (one run): the figures
    of docs/benchmarks.md's throughput table, ratios measured side by side."""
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


# -- the targets of docs/benchmarks.md (online metrics) ----------------------------------------


def _median_range(values: list[float]) -> dict[str, float]:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def _whole_and_loop(scenarios: list, repeats: int) -> dict:
    """Whole ``simulate()`` and the time loop alone, interleaved: each repeat times one of
    each on the same scenarios, so their ratio is taken in the same seconds."""
    simulate(scenarios)  # warm-up: compilation or cache load, the pool's first pages
    whole, alone, ratios = [], [], []
    for _ in range(repeats):
        start = time.perf_counter()
        simulate(scenarios)
        whole.append(time.perf_counter() - start)
        alone.append(_loop_alone(scenarios))
        ratios.append(alone[-1] / whole[-1])
    steps = len(scenarios) * scenarios[0].n_steps
    return {
        "simulate_s": _median_range(whole),
        "loop_s": _median_range(alone),
        "simulate_vehicle_steps_per_s": steps / statistics.median(whole),
        "loop_vehicle_steps_per_s": steps / statistics.median(alone),
        "simulate_over_loop_throughput": _median_range(ratios),
    }


def _floor(path: str | None) -> dict | None:
    """The floor's figures on all threads (its last block of output), from a subprocess."""
    if path is None:
        return None
    done = subprocess.run([sys.executable, path], capture_output=True, text=True, check=True)
    figures: dict[str, float] = {}
    for line in done.stdout.splitlines():
        match = re.match(r"threads=(\d+) (.*): ([0-9.e+]+) vehicle-steps/s", line)
        if match:
            kind = "fosmc_proxy" if "FOSMC" in match.group(2) else "pd"
            figures[kind] = float(match.group(3))  # the last block: all threads
            figures["threads"] = int(match.group(1))
    return figures


def _one_vehicle(controller: str, calls: int) -> dict:
    scenarios = _batch(1, 500, controller, "partitioned")
    for _ in range(20):
        simulate(scenarios)
    walls = []
    for _ in range(calls):
        start = time.perf_counter()
        simulate(scenarios)
        walls.append(time.perf_counter() - start)
    return {"simulate_ms": {k: 1e3 * v for k, v in _median_range(walls).items()}}


_BUILD_CODE = """
import json, sys, time
import quadsim.schema as schema
data = json.load(sys.stdin)
schema.scenario_from_dict(data[0])
start = time.perf_counter()
scenarios = [schema.scenario_from_dict(d) for d in data]
one_by_one = time.perf_counter() - start
start = time.perf_counter()
for s in scenarios:
    s.fingerprint()
first = time.perf_counter() - start
start = time.perf_counter()
for s in scenarios:
    s.fingerprint()
again = time.perf_counter() - start
out = {"loop_s": one_by_one, "fingerprint_first_s": first, "fingerprint_again_s": again}
if hasattr(schema, "scenarios_from_dicts"):
    del scenarios
    start = time.perf_counter()
    schema.scenarios_from_dicts(data)
    out["scenarios_from_dicts_s"] = time.perf_counter() - start
print(json.dumps(out))
"""


def _build(checkout: str | None = None) -> dict:
    """Building 4096 scenarios from dicts and fingerprinting them, in a fresh interpreter
    (with ``checkout`` first on the path: another version of quadsim)."""
    env = dict(os.environ)
    if checkout is not None:
        env["PYTHONPATH"] = str(checkout)
    data = json.dumps(_dicts(4096, 500, "fbl_paper", "partitioned"))
    done = subprocess.run([sys.executable, "-c", _BUILD_CODE], input=data, capture_output=True,
                          text=True, check=True, env=env)  # fmt: skip
    return json.loads(done.stdout.strip().splitlines()[-1])


def targets(repeats: int, floor: str | None, against: str | None) -> dict:
    """Every figure of the online-metrics targets, in one run, printed and returned."""
    started = time.time()
    report: dict = {"kernel_threads": kernels.threads(), "repeats": repeats}
    report["load_average_start"] = os.getloadavg()
    report["floor_before"] = _floor(floor)
    for controller in ("fbl_paper", "fosmc_paper"):
        scenarios = _batch(4096, 500, controller, "partitioned")
        report[f"{controller}_4096x500"] = _whole_and_loop(scenarios, repeats)
        del scenarios
    report["floor_after"] = _floor(floor)
    for controller in ("fbl_paper", "fosmc_paper"):
        report[f"{controller}_1x500"] = _one_vehicle(controller, 50 * repeats)
    builds = []
    for _ in range(max(1, repeats // 2)):
        builds.append({"this": _build(), **({"against": _build(against)} if against else {})})
    report["build_4096"] = builds
    report["load_average_end"] = os.getloadavg()
    report["seconds"] = round(time.time() - started, 1)
    _print_targets(report)
    return report


def _print_targets(r: dict) -> None:
    print(f"kernel threads {r['kernel_threads']}, load average {r['load_average_start']}")
    floors = [f for f in (r["floor_before"], r["floor_after"]) if f]
    goals = (("fbl_paper", "pd", 0.5), ("fosmc_paper", "fosmc_proxy", 0.8))
    for controller, floor_key, goal in goals:
        m = r[f"{controller}_4096x500"]
        whole, alone = m["simulate_s"], m["loop_s"]
        ratio = m["simulate_over_loop_throughput"]
        print(
            f"{controller} 4096 x 500: simulate {whole['median']:.3f} s "
            f"({whole['min']:.3f}-{whole['max']:.3f}), loop alone {alone['median']:.3f} s "
            f"({alone['min']:.3f}-{alone['max']:.3f})"
        )
        print(
            f"    simulate / loop throughput {ratio['median']:.1%} "
            f"({ratio['min']:.1%}-{ratio['max']:.1%}), target >= 85%"
        )
        rate = m["simulate_vehicle_steps_per_s"]
        for floor in floors:
            print(
                f"    {rate:.3g} vehicle-steps/s = {rate / floor[floor_key]:.0%} of the "
                f"floor's {floor_key} {floor[floor_key]:.3g} (target >= {goal:.0%})"
            )
    for controller in ("fbl_paper", "fosmc_paper"):
        ms = r[f"{controller}_1x500"]["simulate_ms"]
        print(
            f"{controller} 1 x 500: simulate {ms['median']:.2f} ms (min {ms['min']:.2f}, "
            f"max {ms['max']:.2f}), target <= 1.5 ms"
        )
    for run in r["build_4096"]:
        this = run["this"]
        print(
            f"4096 scenarios from dicts: scenarios_from_dicts "
            f"{this['scenarios_from_dicts_s']:.3f} s (target <= 0.2 s), a loop of "
            f"scenario_from_dict {this['loop_s']:.3f} s; "
            f"fingerprints {1e6 * this['fingerprint_first_s'] / 4096:.1f} us first, "
            f"{1e6 * this['fingerprint_again_s'] / 4096:.2f} us again"
        )
        if "against" in run:
            other = run["against"]
            print(
                f"    --against: a loop of scenario_from_dict {other['loop_s']:.3f} s (this / that "
                f"{this['loop_s'] / other['loop_s']:.2f}); fingerprints "
                f"{1e6 * other['fingerprint_first_s'] / 4096:.1f} us first, "
                f"{1e6 * other['fingerprint_again_s'] / 4096:.2f} us again"
            )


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
    parser.add_argument("--repeats", type=int, default=5, help="repeats of each measurement")
    parser.add_argument("--batch-repeats", type=int, default=1, help="runs per batch (median)")
    parser.add_argument(
        "--threads", type=int, default=None, help="kernel threads (default: usable cores)"
    )
    parser.add_argument("--floor", default="/work/shared/tools/numba_floor.py",
                        help="the bare compiled loop to compare with ('' for none)")  # fmt: skip
    parser.add_argument("--against", default=None,
                        help="another checkout to build scenarios with, side by side")  # fmt: skip
    parser.add_argument("--targets", action="store_true", help="the online-metrics targets")
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    args = parser.parse_args()
    kernels.set_threads(args.threads)
    found = None
    if args.paper:
        paper(args.repeats)
    elif args.phases:
        batch = int((args.batches or "4096").split(",")[0])
        phases(batch, args.steps, args.controller, args.method, max(3, args.batch_repeats))
    elif args.batches is not None:
        batches = [int(b) for b in args.batches.split(",")]
        throughput(batches, args.steps, args.controller, args.method, args.batch_repeats)
    elif args.targets:
        floor = args.floor if args.floor and Path(args.floor).is_file() else None
        found = targets(args.repeats, floor, args.against)
    else:
        found = figures(max(3, args.batch_repeats))
    if found is not None and args.json is not None:
        args.json.write_text(json.dumps(found, indent=1) + "\n")


if __name__ == "__main__":
    main()
