"""Differential evolution vs CMA-ES on the same tuning problem, the same budget and seeds.

The question: is CMA-ES (the ``cma`` package) better than scipy's differential
evolution for ``quadsim tune``, enough to ship it as an optional extra? The problem is the
study's FOSMC search (beta, lambda, eta, k within the study's bounds; objective
``mean(z_itae) + 0.05 * mean(u1_chattering)``; constraints ``max(max_tilt_deg) <= 30`` and
``count(diverged) == 0``) on a shortened scenario: 3 s at dt = 2 ms, 4 members (masses 1.5-5 kg,
4 wind seeds, light turbulence), so that several seeds of both fit a session.

Both optimisers get the same evaluations: the tuning module's batched evaluator (one
``simulate()`` per generation), the same population and the same budget in simulations.

- DE: ``quadsim.experiments.tuning.run_tune`` exactly as ``quadsim tune`` runs it.
- CMA-ES: ``cma.CMAEvolutionStrategy`` in the unit box of the search coordinates (log10 for log
  bounds), x0 the box's centre, sigma0 = 0.3, the same population, bounds handled by ``cma``;
  constraints as a penalty (``1e3 + violation`` above any feasible value, which keeps the
  feasibility-first ranking DE's rules give).

The score is the best *feasible* objective found within the budget (lower is better), per seed.

Run::

    .venv/bin/python benchmarks/bench_tune_optimisers.py --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import numpy as np

from quadsim.experiments.tuning import TuneSpec, build_tune, run_tune
from quadsim.experiments.tuning.evaluate import Evaluator
from quadsim.schema import scenario_from_dict


def plan(seed: int, population: int, budget: int, members: int):
    base = scenario_from_dict(
        {
            "name": "bench_opt",
            "duration": 3.0,
            "dt": 0.002,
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
        name=f"opt-{seed}",
        params={
            "beta": "linear(0.05, 0.95)",
            "lambda": "log(0.5, 50)",
            "eta": "log(0.5, 100)",
            "k": "log(0.05, 20)",
        },
        objective="mean(z_itae) + 0.05 * mean(u1_chattering)",
        constraints=["max(max_tilt_deg) <= 30", "count(diverged) == 0"],
        robustness={
            "params": {"mass": "uniform(1.5, 5)", "seed": f"range(0, {members})"},
            "mode": "zip",
            "samples": members,
            "seed": 1,
        },
        population=population,
        budget=budget,
        seed=seed,
        tol=0.0,
    )
    return build_tune(spec, base)


def run_de(p, folder: Path) -> float:
    result = run_tune(p, folder, plot=False)
    return math.inf if result.best is None else result.best["objective_search"]


def run_cma(p, folder: Path, seed: int) -> float:
    import cma

    evaluator = Evaluator(p, folder, 2 * 1024**3, None)
    lows, highs = np.array([q.search_bounds for q in p.parameters]).T
    es = cma.CMAEvolutionStrategy(
        np.full(len(lows), 0.5),
        0.3,
        {
            "bounds": [0.0, 1.0],
            "popsize": p.spec.population,
            "seed": seed + 1,  # cma treats 0 as "random"
            "verbose": -9,
            "maxfevals": p.generations * p.spec.population,
        },
    )
    best = math.inf
    for _ in range(p.generations):
        unit = es.ask()
        U = lows + (highs - lows) * np.array(unit)
        values = evaluator.evaluate(U)
        fitness = []
        for e in values:
            feasible = bool(np.all(e.violations == 0))
            if feasible:
                best = min(best, e.objective)
                fitness.append(e.objective)
            else:
                fitness.append(1e3 + float(np.minimum(e.violations, 1e6).sum()))
        es.tell(unit, fitness)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--population", type=int, default=16)
    parser.add_argument("--generations", type=int, default=15)
    parser.add_argument("--members", type=int, default=4)
    args = parser.parse_args()
    budget = args.population * args.members * args.generations
    print(
        f"FOSMC, 4 parameters, population {args.population} x {args.members} members, "
        f"{args.generations} generations = {budget} simulations per run"
    )
    print("seed   DE best     CMA-ES best")
    rows = []
    for seed in args.seeds:
        with tempfile.TemporaryDirectory() as tmp:
            p = plan(seed, args.population, budget, args.members)
            de = run_de(p, Path(tmp) / "de")
            es = run_cma(p, Path(tmp) / "cma", seed)
        rows.append((de, es))
        print(f"{seed:4d}   {de:9.5f}   {es:9.5f}")
    de, es = np.array(rows).T
    wins = int(np.sum(es < de))
    print(f"mean   {de.mean():9.5f}   {es.mean():9.5f}   (CMA-ES better on {wins} of {len(de)})")


if __name__ == "__main__":
    main()
