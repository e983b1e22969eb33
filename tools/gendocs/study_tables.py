"""Blocks of the studies: Monte Carlo, the beta x mass map, the tuned comparison, memory
realisation, and the band-limited operators against exact GL."""

from __future__ import annotations

import json
import statistics
from typing import Any

from .tables import Results, block, measured_on, num, one, rows_of, sweep_rows, table

# -- studies -----------------------------------------------------------------------------------


def _stats(results: Results, name: str, metric: str) -> dict[str, dict[str, Any]]:
    return {
        r["controller"]: r for r in results[name]["figures"]["statistics"] if r["metric"] == metric
    }


def _paired(results: Results, name: str, metric: str) -> dict[str, dict[str, Any]]:
    return {
        f"{r['a']} − {r['b']}": r
        for r in results[name]["figures"]["paired"]
        if r["metric"] == metric
    }


@block("monte_carlo_mass_wind.table", "monte_carlo_mass_wind")
def monte_carlo(results: Results) -> str:
    error = _stats(results, "monte_carlo_mass_wind", "z_ss_error_abs")
    chatter = _stats(results, "monte_carlo_mass_wind", "u1_chattering")
    out = [
        [
            c,
            f"{num(s['mean'])} ({num(s['ci_low'])}, {num(s['ci_high'])})",
            num(s["p5"], 2),
            num(s["p50"], 2),
            num(s["p95"], 2),
            num(chatter[c]["mean"]),
            f"{s['n']} of {s['n_runs']}",
        ]
        for c, s in error.items()
    ]
    return table(
        ["controller", "mean [m] (95 % CI)", "p5 [m]", "median [m]", "p95 [m]",
         "u1 chattering, mean [N/s]", "runs used"],
        out,
    )  # fmt: skip


@block("monte_carlo_mass_wind.paired", "monte_carlo_mass_wind")
def monte_carlo_paired(results: Results) -> str:
    out = []
    for metric, unit in (("z_ss_error_abs", "m"), ("u1_chattering", "N/s")):
        for pair, r in _paired(results, "monte_carlo_mass_wind", metric).items():
            out.append(
                [
                    pair,
                    f"{metric} [{unit}]",
                    f"{num(r['mean_diff'])} ({num(r['ci_low'])}, {num(r['ci_high'])})",
                    num(r["p_ttest"], 1),
                    num(r["p_wilcoxon"], 1),
                    f"{num(100 * r['fraction_a_lower'], 3)} %",
                ]
            )
    return table(
        ["A − B", "metric", "mean difference (95 % CI)", "p, paired t", "p, Wilcoxon",
         "draws with A < B"],
        out,
    )  # fmt: skip


_MAP_BETAS = (0.0, 0.3, 0.5, 0.7, 0.9)
_MAP_MASSES = (1.2, 2.0, 3.0, 4.0, 5.0)


@block("beta_mass_map.table", "beta_mass_map")
def beta_mass_map(results: Results) -> str:
    rows = sweep_rows(results, "beta_mass_map")
    out = []
    for beta in _MAP_BETAS:
        label = {0.0: "0 (classical SMC)", 0.5: "0.5 (preset)"}.get(beta, f"{beta:g}")
        out.append(
            [label]
            + [
                num(
                    one(rows, param_beta=beta, param_mass=m, controller="fosmc")["z_ss_error_abs"],
                    2,
                )
                for m in _MAP_MASSES
            ]
        )
    out.append(
        ["FBL (any β)"]
        + [
            num(rows_of(rows, param_mass=m, controller="fbl")[0]["z_ss_error_abs"], 2)
            for m in _MAP_MASSES
        ]
    )
    return table(["β \\ plant mass", *(f"{m:.1f} kg" for m in _MAP_MASSES)], out)


@block("beta_mass_map.fosmc_worse", "beta_mass_map", inline=True)
def beta_mass_map_worse(results: Results) -> str:
    rows = sweep_rows(results, "beta_mass_map")
    fosmc = rows_of(rows, controller="fosmc")
    worse = 0
    for r in fosmc:
        fbl = one(rows, point=r["point"], controller="fbl")
        worse += r["z_ss_error_abs"] > fbl["z_ss_error_abs"]
    return f"{worse} of {len(fosmc)}"


# -- the tuned comparison ----------------------------------------------------------------------


def _tuned_rows(results: Results, set_name: str) -> list[dict[str, Any]]:
    rows = [r for r in results["tuned_comparison"]["figures"]["rows"] if r["set"] == set_name]
    return sorted(rows, key=lambda r: (r["controller"], r["variant"]))


def _objective(row: dict[str, Any]) -> str:
    text = num(row["objective"], 4)
    if not row["feasible"]:
        text += f" (infeasible: tilt {num(row['max_tilt_deg'], 4)}°)"
    return (
        f"**{text}**" if row["variant"] == "tuned" and row["controller"] == "fosmc_paper" else text
    )


def _tuned_table(results: Results, set_name: str) -> str:
    out = [
        [
            r["controller"],
            r["variant"],
            _objective(r),
            num(r["altitude_error_m"], 3),
            num(r["z_overshoot_pct"], 3),
            num(r["u1_chattering"], 3),
            num(r["max_tilt_deg"], 4),
            str(int(r["diverged"])),
        ]
        for r in _tuned_rows(results, set_name)
    ]
    return table(
        ["controller", "variant", "objective", "altitude error [m]", "z overshoot [%]",
         "u1 chattering [N/s]", "max tilt [deg]", "diverged"],
        out,
    )  # fmt: skip


@block("tuned_comparison.holdout", "tuned_comparison")
def tuned_holdout(results: Results) -> str:
    return _tuned_table(results, "holdout")


@block("tuned_comparison.tuning", "tuned_comparison")
def tuned_tuning(results: Results) -> str:
    return _tuned_table(results, "tuning")


@block("tuned_comparison.values", "tuned_comparison")
def tuned_values(results: Results) -> str:
    lines = []
    for r in _tuned_rows(results, "tuning"):
        if r["variant"] != "tuned":
            continue

        values = json.loads(r["tuned"])
        text = ", ".join(f"{k} = {num(v, 4)}" for k, v in values.items())
        lines.append(f"- `{r['controller']}`: {text}")
    return "\n".join(lines)


def _tuned(results: Results, controller: str, variant: str = "tuned") -> dict[str, Any]:
    return one(_tuned_rows(results, "holdout"), controller=controller, variant=variant)


@block("tuned_comparison.fosmc_over_fbl", "tuned_comparison", inline=True)
def tuned_ratio(results: Results) -> str:
    ratio = _tuned(results, "fbl_paper")["objective"] / _tuned(results, "fosmc_paper")["objective"]
    return num(ratio, 2)


@block("tuned_comparison.masses", "tuned_comparison", inline=True)
def tuned_masses(results: Results) -> str:
    masses = results["tuned_comparison"]["figures"]["member_masses"]
    return (
        f"{num(statistics.fmean(masses['holdout']), 3)} kg held out against "
        f"{num(statistics.fmean(masses['tuning']), 3)} kg in the tuning set"
    )


# -- the memory-realisation study --------------------------------------------------------------


@block("memory_realisation.closed_loop", "memory_realisation")
def memory_closed_loop(results: Results) -> str:
    out = [
        [
            v["label"],
            num(v["z_ss_error_abs"], 2),
            num(v["z_overshoot_pct"], 3),
            num(v["u1_chattering"], 3),
            num(v["u_theta_chattering"], 3),
        ]
        for v in results["memory_realisation"]["figures"]["variants"]
    ]
    return table(
        ["method", "z ss error [m]", "z overshoot [%]", "u1 chattering [N/s]",
         "u_θ chattering [N m/s]"],
        out,
    )  # fmt: skip


@block("memory_realisation.cost", "memory_realisation", timing=True)
def memory_cost(results: Results) -> str:
    record = results["memory_realisation"]
    out = []
    for v in record["figures"]["variants"]:
        state = num(v["state_kb"], 2)
        if v.get("shared_kb"):
            state += f" (+{num(v['shared_kb'], 2)} shared)"
        out.append([v["label"], state, num(v["operator_us"], 2), num(v["closed_loop_us"], 2)])
    return (
        table(
            ["method", "state per lane [kB]", "operators [µs/step]", "closed loop [µs/step]"], out
        )
        + "\n\n"
        + measured_on(record)
    )


@block("tuned_comparison.ranking", "tuned_comparison", inline=True)
def tuned_ranking(results: Results) -> str:
    """The tuned controllers by held-out objective, best first (infeasible ones marked)."""
    tuned = [r for r in _tuned_rows(results, "holdout") if r["variant"] == "tuned"]
    tuned.sort(key=lambda r: r["objective"])
    return " < ".join(
        f"{r['controller']} {num(r['objective'], 3)}" + ("" if r["feasible"] else " (infeasible)")
        for r in tuned
    )


@block("tuned_comparison.wall_time", "tuned_comparison", inline=True, timing=True)
def tuned_wall_time(results: Results) -> str:
    record = results["tuned_comparison"]
    load = max(record["machine"]["load_average"])
    return (
        f"{num(record['wall_time_s'] / 60, 2)} min ({record['date']}, {record['machine']['cores']}"
        f" shared cores at a load average up to {load:.1f})"
    )


# -- the band-limited methods against exact GL (docs/fractional.md) ---------------------------


def _accuracy(results: Results, order: float) -> str:
    figures = results["oustaloup_accuracy"]["figures"]
    entry = next(e for e in figures["orders"] if e["order"] == order)
    rows = [["exact GL (largest value)", *(num(v, 4) for v in entry["scale"])]]
    rows += [
        [
            r["label"],
            *(f"{num(m, 3)} / {num(q, 3)}" for m, q in zip(r["max"], r["rms"], strict=True)),
        ]
        for r in entry["rows"]
    ]
    return table(["method", *figures["inputs"]], rows)


@block("oustaloup_accuracy.integral", "oustaloup_accuracy")
def accuracy_integral(results: Results) -> str:
    return _accuracy(results, -0.5)


@block("oustaloup_accuracy.derivative", "oustaloup_accuracy")
def accuracy_derivative(results: Results) -> str:
    return _accuracy(results, 0.5)
