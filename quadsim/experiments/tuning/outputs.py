"""What a tuning run leaves: the best candidate re-flown member by member, ``best.yaml``,
the member files, and the convergence figure.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from ...foundation.storage import write_text
from ...schema.overrides import header_lines
from ..launch import Launcher
from ..objectives import Param, aggregate_values
from .evaluate import fly_members
from .plan import TunePlan

__all__ = ["evaluate_preset", "score_summary"]


def best_candidate(plan: TunePlan, history: pd.DataFrame) -> dict[str, Any] | None:
    """The best feasible candidate of the history (first of equals), or None."""
    feasible = history[history["feasible"]]
    if feasible.empty:
        return None
    row = feasible.loc[feasible["objective"].idxmin()]
    values = {p.name: float(row[p.column]) for p in plan.parameters}
    controller = plan.controller_spec(values)
    controller["name"] = f"{controller['name']}_tuned"
    return {
        "eval": int(row["eval"]),
        "values": values,
        "objective_search": float(row["objective"]),
        "controller": controller,
    }


def evaluate_preset(
    plan: TunePlan, controller: dict[str, Any], launcher: Launcher | None = None
) -> dict[str, Any]:
    """Objective and constraints of ``controller`` over the members, one simulation each.

    Each member is simulated alone (:func:`~.evaluate.fly_members`), as ``quadsim run``
    simulates a scenario file, so the values are exactly those a user gets by running the
    member files with the preset.
    """
    return score_summary(plan, fly_members(plan.member_data, controller, launcher), controller)


def score_summary(
    plan: TunePlan, summary: pd.DataFrame, controller: dict[str, Any]
) -> dict[str, Any]:
    """Objective, constraint values and feasibility of ``controller``'s summary rows.

    ``summary`` holds one row per member, in member order; ``param(name)`` terms are read
    from ``controller`` (a resolved controller mapping, e.g. a preset file's).
    """
    metrics = {a.metric: summary[a.metric].to_numpy() for a in plan.aggregates}
    values = aggregate_values(plan.aggregates, metrics)
    values.update((Param(k), v) for k, v in plan.read_values(controller).items())
    objective = plan.objective.value(values)
    checks = {c.text: c.evaluate(values) for c in plan.constraints}
    return {
        "objective": objective,
        "feasible": bool(math.isfinite(objective) and all(v == 0 for _, _, v in checks.values())),
        "constraints": {
            t: {"left": a, "right": b, "violation": v} for t, (a, b, v) in checks.items()
        },
        "aggregates": {a.text(): values[a] for a in plan.aggregates},
    }


def write_best(plan: TunePlan, folder: Path, best: dict[str, Any]) -> None:
    controller = best["controller"]
    header = [
        f"# quadsim tune {plan.spec.name}: best feasible candidate (evaluation {best['eval']})",
        f"# objective {plan.objective.text} = {best['objective']!r}",
        f"#   over {plan.n_members} member(s) (members/member-*.yaml), one run each;",
        f"#   batched search value {best['objective_search']!r}",
    ]
    header += [
        f"# constraint {t}: violation {c['violation']!r}" for t, c in best["constraints"].items()
    ]
    header += [
        f"# tuned: {', '.join(f'{k} = {v!r}' for k, v in best['values'].items())}",
        "# A controller preset: list it in a scenario's controllers as the file's path.",
    ]
    overridden = header_lines(plan.overrides)
    if overridden:
        overridden.insert(0, "# Tuned on the base scenario with these command-line overrides:")
    header += overridden
    ordered = {"type": controller["type"], "name": controller["name"], **controller}
    text = "\n".join(header) + "\n" + yaml.safe_dump(ordered, sort_keys=False)
    write_text(text, folder / "best.yaml")
    for m, data in enumerate(plan.member_data):
        member = {**data, "name": f"{data['name']}-member-{m:03d}", "controllers": ["../best.yaml"]}
        values = plan.member_table.iloc[m].to_dict()
        note = ", ".join(
            f"{k.removeprefix('param_')}={v}" for k, v in values.items() if k != "member"
        )
        text = f"# member {m} of the robustness set of {plan.spec.name}: {note or 'the base'}\n"
        text += "".join(f"{line}\n" for line in overridden)
        write_text(
            text + yaml.safe_dump(member, sort_keys=False),
            folder / "members" / f"member-{m:03d}.yaml",
        )


def plot_convergence(history: pd.DataFrame, path: Path, plan: TunePlan) -> Path | None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    from ...foundation.storage import atomic_write

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=100)
    feasible = history[history["feasible"]]
    ax.scatter(
        feasible["sims"], feasible["objective"], s=6, alpha=0.35, color="0.5",
        label="feasible candidates",
    )  # fmt: skip
    best = history["best_so_far"].where(np.isfinite(history["best_so_far"]))
    ax.step(history["sims"], best, where="post", color="C0", label="best feasible so far")
    ax.set_xlabel("simulations (candidates x members)")
    ax.set_ylabel(plan.objective.text)
    finite = best.dropna()
    if len(finite):
        low = float(finite.min())
        high = float(np.nanpercentile(feasible["objective"], 90)) if len(feasible) else low
        high = max(high, float(finite.max()))
        if low > 0 and high / low > 20:
            ax.set_yscale("log")
            ax.set_ylim(low / 1.2, high * 1.2)
        else:
            pad = 0.05 * (high - low) or 0.05 * abs(low) or 1.0
            ax.set_ylim(low - pad, high + pad)
    ax.set_title(f"{plan.spec.name}: {plan.spec.optimizer}, population {plan.spec.population}")
    ax.legend(loc="upper right")
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png"))
    plt.close(fig)
    return path
