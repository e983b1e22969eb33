"""The optimisers over an evaluator: differential evolution (scipy) and CMA-ES (``cma``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ...foundation.extras import require_extra
from .evaluate import Evaluator
from .plan import TunePlan

__all__ = []


def run_de(plan: TunePlan, evaluator: Evaluator) -> str:
    """Differential evolution over the plan's box; returns scipy's stopping message."""
    from scipy.optimize import NonlinearConstraint, differential_evolution
    from scipy.stats import qmc

    spec = plan.spec
    bounds = [p.search_bounds for p in plan.parameters]
    lows, highs = np.array(bounds).T
    init = lows + (highs - lows) * qmc.LatinHypercube(
        d=len(bounds), rng=np.random.default_rng(spec.seed)
    ).random(spec.population)
    n_constraints = len(plan.constraints) + 1
    constraint = NonlinearConstraint(evaluator.violation_fn, -np.inf, np.zeros(n_constraints))
    outcome = differential_evolution(
        evaluator.objective_fn,
        bounds,
        strategy="best1bin",
        maxiter=plan.generations - 1,
        popsize=1,  # the population is init's
        init=init,
        tol=spec.tol,
        mutation=spec.mutation,
        recombination=spec.recombination,
        rng=spec.seed,
        polish=False,
        updating="deferred",
        vectorized=True,
        constraints=constraint,
    )
    return str(outcome.message)


class _GlobalRandomState:
    """numpy's global random state, kept apart for ``cma`` (which draws from it).

    ``cma`` seeds and samples numpy's global generator; swapping its own state in around each
    call keeps its draws independent of anything else in the process that uses the global
    generator, so a replay asks for the same vectors.
    """

    def __init__(self) -> None:
        self.state: Any = None

    def __enter__(self) -> None:
        self.outer = np.random.get_state()  # noqa: NPY002 (cma uses the legacy generator)
        if self.state is not None:
            np.random.set_state(self.state)  # noqa: NPY002

    def __exit__(self, *exc: object) -> None:
        self.state = np.random.get_state()  # noqa: NPY002
        np.random.set_state(self.outer)  # noqa: NPY002


def run_cma(plan: TunePlan, evaluator: Evaluator) -> str:
    """CMA-ES (the ``cma`` package) in the unit box of the search coordinates.

    x0 is the box's centre and ``sigma0`` a fraction of its width; bounds are ``cma``'s. CMA-ES
    uses only the ranks of a generation, so the constraints rank as DE's rules do: a feasible
    candidate by its objective, any infeasible one after every feasible one of its generation,
    by its total violation.
    """
    require_extra("cma", "quadsim tune (optimizer: cma)")
    import cma

    spec = plan.spec
    lows, highs = np.array([p.search_bounds for p in plan.parameters]).T
    rng = _GlobalRandomState()
    options = {
        "bounds": [0.0, 1.0],
        "popsize": spec.population,
        "seed": spec.seed + 1,  # cma reads 0 as "draw a seed"
        "verbose": -9,
    }
    with rng:
        es = cma.CMAEvolutionStrategy(np.full(len(lows), 0.5), spec.sigma0, options)
    for g in range(plan.generations):
        with rng:
            unit = es.ask()
        evaluator.generation = g
        values = evaluator.evaluate(lows + (highs - lows) * np.array(unit))
        feasible = [bool(np.all(e.violations == 0)) for e in values]
        ceiling = max([e.objective for e, f in zip(values, feasible, strict=True) if f] + [0.0])
        fitness = [
            e.objective if f else abs(ceiling) + 1.0 + float(np.minimum(e.violations, 1e300).sum())
            for e, f in zip(values, feasible, strict=True)
        ]
        with rng:
            es.tell(unit, fitness)
        if es.stop():
            return f"cma stopped: {dict(es.stop())}"
    return f"budget: {plan.generations} generations"
