"""Evaluating candidates: each generation times the robustness set simulated in batches,
every batch stored before the optimiser sees it, and a cache that replays stored batches.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ...foundation.storage import write_parquet
from ...schema import Scenario
from ..chunks import plan_chunks, run_chunk
from ..launch import InProcess, Launcher
from ..objectives import aggregate_values
from .plan import TunePlan

__all__ = ["Evaluator", "TuneProgress", "fly_members", "generation_chunks"]


TuneProgress = Callable[[int, float], None]  # (simulations done, best feasible objective)


def _key(u: np.ndarray) -> bytes:
    return np.ascontiguousarray(u, dtype=np.float64).tobytes()


@dataclass
class Evaluated:
    """What the optimiser gets back for one candidate."""

    objective: float
    violations: np.ndarray  # one per constraint, then the implicit "objective is finite"


class Evaluator:
    """Evaluates candidates in batches, with a cache of what the folder already holds."""

    def __init__(
        self,
        plan: TunePlan,
        folder: Path,
        max_memory: int,
        progress: TuneProgress | None,
        max_sims: int | None = None,
        launcher: Launcher | None = None,
    ):
        self.plan, self.folder, self.max_memory = plan, folder, max_memory
        self.max_sims = max_sims
        self.launcher = launcher if launcher is not None else InProcess()
        self.progress = progress
        self.cache: dict[bytes, Evaluated] = {}
        self.candidates: list[dict[str, Any]] = []  # history rows, in evaluation order
        self.n_batches = 0
        self.sims = 0
        self.best = math.inf
        self.simulated_batches = 0
        self.wall_sim = 0.0
        self.generation = 0
        self._seen_2d = False
        self._load()

    # -- the stored batches
    def _batch_path(self, i: int) -> Path:
        return self.folder / "evaluations" / f"batch-{i:05d}.parquet"

    def _load(self) -> None:
        while self._batch_path(self.n_batches).exists():
            rows = pd.read_parquet(self._batch_path(self.n_batches))
            self._absorb(rows, self.n_batches)
            self.n_batches += 1

    def _absorb(self, rows: pd.DataFrame, batch: int) -> None:
        """Candidate rows (and cache entries) of one batch of member rows."""
        plan = self.plan
        ucols = [f"u_{i}" for i in range(len(plan.parameters))]
        aggregates = plan.aggregates
        # Columns taken out of the frame once, in (eval, member) order; one candidate's members
        # are then a slice of each (copied: the reductions see the arrays a group's own
        # columns were, so their sums round as they always did). Going through pandas group
        # by group cost about 5 ms a candidate (now 0.8 ms), the driver's largest share of a
        # generation.
        rows = rows.sort_values(["eval", "member"], kind="stable")
        evals = rows["eval"].to_numpy()
        starts = np.flatnonzero(np.r_[True, evals[1:] != evals[:-1]])
        ends = np.r_[starts[1:], len(evals)]
        U = rows[ucols].to_numpy(dtype=np.float64)
        generations = rows["generation"].to_numpy()
        columns = {a.metric: rows[a.metric].to_numpy() for a in aggregates}
        for start, end in zip(starts, ends, strict=True):
            u = U[start].copy()
            metrics = {name: column[start:end].copy() for name, column in columns.items()}
            values = aggregate_values(aggregates, metrics)
            values.update(plan.param_values(u).items())
            objective = plan.objective.value(values)
            checks = [c.evaluate(values) for c in plan.constraints]
            violations = np.array(
                [v for _, _, v in checks] + [0.0 if math.isfinite(objective) else math.inf]
            )
            feasible = bool(np.all(violations == 0))
            self.sims += int(end - start)
            if feasible and objective < self.best:
                self.best = objective
            row: dict[str, Any] = {
                "eval": int(evals[start]),
                "batch": batch,
                "generation": int(generations[start]),
                **{p.column: p.value(x) for p, x in zip(plan.parameters, u, strict=True)},
                "objective": objective,
                "feasible": feasible,
                "violation": float(violations.sum()),
            }
            for k, (c, (left, right, v)) in enumerate(zip(plan.constraints, checks, strict=True)):
                row[f"constraint_{k}"] = c.text
                row[f"constraint_{k}_left"] = left
                row[f"constraint_{k}_right"] = right
                row[f"constraint_{k}_violation"] = v
            for a in aggregates:
                row[a.text()] = values[a]
            row["sims"] = self.sims
            row["best_so_far"] = self.best
            row.update({c: float(x) for c, x in zip(ucols, u, strict=True)})
            self.candidates.append(row)
            self.cache[_key(u)] = Evaluated(objective, violations)

    # -- simulation
    def evaluate(self, U: np.ndarray) -> list[Evaluated]:
        """Values of candidates ``U`` (rows), simulating those not yet stored as one batch."""
        missing: dict[bytes, np.ndarray] = {}
        for u in U:
            key = _key(u)
            if key not in self.cache and key not in missing:
                missing[key] = np.array(u, dtype=np.float64)
        if missing:
            self._simulate(list(missing.values()))
        return [self.cache[_key(u)] for u in U]

    def _simulate(self, candidates: list[np.ndarray]) -> None:
        plan = self.plan
        start = time.perf_counter()
        first_eval = len(self.candidates)
        scenarios: list[Scenario] = []
        for u in candidates:
            scenarios += plan.scenarios(u)
        done0 = self.sims
        chunks = plan_chunks(scenarios, self.max_memory, self.max_sims)
        completed = 0

        def report(i: int) -> Callable[[int, int], None] | None:
            """In-process chunks report within the chunk (``k`` of ``n`` steps)."""
            progress = self.progress
            if progress is None:
                return None
            before, size = completed, len(chunks[i])
            return lambda k, n: progress(done0 + before + int(size * k / n), self.best)

        here = self.launcher.in_process
        jobs = {i: ([scenarios[k] for k in chunk],) for i, chunk in enumerate(chunks)}
        frames = []
        for i, (summary, _, _) in self.launcher.results(run_chunk, jobs, report):
            summary.index = chunks[i]
            frames.append(summary.drop(columns="backend"))
            completed += len(chunks[i])
            if self.progress is not None and not here:
                self.progress(done0 + completed, self.best)
        summary = pd.concat(frames).sort_index()
        m = plan.n_members
        front = pd.DataFrame(
            {
                "eval": np.repeat(np.arange(len(candidates)) + first_eval, m),
                "member": np.tile(np.arange(m), len(candidates)),
                "batch": self.n_batches,
                "generation": self.generation,
                **{
                    f"u_{i}": np.repeat([u[i] for u in candidates], m)
                    for i in range(len(plan.parameters))
                },
            }
        )
        rows = pd.concat(
            [front, summary.drop(columns=["run_index"]).reset_index(drop=True)], axis=1
        )
        write_parquet(rows, self._batch_path(self.n_batches))  # before the optimiser sees it
        self._absorb(rows, self.n_batches)
        self.n_batches += 1
        self.simulated_batches += 1
        self.wall_sim += time.perf_counter() - start
        if self.progress is not None:
            self.progress(self.sims, self.best)

    # -- the optimiser's callbacks (scipy's vectorized layout: x is (N, S) or (N,))
    def objective_fn(self, x: np.ndarray) -> np.ndarray:
        U = np.atleast_2d(x.T) if x.ndim == 2 else x[None, :]
        return np.array([e.objective for e in self.evaluate(U)])

    def violation_fn(self, x: np.ndarray) -> np.ndarray:
        if x.ndim == 2:
            if self._seen_2d:
                self.generation += 1
            self._seen_2d = True
            return np.array([e.violations for e in self.evaluate(x.T)]).T
        return self.evaluate(x[None, :])[0].violations


def fly_members(
    members: list[dict[str, Any]], controller: dict[str, Any], launcher: Launcher | None = None
) -> pd.DataFrame:
    """Summary rows of ``controller`` flying each member alone, in member order.

    One simulation per member, as ``quadsim run`` flies a scenario file, so the values are
    exactly those a user gets by running the member files with the controller. The flights
    are independent jobs on ``launcher`` (default this process).

    Parameters
    ----------
    members : list of dict
        Resolved member scenarios (their controllers are replaced).
    controller : dict
        A resolved controller mapping.
    """
    launcher = launcher if launcher is not None else InProcess()
    scenarios = [Scenario.model_validate({**m, "controllers": [controller]}) for m in members]
    jobs = {m: ([scenario],) for m, scenario in enumerate(scenarios)}
    rows = dict.fromkeys(range(len(scenarios)))
    for m, (summary, _, _) in launcher.results(run_chunk, jobs):
        rows[m] = summary.drop(columns="backend")
    return pd.concat([rows[m] for m in sorted(rows)], ignore_index=True)


def generation_chunks(plan: TunePlan, max_memory: int, max_sims: int | None = None) -> int:
    """How many chunks one generation of ``plan`` is simulated in.

    Every candidate flies the members with the same controller type, so a generation costs
    what ``population`` copies of the members cost (:func:`..chunks.plan_chunks`).
    """
    return len(plan_chunks(plan.members * plan.spec.population, max_memory, max_sims))
