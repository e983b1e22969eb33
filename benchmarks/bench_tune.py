"""Benchmark of ``quadsim tune``: candidates evaluated per second, batched vs one call each.

The reference size is the issue's: FOSMC, a population of 64 candidates (beta, lambda, eta, k
drawn by a Latin hypercube inside the bounds of scenarios/studies/tuned_comparison.yaml), each
flown on a robustness set of 16 members (plant masses 1.5-5 kg, 16 wind seeds, light
turbulence). The same 64 x 16 scenarios are evaluated in the same process

- batched: one ``simulate()`` call for the whole generation (what ``quadsim tune`` does), and
- per candidate: one ``simulate()`` call per candidate, over its 16 members, and
- per simulation: one ``simulate()`` call per member of the first ``--per-simulation``
  candidates (as ``quadsim run`` flies them), scaled to the population,

after a warm-up call that compiles (or loads from the disk cache) the kernels. The two agree:
the metrics of every lane are compared and must match to 1e-12 relative (the batched metric
integrals are BLAS sums whose rounding depends on the batch width).

Run::

    .venv/bin/python benchmarks/bench_tune.py                  # 64 x 16, 3 s at dt = 2 ms
    .venv/bin/python benchmarks/bench_tune.py --duration 5     # the study's scenario length
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from scipy.stats import qmc

from quadsim.experiments.tuning import TuneSpec, build_tune
from quadsim.schema import scenario_from_dict
from quadsim.simulation.batch import simulate


def plan(duration: float, dt: float, population: int, members: int):
    base = scenario_from_dict(
        {
            "name": "bench_tune",
            "duration": duration,
            "dt": dt,
            "vehicle": "paper_2kg",
            "trajectory": {
                "type": "hover",
                "position": [0.0, 0.0, 2.0],
                "step": {"time": 1.0, "position": [1.0, 0.0, 3.0], "transition_time": 1.0},
            },
            "wind": {"turbulence": {"intensity": "light"}},
            "controllers": ["fosmc_paper"],
        }
    )
    spec = TuneSpec(
        name="bench",
        params={
            "beta": "linear(0.05, 0.95)",
            "lambda": "log(0.5, 50)",
            "eta": "log(0.5, 100)",
            "k": "log(0.05, 20)",
        },
        objective="mean(z_itae) + 0.05 * mean(u1_chattering)",
        robustness={
            "params": {"mass": "uniform(1.5, 5)", "seed": f"range(0, {members})"},
            "mode": "zip",
            "samples": members,
            "seed": 1,
        },
        population=population,
        budget=population * members,
    )
    return build_tune(spec, base)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3.0, help="scenario length [s]")
    parser.add_argument("--dt", type=float, default=0.002, help="control step [s]")
    parser.add_argument("--population", type=int, default=64)
    parser.add_argument("--members", type=int, default=16)
    parser.add_argument(
        "--per-simulation", type=int, default=4, help="candidates also flown one lane per call"
    )
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args()
    p = plan(args.duration, args.dt, args.population, args.members)
    lows, highs = np.array([q.search_bounds for q in p.parameters]).T
    candidates = lows + (highs - lows) * qmc.LatinHypercube(d=len(lows), rng=7).random(
        args.population
    )
    simulate(p.scenarios(candidates[0])[:2])  # warm-up: compile or load the kernels

    start = time.perf_counter()
    scenarios = [s for u in candidates for s in p.scenarios(u)]
    build = time.perf_counter() - start
    batched = simulate(scenarios).summary
    t_batched = time.perf_counter() - start

    start = time.perf_counter()
    single = [simulate(p.scenarios(u)).summary for u in candidates]
    t_single = time.perf_counter() - start

    k = min(args.per_simulation, n_cand := len(candidates))
    start = time.perf_counter()
    for u in candidates[:k]:
        for scenario in p.scenarios(u):
            simulate(scenario)
    t_lane = (time.perf_counter() - start) / max(k, 1) * n_cand

    columns = [c for c in batched.columns if batched[c].dtype.kind == "f"]
    a = batched[columns].to_numpy()
    b = np.concatenate([s[columns].to_numpy() for s in single])
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.nanmax(np.abs(a - b) / np.maximum(np.abs(b), 1e-300))
    assert np.array_equal(np.isnan(a), np.isnan(b)) and rel < 1e-12, rel

    n = args.population
    steps = round(args.duration / args.dt)
    print(
        f"FOSMC, {n} candidates x {args.members} members = {n * args.members} simulations of "
        f"{args.duration:g} s at dt = {args.dt:g} s ({steps} steps); metrics agree to {rel:.1e}"
    )
    print(
        f"batched (one simulate() call):  {t_batched:7.2f} s  {n / t_batched:6.2f} candidates/s"
        f"  (of which {build:.2f} s building and validating the scenarios)"
    )
    print(f"one simulate() per candidate:   {t_single:7.2f} s  {n / t_single:6.2f} candidates/s")
    if k:
        print(
            f"one simulate() per simulation:  {t_lane:7.2f} s  {n / t_lane:6.2f} candidates/s"
            f"  (measured on {k} candidates, scaled to {n})"
        )
    print(f"speed-up of the batch: {t_single / t_batched:.2f}x over one call per candidate")
    if args.json is not None:
        figures = {
            "population": n,
            "members": args.members,
            "duration_s": args.duration,
            "dt_s": args.dt,
            "metrics_agree_to": float(rel),
            "batched_s": t_batched,
            "build_s": build,
            "per_candidate_s": t_single,
            "per_simulation_s": t_lane if k else None,
            "per_simulation_measured_on": k,
        }
        args.json.write_text(json.dumps(figures, indent=1) + "\n")


if __name__ == "__main__":
    main()
