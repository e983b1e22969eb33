"""Blocks of the benchmarks: timings, labelled with the machine and date, never checked."""

from __future__ import annotations

from typing import Any

from .tables import Results, block, measured_on, num, table

# -- benchmarks (timings: labelled with the machine, never checked) ----------------------------


def _percent(median: float, low: float, high: float) -> str:
    """A fraction's median and range, in per cent: ``82 % (66–89)``."""
    return f"{100 * median:.0f} % ({100 * low:.0f}–{100 * high:.0f})"


def _ratio(r: dict[str, float]) -> str:
    """:func:`_percent` of a results file's ``{"median", "min", "max"}``."""
    return _percent(r["median"], r["min"], r["max"])


#: The targets of the online-metrics benchmark against the floor: FBL's whole ``simulate()``
#: against its pd figure, FOSMC's against its proxy.
FBL_OF_PD, FOSMC_OF_PROXY = 0.5, 0.8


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


@block("bench_fractional.tables", "bench_fractional", timing=True)
def bench_fractional(results: Results) -> str:
    """The script's own tables, as it printed them (timings and exactness checks)."""
    record = results["bench_fractional"]
    parts = []
    for t in record["figures"]["tables"]:
        parts.append(f"**{t['title']}**\n\n" + table(t["header"], t["rows"]))
    return "\n\n".join(parts) + "\n\n" + measured_on(record)


@block("reader_scaling.table", "reader_scaling", timing=True)
def reader_scaling(results: Results) -> str:
    record = results["reader_scaling"]
    rows = [
        [
            f"{r['size'] // 1000} kB" if r["size"] < 10**6 else f"{r['size'] // 10**6} MB",
            f"{num(min(r['reader_s']), 2)}–{num(max(r['reader_s']), 2)}",
            f"{num(min(r['validate_s']), 2)}–{num(max(r['validate_s']), 2)}",
        ]
        for r in record["figures"]["sizes"]
    ]
    return (
        table(["token", "reader [s]", "quadsim validate [s]"], rows) + "\n\n" + measured_on(record)
    )


@block("bench_online_metrics.table", "bench_online_metrics", timing=True)
def bench_online_metrics(results: Results) -> str:
    record = results["bench_online_metrics"]
    f = record["figures"]
    floors = [x for x in (f.get("floor_before"), f.get("floor_after")) if x]
    rows = []
    for controller, floor_key, goal in (
        ("fbl_paper", "pd", FBL_OF_PD),
        ("fosmc_paper", "fosmc_proxy", FOSMC_OF_PROXY),
    ):
        m = f[f"{controller}_4096x500"]
        ratio = m["simulate_over_loop_throughput"]
        rows.append(
            [
                f"{controller}, 4096 × 500: whole `simulate()` / loop alone (throughput)",
                "≥ 85 %",
                _ratio(ratio),
            ]
        )
        rate = m["simulate_vehicle_steps_per_s"]
        of_floor = " / ".join(f"{100 * rate / x[floor_key]:.0f} %" for x in floors)
        floor_rates = " / ".join(num(x[floor_key], 3) for x in floors)
        rows.append(
            [
                f"{controller}, 4096 × 500: whole `simulate()` / the floor's {floor_key} figure",
                f"≥ {100 * goal:.0f} %",
                f"{of_floor} ({num(rate, 3)} against {floor_rates} vehicle-steps/s, the floor"
                " before / after)",
            ]
        )
    for controller in ("fbl_paper", "fosmc_paper"):
        ms = f[f"{controller}_1x500"]["simulate_ms"]
        rows.append(
            [
                f"{controller}, one vehicle × 500 steps, whole `simulate()`",
                "≤ 1.5 ms",
                f"{num(ms['median'], 3)} ms ({num(ms['min'], 3)}–{num(ms['max'], 3)})",
            ]
        )
    builds = [b["this"] for b in f["build_4096"]]
    walls = sorted(b["scenarios_from_dicts_s"] for b in builds)
    first = sorted(1e6 * b["fingerprint_first_s"] / 4096 for b in builds)
    rows.append(
        [
            "4096 scenarios from dicts (`scenarios_from_dicts`)",
            "≤ 0.2 s",
            " / ".join(f"{num(w, 3)} s" for w in walls)
            + f"; first fingerprints {' / '.join(num(x, 3) for x in first)} µs each",
        ]
    )
    fresh = sum(b["fingerprint_first_s"] for b in builds) / len(builds)
    return (
        table(["figure", "target", "measured (median and range of the repeats)"], rows)
        + "\n\nThe 4096-lane figures time `simulate()` on scenarios whose fingerprints the"
        + " warm-up has taken; the first `simulate()` of fresh scenarios also takes theirs (the"
        + f" last row), {num(fresh, 2)} s for 4096.\n\n"
        + measured_on(record)
    )


@block("floor_exact_memory.table", "floor_exact_memory", timing=True)
def floor_exact_memory(results: Results) -> str:
    record = results["floor_exact_memory"]
    f = record["figures"]
    rates = f["vehicle_steps_per_s"]
    rows = [
        ["the PD law, no memory (the floor's pd figure)", "–", num(rates["pd"], 3), "–"],
        ["eight 64-lag GL sums (the floor's fosmc_proxy figure)", "64", num(rates["proxy"], 3),
         "100 %"],
        ["eight exact GL sums, in order", f"{f['mean_lags_exact']:.0f}", num(rates["exact"], 3),
         _ratio(f["exact_over_proxy"])],
        ["eight exact GL sums, SIMD partial sums (as quadsim's)", f"{f['mean_lags_exact']:.0f}",
         num(rates["exact_simd"], 3), _ratio(f["exact_simd_over_proxy"])],
    ]  # fmt: skip
    # Per vehicle-step: the exact memory costs what exact_simd adds to pd. A simulate() whose
    # memoryless part costs T (FBL's whole simulate()) flies FOSMC in at least T + memory.
    pd, proxy, simd = (1.0 / rates[k] for k in ("pd", "proxy", "exact_simd"))
    memory = simd - pd
    at_target = proxy / (pd / FBL_OF_PD + memory)
    needed = pd / (proxy / FOSMC_OF_PROXY - memory)
    head = [f"bare loop, {f['lanes']} lanes × {f['steps']} steps, {f['threads']} threads",
            "lags per sum (mean)", "vehicle-steps/s", "of the proxy (median, range)"]  # fmt: skip
    return (
        table(head, rows)
        + "\n\nWith FBL's whole `simulate()` at its target,"
        + f" {100 * FBL_OF_PD:.0f} % of the pd figure, and the exact memory of this run, FOSMC's"
        + f" whole `simulate()` reaches at most {100 * at_target:.0f} % of the proxy;"
        + f" {100 * FOSMC_OF_PROXY:.0f} % would need FBL's whole `simulate()` at"
        + f" {100 * needed:.0f} % of the pd figure.\n\n"
        + measured_on(record)
    )


@block("bench_sweep_memory.table", "bench_sweep_memory", timing=True)
def bench_sweep_memory(results: Results) -> str:
    record = results["bench_sweep_memory"]
    f = record["figures"]
    rows = [
        [
            f"`quadsim sweep`, {s['points']} mass points × {s['duration_s']:g} s, {s['controller']}"
            f" ({s['method']})",
            s["dry_run"].replace("|", "\\|"),
            f"{num(s['wall_s'], 3)} s",
            f"{s['peak_rss_mib']} MiB",
        ]
        for s in f.get("mass_sweeps", [])
    ]
    study = f.get("monte_carlo_mass_wind", {})
    for side, label in (("this", ""), ("against", ", the `--against` checkout")):
        if side in study:
            s = study[side]
            rows.append(
                [
                    f"`quadsim sweep scenarios/studies/monte_carlo_mass_wind.yaml`{label}",
                    s["plan"].replace("|", "\\|") or "–",
                    f"{num(s['wall_s'], 3)} s",
                    f"{s['peak_rss_mib']} MiB",
                ]
            )
    text = table(["sweep (no time series)", "plan (`--dry-run`)", "wall", "peak RSS"], rows)
    if "statistics_rows_compared" in study:
        same = "identical" if study["statistics_identical"] else "not bitwise identical"
        text += (
            f"\n\nThe study's `statistics.parquet` against the `--against` checkout's: "
            f"{study['statistics_rows_compared']} rows in both, {same}, largest relative "
            f"difference {num(study['statistics_largest_relative_difference'], 2)}; "
            f"{study['statistics_rows_only_here']} rows only here (metrics the other lacks)."
        )
    return text + "\n\n" + measured_on(record)


def _spread(values: list[float]) -> str:
    """Median and range of fractions, in per cent."""
    if not values:
        return "–"
    ordered = sorted(values)
    return _percent(ordered[len(ordered) // 2], ordered[0], ordered[-1])


@block("bench_dask.table", "bench_dask_sweep", "bench_dask_tune", timing=True)
def bench_dask(results: Results) -> str:
    rows, labels = [], []
    for name in ("bench_dask_sweep", "bench_dask_tune"):
        record = results[name]
        f = record["figures"]
        rows.append(
            [
                f["job"],
                _spread(f["efficiency"]),
                _spread(f["pair_efficiency"]),
                _spread(f["dask_of_pair"]),
                _spread(f["cpu_ratio"]),
            ]
        )
        labels.append(measured_on(record))
    header = [
        "job",
        "efficiency T(local) / (2 T(dask))",
        "two processes T(local) / (2 T(pair))",
        "T(pair) / T(dask)",
        "CPU local / dask",
    ]
    return table(header, rows) + "\n\n" + "\n\n".join(labels)


@block("bench_compile.table", "bench_compile", timing=True)
def bench_compile(results: Results) -> str:
    record = results["bench_compile"]
    f = record["figures"]
    sides = [s for s in ("against", "this") if s in f]
    header = ["`quadsim run …`", "target", *(f"commit `{f[s]['commit']}`" for s in sides)]

    def cell(side: str, path: tuple[str, ...]) -> str:
        value: Any = f[side]
        for key in path:
            value = value[key]
        return f"{num(value['wall_s'], 3)} s (CPU {num(value['cpu_s'], 3)} s)"

    rows = []
    for scenario, target in (
        ("scenarios/paper_square.yaml", "≤ 15 s"),
        ("scenarios/os4_rotors_sensors.yaml", "≤ 20 s"),
    ):
        for state, goal in (("cold", target), ("warm", "no slower")):
            rows.append(
                [
                    f"`{scenario}`, {state}",
                    goal,
                    *(cell(s, ("runs", scenario, state)) for s in sides),
                ]
            )
    for state, label, goal in (
        ("cold", "cold", "–"),
        ("edited", "after editing the stsmc law", "≤ 5 s"),
        ("warm", "warm", "no slower"),
    ):
        rows.append(
            [
                f"`examples/plugins/stsmc_hover.yaml`, {label}",
                goal,
                *(cell(s, ("edit", state)) for s in sides),
            ]
        )
    return table(header, rows) + "\n\n" + measured_on(record)
