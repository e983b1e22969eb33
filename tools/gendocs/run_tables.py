"""Blocks of scenario runs and sweeps: the paper square, docs/extensions.md, the sweeps page."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from .tables import Results, block, num, one, rows_of, runs, sweep_rows, table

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


#: The scenario runs tabulated in docs/extensions.md, and the metrics of each table.
RUN_TABLES = {
    "all_controllers": ("z_ss_error_abs", "z_overshoot_pct", "z_settling_time",
                        "x_overshoot_pct", "x_settling_time", "u1_effort", "u1_chattering",
                        "u_theta_chattering"),
    "disturbance_rejection": ("z_ss_error_abs", "z_rmse", "z_iae", "u1_effort", "u1_chattering"),
    "fractional_baselines": ("z_ss_error_abs", "z_overshoot_pct", "z_settling_time",
                             "x_overshoot_pct", "x_settling_time", "u1_chattering",
                             "u_theta_chattering"),
    "rotor_saturation": ("rotor_saturation_fraction", "z_rise_time", "z_overshoot_pct",
                         "z_settling_time"),
    "all_controllers_sensors": ("z_ss_error_abs", "z_rmse", "x_rmse", "u1_chattering",
                                "u_theta_chattering"),
}  # fmt: skip

for _name, _metrics in RUN_TABLES.items():
    block(f"{_name}.table", _name)(
        lambda results, name=_name, metrics=_metrics: run_table(results, name, metrics)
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
