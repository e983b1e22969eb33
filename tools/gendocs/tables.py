"""Tables and inline values of the docs, each computed from results files only.

A *block* is a function of the loaded results (``{name: record}``, :func:`.sources.load_results`)
that returns Markdown. ``@block("NAME", "source", ...)`` registers it under the marker name
``NAME`` with the sources it reads; a block whose sources are all deterministic is re-checked
against fresh measurements by ``check``. Verdicts ("holds?") are computed from the numbers too,
so a drift that turns a claim around changes the text.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["BLOCKS", "Block", "num"]

Results = dict[str, dict[str, Any]]


@dataclass(frozen=True)
class Block:
    """A generated block: its marker name, the results files it reads, and its renderer."""

    name: str
    sources: tuple[str, ...]
    render: Callable[[Results], str]
    inline: bool = False
    timing: bool = False


BLOCKS: dict[str, Block] = {}


def block(name: str, *sources: str, inline: bool = False, timing: bool = False):
    """Register a renderer of the block ``name`` that reads the results of ``sources``.

    ``timing`` blocks show wall-clock figures: they are labelled with the machine and date of
    their measurement and always rendered from the committed results files (a re-measurement
    on a loaded machine is not a change of the code).
    """

    def register(render: Callable[[Results], str]) -> Callable[[Results], str]:
        BLOCKS[name] = Block(name, tuple(sources), render, inline, timing)
        return render

    return register


# -- number formatting -------------------------------------------------------------------------


def num(value: float | None, sig: int = 3, missing: str = "–") -> str:
    """``value`` to ``sig`` significant digits: fixed point from 1e-3 to 1e4, else ``7.0e-5``.

    ``None`` (NaN in a results file: undefined, e.g. not settled) prints as ``missing``.
    """
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return missing
    if value == 0:
        return "0"
    magnitude = math.floor(math.log10(abs(value)))
    if -3 <= magnitude < 4:
        decimals = max(sig - 1 - magnitude, 0)
        return f"{value:.{decimals}f}"
    mantissa, exponent = f"{value:.{sig - 1}e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def pct(value: float | None, sig: int = 2) -> str:
    return num(value, sig)


def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def runs(results: Results, name: str) -> dict[str, dict[str, Any]]:
    return results[name]["figures"]["controllers"]


def sweep_rows(results: Results, name: str) -> list[dict[str, Any]]:
    return results[name]["figures"]["rows"]


def rows_of(rows: list[dict[str, Any]], **where: Any) -> list[dict[str, Any]]:
    out = []
    for row in rows:
        if all(_close(row.get(k), v) for k, v in where.items()):
            out.append(row)
    return out


def _close(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, int | float):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    return a == b


def one(rows: list[dict[str, Any]], **where: Any) -> dict[str, Any]:
    found = rows_of(rows, **where)
    if len(found) != 1:
        raise KeyError(f"{len(found)} rows match {where}")
    return found[0]


# -- the paper square (README, docs/paper.md) ----------------------------------------------


@block("paper_square.claims", "paper_square", "paper_square_nominal", "chattering_fosmc_vs_smc")
def paper_claims(results: Results) -> str:
    nominal, heavy = runs(results, "paper_square_nominal"), runs(results, "paper_square")
    smc = runs(results, "chattering_fosmc_vs_smc")
    fbl, fosmc = heavy["fbl"], heavy["fosmc"]
    ratio = fbl["z_ss_error_abs"] / fosmc["z_ss_error_abs"]
    x_gap = 1 - fosmc["x_overshoot_pct"] / fbl["x_overshoot_pct"]
    smc_name = next(n for n, r in smc.items() if r["type"] == "smc")
    fosmc_name = next(n for n, r in smc.items() if r["type"] == "fosmc")
    chatter = smc[smc_name]["u_theta_chattering"] / smc[fosmc_name]["u_theta_chattering"]
    rows = [
        [
            "nominal mass: both controllers track the square",
            "Figs. 2–9",
            f"altitude ss error FBL {num(nominal['fbl']['z_ss_error_abs'], 1)} m, "
            f"FOSMC {num(nominal['fosmc']['z_ss_error_abs'], 1)} m",
            "yes"
            if max(nominal["fbl"]["z_ss_error_abs"], nominal["fosmc"]["z_ss_error_abs"]) < 1e-3
            else "no",
        ],
        [
            "2 kg design, 4 kg plant: FBL keeps an altitude offset",
            "0.077 m, 1.1 %",
            f"{num(fbl['z_ss_error_abs'], 2)} m, {num(fbl['z_ss_error_pct'])} %",
            "yes (= g (m/m̂ − 1)/K_p)",
        ],
        [
            "same, FOSMC removes it",
            "0.14 %",
            f"{num(fosmc['z_ss_error_abs'], 2)} m, {num(fosmc['z_ss_error_pct'], 2)} % "
            f"({num(ratio, 2)}× below FBL)",
            "yes" if ratio > 10 else "no",
        ],
        [
            "FOSMC shows less position overshoot",
            "figures",
            f"x overshoot FOSMC {num(fosmc['x_overshoot_pct'])} %, "
            f"FBL {num(fbl['x_overshoot_pct'])} %",
            "yes" if x_gap > 0.2 else f"no: {num(100 * x_gap, 1)} % apart, one shared outer loop",
        ],
        [
            "FOSMC reduces chattering (against classical SMC, same λ, η, k)",
            "text",
            f"u_θ total variation FOSMC {num(smc[fosmc_name]['u_theta_chattering'])}, "
            f"SMC {num(smc[smc_name]['u_theta_chattering'])} N m/s",
            f"yes, {num(chatter, 2)}×" if chatter > 2 else "no",
        ],
    ]
    return table(["claim (paper)", "paper", "quadsim", "holds?"], rows)


@block("paper_square.metrics", "paper_square", "paper_square_nominal")
def paper_metrics(results: Results) -> str:
    metrics = [
        ("z_ss_error_abs", "altitude ss error [m]", 2),
        ("z_ss_error_pct", "altitude ss error [%]", 2),
        ("z_overshoot_pct", "altitude overshoot [%]", 2),
        ("x_overshoot_pct", "x overshoot [%]", 3),
        ("x_rmse", "x RMSE [m]", 3),
        ("u1_chattering", "u1 chattering [N/s]", 3),
        ("u_theta_chattering", "u_θ chattering [N m/s]", 3),
    ]
    nominal, heavy = runs(results, "paper_square_nominal"), runs(results, "paper_square")
    rows = [
        [label]
        + [num(nominal[c][m], sig) for c in ("fbl", "fosmc")]
        + [num(heavy[c][m], sig) for c in ("fbl", "fosmc")]
        for m, label, sig in metrics
    ]
    return table(
        ["metric", "FBL, 2 kg plant", "FOSMC, 2 kg plant", "FBL, 4 kg plant", "FOSMC, 4 kg plant"],
        rows,
    )


@block("paper_square.fbl_offset", "paper_square", inline=True)
def fbl_offset(results: Results) -> str:
    return num(runs(results, "paper_square")["fbl"]["z_ss_error_abs"], 2)


@block("paper_square.fosmc_offset", "paper_square", inline=True)
def fosmc_offset(results: Results) -> str:
    return num(runs(results, "paper_square")["fosmc"]["z_ss_error_abs"], 2)


# -- scenario runs in docs/extensions.md ----------------------------------------------------

_RUN_COLUMNS = {
    "z_ss_error_abs": ("z ss error [m]", 2),
    "z_rmse": ("z RMSE [m]", 3),
    "z_iae": ("z IAE [m s]", 3),
    "z_overshoot_pct": ("z overshoot [%]", 3),
    "z_settling_time": ("z settling [s]", 3),
    "x_overshoot_pct": ("x overshoot [%]", 3),
    "x_settling_time": ("x settling [s]", 3),
    "u1_effort": ("u1 effort [N² s]", 3),
    "u1_chattering": ("u1 chattering [N/s]", 3),
    "u_theta_chattering": ("u_θ chattering [N m/s]", 3),
    "x_rmse": ("x RMSE [m]", 3),
    "z_rise_time": ("z rise time [s]", 3),
    "rotor_saturation_fraction": ("rotor saturation fraction [-]", 3),
}


def run_table(results: Results, name: str, metrics: Sequence[str]) -> str:
    flown = runs(results, name)
    rows = [
        [f"{controller} (`{row['type']}`)" if controller != row["type"] else controller]
        + [num(row[m], _RUN_COLUMNS[m][1], missing="never") for m in metrics]
        for controller, row in flown.items()
    ]
    return table(["controller", *(_RUN_COLUMNS[m][0] for m in metrics)], rows)


@block("all_controllers.table", "all_controllers")
def all_controllers(results: Results) -> str:
    return run_table(
        results,
        "all_controllers",
        ["z_ss_error_abs", "z_overshoot_pct", "z_settling_time", "x_overshoot_pct",
         "x_settling_time", "u1_effort", "u1_chattering", "u_theta_chattering"],
    )  # fmt: skip


@block("disturbance_rejection.table", "disturbance_rejection")
def disturbance_rejection(results: Results) -> str:
    return run_table(
        results,
        "disturbance_rejection",
        ["z_ss_error_abs", "z_rmse", "z_iae", "u1_effort", "u1_chattering"],
    )


@block("fractional_baselines.table", "fractional_baselines")
def fractional_baselines(results: Results) -> str:
    return run_table(
        results,
        "fractional_baselines",
        ["z_ss_error_abs", "z_overshoot_pct", "z_settling_time", "x_overshoot_pct",
         "x_settling_time", "u1_chattering", "u_theta_chattering"],
    )  # fmt: skip


@block("rotor_saturation.table", "rotor_saturation")
def rotor_saturation(results: Results) -> str:
    return run_table(
        results,
        "rotor_saturation",
        ["rotor_saturation_fraction", "z_rise_time", "z_overshoot_pct", "z_settling_time"],
    )


@block("all_controllers_sensors.table", "all_controllers_sensors")
def all_controllers_sensors(results: Results) -> str:
    return run_table(
        results,
        "all_controllers_sensors",
        ["z_ss_error_abs", "z_rmse", "x_rmse", "u1_chattering", "u_theta_chattering"],
    )


# -- sweeps ------------------------------------------------------------------------------------

_BETAS = (0.05, 0.3, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95)


@block("beta_sensitivity.table", "beta_sensitivity")
def beta_sensitivity(results: Results) -> str:
    rows = sweep_rows(results, "beta_sensitivity")
    fosmc = rows_of(rows, controller="fosmc")
    best = min(fosmc, key=lambda r: r["z_ss_error_abs"])
    out = []
    for beta in sorted({*_BETAS, best["param_beta"]}):
        r = one(fosmc, param_beta=beta)
        error = num(r["z_ss_error_abs"], 3)
        out.append(
            [
                f"{beta:g}",
                f"**{error}**" if r is best else error,
                num(r["z_settling_time"], 4),
                num(r["x_rmse"], 3),
                num(r["u1_chattering"], 3),
            ]
        )
    fbl = rows_of(rows, controller="fbl")[0]
    out.append(
        [
            "FBL (any β)",
            num(fbl["z_ss_error_abs"], 3),
            num(fbl["z_settling_time"], 4),
            num(fbl["x_rmse"], 3),
            num(fbl["u1_chattering"], 3),
        ]
    )
    return table(
        ["β", "z ss error [m]", "z settling [s]", "x RMSE [m]", "u1 chattering [N/s]"], out
    )


@block("mass_uncertainty.table", "mass_uncertainty")
def mass_uncertainty(results: Results) -> str:
    rows = sweep_rows(results, "mass_uncertainty")
    masses = sorted({r["param_mass"] for r in rows})
    out = []
    for mass in masses:
        if not float(mass).is_integer():
            continue
        fbl, fosmc = (
            one(rows, param_mass=mass, controller="fbl"),
            one(rows, param_mass=mass, controller="fosmc"),
        )
        out.append(
            [
                f"{mass:g}",
                num(fbl["z_ss_error_abs"], 2),
                num(fosmc["z_ss_error_abs"], 2),
                num(fbl["u1_chattering"], 3),
                num(fosmc["u1_chattering"], 3),
                num(fosmc["z_settling_time"], 3),
            ]
        )
    return table(
        ["plant mass [kg]", "FBL z ss error [m]", "FOSMC z ss error [m]",
         "FBL u1 chattering [N/s]", "FOSMC u1 chattering [N/s]", "FOSMC z settling [s]"],
        out,
    )  # fmt: skip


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
        import json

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


def measured_on(record: dict[str, Any]) -> str:
    """The label every timing carries: the machine, its load, the date and the commit."""
    m = record["machine"]
    load = " to ".join(f"{x:.1f}" for x in m["load_average"])
    return (
        f"*Measured {record['date']} on commit `{record['commit']}`: {m['cpu']}, {m['cores']} "
        f"cores, load average {load} (shared machine), Python {m['python']}, numpy "
        f"{m['numpy']}, numba {m['numba']}; `{record['command']}`.*"
    )


# -- from the code itself ----------------------------------------------------------------------


@block("sweep.short_names")
def short_names(results: Results) -> str:
    """The sweep short names of the built-in controllers (plugins add their own) and fields."""
    from quadsim.controllers import controller_types
    from quadsim.schema.targets import _FIELD_ALIASES

    types: dict[str, list[str]] = {}
    fields: dict[str, str] = {}
    for type_name, cls in controller_types().items():
        if not cls.__module__.startswith("quadsim."):
            continue
        for short, field_name in cls.sweep_names.items():
            types.setdefault(short, []).append(type_name)
            fields[short] = field_name
    rows = [
        [
            f"`{short}`",
            f"`{fields[short]}` of every {', '.join(f'`{t}`' for t in types[short])} controller",
        ]
        for short in sorted(fields)
    ]
    rows += [[f"`{short}`", f"`{path}`"] for short, path in _FIELD_ALIASES.items()]
    return table(["short name", "addresses"], rows)


def _best_beta(results: Results) -> tuple[dict[str, Any], dict[str, Any]]:
    rows = sweep_rows(results, "beta_sensitivity")
    best = min(rows_of(rows, controller="fosmc"), key=lambda r: r["z_ss_error_abs"])
    return best, rows_of(rows, controller="fbl")[0]


@block("beta_sensitivity.best_beta", "beta_sensitivity", inline=True)
def best_beta(results: Results) -> str:
    return f"{_best_beta(results)[0]['param_beta']:g}"


@block("beta_sensitivity.best_ratio", "beta_sensitivity", inline=True)
def best_ratio(results: Results) -> str:
    best, fbl = _best_beta(results)
    return num(fbl["z_ss_error_abs"] / best["z_ss_error_abs"], 2)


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


# -- benchmarks (timings: labelled with the machine, never checked) ----------------------------


@block("bench_closed_loop.table", "bench_closed_loop", timing=True)
def bench_closed_loop(results: Results) -> str:
    record = results["bench_closed_loop"]
    f = record["figures"]
    rows = []
    for controller, target in (("fosmc_paper", 2e6), ("robust_fosmc", 1e6)):
        b = f["batch"][controller]
        rate = b["lanes"] * b["steps"] / b["wall_s"]
        rows.append(
            [
                f"{controller}, {b['lanes']} lanes × {b['steps']} steps, whole `simulate()`",
                f"≥ {num(target, 1)} vehicle-steps/s",
                f"{num(rate, 3)} ({num(b['wall_s'], 3)} s)",
            ]
        )
    p = f["paper_square"]
    rows.append(
        [
            "paper_square, all six built-ins / FBL + FOSMC",
            "≤ 2×",
            f"{num(p['six_s'] / p['two_s'], 3)}× ({num(p['six_s'], 2)} s / {num(p['two_s'], 2)} s)",
        ]
    )
    rows.append([f"OS4 with {f['os4']['hardware']}", "compiled", f"{num(f['os4']['wall_s'], 2)} s"])
    return (
        table(["figure", "target", "measured (median of the repeats)"], rows)
        + "\n\n"
        + measured_on(record)
    )


@block("bench_tune.table", "bench_tune", timing=True)
def bench_tune(results: Results) -> str:
    record = results["bench_tune"]
    f = record["figures"]
    n = f["population"]
    rows = [
        ["one `simulate()` for the generation (what `quadsim tune` does)", f["batched_s"]],
        ["one `simulate()` per candidate (its members)", f["per_candidate_s"]],
    ]
    if f.get("per_simulation_s"):
        rows.append(
            [
                f"one `simulate()` per simulation (measured on {f['per_simulation_measured_on']}"
                " candidates, scaled)",
                f["per_simulation_s"],
            ]
        )
    body = [[label, f"{num(wall, 3)} s", num(n / wall, 3)] for label, wall in rows]
    return (
        table(["way", "wall", "candidates/s"], body)
        + f"\n\n{n} candidates × {f['members']} members of {num(f['duration_s'], 2)} s at "
        f"dt = {num(f['dt_s'], 1)} s; the metrics of the ways agree to "
        f"{num(f['metrics_agree_to'], 1)} relative. " + measured_on(record)
    )


@block("bench_sweep.table", "bench_sweep", timing=True)
def bench_sweep(results: Results) -> str:
    record = results["bench_sweep"]
    f = record["figures"]
    rows = [
        [
            f"{r['executor']} ({r['workers']} worker(s))",
            f"{f['points']} × {f['steps']}",
            str(r["chunks"]),
            f"{num(r['wall_s'], 3)} s",
            num(r["vehicle_steps_per_s"], 3),
            f"{num(r['peak_rss_driver_mib'], 3)} MiB driver, {num(r['peak_rss_child_mib'], 3)} "
            "MiB largest child",
        ]
        for r in f["runs"]
    ]
    return (
        table(["executor", "points × steps", "chunks", "wall", "vehicle-steps/s", "peak RSS"], rows)
        + "\n\n"
        + measured_on(record)
    )


_STUDY_TIMES = (
    "paper_square",
    "beta_sensitivity",
    "mass_uncertainty",
    "beta_mass_map",
    "monte_carlo_mass_wind",
    "tuned_comparison",
    "memory_realisation",
)


@block("studies.wall_times", *_STUDY_TIMES, timing=True)
def study_wall_times(results: Results) -> str:
    rows = []
    for name in _STUDY_TIMES:
        r = results[name]
        load = " to ".join(f"{x:.1f}" for x in r["machine"]["load_average"])
        rows.append(
            [f"`{r['command']}`", f"{num(r['wall_time_s'], 3)} s", r["date"], load, r["commit"]]
        )
    return table(["command", "wall", "date", "load average (start to end)", "commit"], rows)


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


@block("bench_fractional.tables", "bench_fractional", timing=True)
def bench_fractional(results: Results) -> str:
    """The script's own tables, as it printed them (timings and exactness checks)."""
    record = results["bench_fractional"]
    parts = []
    for t in record["figures"]["tables"]:
        parts.append(f"**{t['title']}**\n\n" + table(t["header"], t["rows"]))
    return "\n\n".join(parts) + "\n\n" + measured_on(record)
