"""Command-line interface: a thin typer layer over the library API of :mod:`quadsim`."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer
import yaml
from rich.console import Console
from rich.progress import (
    BarColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Table

from .. import __version__
from ..foundation.errors import ControllerError, InputError, ScenarioError
from ..simulation.columns import HEADLINE_METRICS, OPTIONAL_METRICS

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="quadsim: batch experiments for quadrotor control (FOSMC, FBL and baselines).",
)
console = Console()
err_console = Console(stderr=True, soft_wrap=True)


def progress_bar(*columns, quiet: bool) -> Progress:
    """A transient progress bar on stderr: name, bar, ``columns``, elapsed and remaining time."""
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        *columns,
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console,
        disable=quiet,
        transient=True,
    )


def _version(value: bool) -> None:
    if value:
        console.print(f"quadsim {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print version.")
    ] = False,
) -> None:
    """quadsim command line."""


def _fail(exc: InputError) -> None:
    err_console.print(exc.format(), markup=False, highlight=False)
    raise typer.Exit(code=2)


def _check_out(out: Path) -> None:
    """Refuse an unusable output folder before any work (not after simulating)."""
    from ..foundation.storage import check_output_folder

    try:
        check_output_folder(out)
    except InputError as exc:
        _fail(exc)


def _load(path: Path):
    from ..schema import load_scenario

    try:
        return load_scenario(path)
    except ScenarioError as exc:
        _fail(exc)


def _format(value) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if math.isnan(value):
            return "-"
        return f"{value:.4g}"
    return str(value)


def _values(summary, name: str) -> list:
    """Column ``name`` of a summary as Python values; ``summary`` is a frame or a dict of
    columns (:attr:`quadsim.simulation.batch.SimulationResult.summary_columns`)."""
    column = summary[name]
    return column.tolist() if hasattr(column, "tolist") else list(column)


def metrics_table(summary, title: str) -> Table:
    """Headline metrics, one column per controller (and run); ``summary`` as in
    :func:`_values`."""
    table = Table(title=title)
    table.add_column("metric")
    controllers, run_ids = _values(summary, "controller"), _values(summary, "run_id")
    labels = (
        controllers
        if len(set(run_ids)) == 1
        else [f"{c}@{r}" for c, r in zip(controllers, run_ids, strict=True)]
    )
    for label in labels:
        table.add_column(label, justify="right")
    for metric in HEADLINE_METRICS:
        if metric not in summary:
            continue
        values = _values(summary, metric)
        if metric in OPTIONAL_METRICS and all(v is None or v != v for v in values):  # all NaN
            continue
        table.add_row(metric, *(_format(v) for v in values))
    return table


#: At most this many diverged lanes are listed one by one.
MAX_DIVERGED_LISTED = 20

FAIL_ON_DIVERGENCE = typer.Option(
    "--fail-on-divergence", help="Exit 1 if any run diverged (results are written first)."
)


def report_divergence(summary, label, fail: bool) -> None:
    """List the diverged lanes with their divergence times; exit 1 if ``fail`` and any did.

    ``summary`` is as in :func:`_values`; ``label(row)`` names a row of it (a dict: scenario
    or sweep point, controller).
    """
    diverged = [bool(v) for v in _values(summary, "diverged")]
    rows = [i for i, d in enumerate(diverged) if d]
    if not rows:
        return
    console.print(f"[bold red]diverged[/]: {len(rows)} of {len(diverged)} run(s)")
    columns = {name: _values(summary, name) for name in summary.keys()}  # noqa: SIM118  (a frame's keys are its columns)
    for i in rows[:MAX_DIVERGED_LISTED]:
        row = {name: values[i] for name, values in columns.items()}
        t = _format(float(row.get("t_diverged", math.nan)))
        console.print(f"  {label(row)} at t = {t} s", markup=False)
    if len(rows) > MAX_DIVERGED_LISTED:
        console.print(
            f"  ... and {len(rows) - MAX_DIVERGED_LISTED} more (summary.parquet: diverged, "
            "t_diverged)"
        )
    if fail:
        raise typer.Exit(code=1)


#: ``--set`` of run and validate.
SetOption = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        "-s",
        help="PATH=VALUE override in the sweep target grammar, e.g. plant.mass=3.5, "
        "controllers.fosmc.beta=0.7, beta.z=0.6 (repeatable; validated like the file).",
    ),
]


def _load_with(path: Path, overrides: list[str] | None):
    """Load a scenario and apply ``--set`` overrides: (scenario, what was applied)."""
    from ..schema.overrides import apply_overrides

    spec = _load(path)
    try:
        return apply_overrides(spec, overrides or [], source=str(path))
    except ScenarioError as exc:
        _fail(exc)


@app.command()
def run(
    scenario: Annotated[Path, typer.Argument(help="Scenario YAML file.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("results"),
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    fail_on_divergence: Annotated[bool, FAIL_ON_DIVERGENCE] = False,
    overrides: SetOption = None,
) -> None:
    """Simulate every controller of SCENARIO and write Parquet results to OUT."""
    from ..results.folders import write_run
    from ..simulation.batch import simulate

    spec, applied = _load_with(scenario, overrides)
    _check_out(out)
    with progress_bar(TextColumn("{task.percentage:>5.1f}%"), quiet=quiet) as bar:
        task = bar.add_task(f"{spec.name}", total=spec.n_steps)
        try:
            result = simulate(spec, progress=lambda k, n: bar.update(task, completed=k))
        except ControllerError as exc:  # a controller's law breaks the contract
            _fail(exc)
        except ScenarioError as exc:  # a combination only the simulation can judge
            _fail(ScenarioError(str(scenario), exc.problems))
    folder = write_run(result, out, overrides=[o.record() for o in applied])
    console.print(
        metrics_table(
            result.summary_columns, f"{spec.name}  ({result.wall_time:.2f} s, {result.backend})"
        )
    )
    console.print(f"results: {folder}")
    report_divergence(
        result.summary_columns,
        lambda row: f"{spec.name} / {row['controller']}",
        fail_on_divergence,
    )


@app.command()
def validate(
    scenario: Annotated[Path, typer.Argument(help="Scenario YAML file.")],
    overrides: SetOption = None,
) -> None:
    """Check SCENARIO and print it fully resolved (presets expanded, defaults filled)."""
    spec, _ = _load_with(scenario, overrides)
    console.print(yaml.safe_dump(spec.resolved(), sort_keys=False), markup=False, end="")
    console.print(f"# valid: {spec.n_steps} steps, fingerprint {spec.fingerprint()}")


# --- compare / plot / report -------------------------------------------------------------


@app.command()
def compare(
    results: Annotated[Path, typer.Argument(help="Results folder, or a folder holding several.")],
    baseline: Annotated[
        Path | None, typer.Option("--baseline", "-b", help="Baseline JSON (values, rules).")
    ] = None,
    rule: Annotated[
        list[str] | None,
        typer.Option("--rule", "-r", help="Relation rule, e.g. 'fosmc.z_rmse <= fbl.z_rmse'."),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the outcome as JSON.")] = False,
    update: Annotated[
        bool, typer.Option("--update-baseline", help="Rewrite the baseline with these results.")
    ] = False,
) -> None:
    """Gate RESULTS on a baseline and relation rules: exit 0 pass, 1 fail, 2 bad input."""
    import json

    from ..foundation.errors import FieldProblem
    from ..gate.compare import CompareError, load_baseline, load_summaries, update_baseline
    from ..gate.compare import compare as run_compare

    try:
        summary = load_summaries(results)
        if update:
            if baseline is None:
                raise CompareError(
                    "--update-baseline", [FieldProblem("--baseline", "missing", "a file")]
                )
            written = update_baseline(summary, baseline)
            console.print(f"baseline written: {baseline} ({len(written.values)} case(s))")
            return
        base = load_baseline(baseline) if baseline is not None else None
        if base is None and not rule:
            raise CompareError(
                "compare", [FieldProblem("", "nothing to check", "--baseline and/or --rule")]
            )
        outcome = run_compare(summary, base, rule or [])
    except CompareError as exc:
        _fail(exc)
    if as_json:
        console.print_json(json.dumps(outcome.to_json()))
    else:
        _print_comparison(outcome)
    raise typer.Exit(code=0 if outcome.ok else 1)


def _print_comparison(outcome) -> None:
    moved = [c for c in outcome.tolerance_checks if not c["ok"]]
    if moved:
        table = Table(title="metrics beyond tolerance")
        for col in ("case", "controller", "metric", "baseline", "current", "allowed"):
            table.add_column(col, justify="right" if col in ("baseline", "current") else "left")
        for c in moved:
            allowed = f"±({_format(c['abs_tol'])} + {_format(c['rel_tol'])}·|b|)"
            table.add_row(
                c["case"],
                c["controller"],
                c["metric"],
                _format(c["baseline"]),
                _format(c["current"]),
                allowed,
            )
        console.print(table)
    if outcome.rule_checks:
        table = Table(title="relation rules")
        for col in ("rule", "case", "left", "right", "holds"):
            table.add_column(col, justify="right" if col in ("left", "right") else "left")
        for c in outcome.rule_checks:
            table.add_row(
                c["rule"],
                c["case"],
                _format(c["left"]),
                _format(c["right"]),
                "[green]yes[/]" if c["holds"] else "[red]NO[/]",
            )
        console.print(table)
    for m in outcome.missing:
        console.print(f"[red]missing[/]: {m['case']}/{m['controller']}: {m['problem']}")
    for n in outcome.new:
        console.print(f"new (not in baseline): {n['case']}/{n['controller']}")
    n_tol = len(outcome.tolerance_checks)
    verdict = "[green]PASS[/]" if outcome.ok else "[red]FAIL[/]"
    console.print(
        f"{verdict}: {n_tol - len(moved)}/{n_tol} metrics within tolerance, "
        f"{sum(c['holds'] for c in outcome.rule_checks)}/{len(outcome.rule_checks)} rules hold"
    )


@app.command()
def plot(
    results: Annotated[
        list[Path], typer.Argument(help="Results folder(s); two runs = exact vs uncertain mass.")
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder for the figures.")] = Path(
        "figures"
    ),
    formats: Annotated[
        str, typer.Option("--format", "-f", help="Comma-separated: png, svg, pdf.")
    ] = "png",
    dpi: Annotated[int, typer.Option("--dpi", help="Resolution of raster formats.")] = 100,
    metrics: Annotated[
        str | None,
        typer.Option(
            "--metrics",
            "-m",
            help="Comma-separated metrics of the sweep figures, or 'all' "
            "(default: z_ss_error_abs, z_rmse, z_settling_time, z_overshoot_pct, x_rmse, "
            "u1_chattering).",
        ),
    ] = None,
    name: Annotated[
        str | None,
        typer.Option("--name", help="Study name that prefixes the run figures' file names."),
    ] = None,
) -> None:
    """Plot publication figures from RESULTS: runs overlaid per controller, sweep statistics."""
    from ..gate.compare import CompareError

    try:
        from ..results.plotting import plot_results
    except ImportError as exc:  # matplotlib missing: a clear message, not a traceback
        err_console.print(f"quadsim plot needs matplotlib: {exc}")
        raise typer.Exit(code=2) from None
    _check_out(out)
    try:
        files = plot_results(
            results,
            out,
            formats=[f.strip() for f in formats.split(",")],
            dpi=dpi,
            metrics=[m.strip() for m in metrics.split(",") if m.strip()] if metrics else None,
            name=name,
        )
    except CompareError as exc:
        _fail(exc)
    for f in files:
        console.print(str(f))


@app.command()
def report(
    results: Annotated[list[Path], typer.Argument(help="Results folder(s) to report on.")],
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="HTML file (default RESULTS/report.html).")
    ] = None,
    metrics: Annotated[
        str | None,
        typer.Option("--metrics", "-m", help="Comma-separated metrics of the sweep figures."),
    ] = None,
) -> None:
    """Write one self-contained HTML report: what ran, metrics, statistics, figures, provenance."""
    from ..gate.compare import CompareError

    try:
        from ..results.report import write_report
    except ImportError as exc:
        err_console.print(f"quadsim report needs matplotlib: {exc}")
        raise typer.Exit(code=2) from None
    try:
        chosen = [m.strip() for m in metrics.split(",") if m.strip()] if metrics else None
        path = write_report(results, out, chosen)
    except CompareError as exc:
        _fail(exc)
    console.print(f"report: {path}")


# -- sweep ------------------------------------------------------------------------------------

#: Metrics of the final sweep table (all metric columns are in summary.parquet).
SWEEP_METRICS = ("z_ss_error_abs", "x_rmse", "z_settling_time", "u1_chattering")


@app.command()
def sweep(
    source: Annotated[
        Path, typer.Argument(help="Sweep file, or scenario file (with or without a sweep: block).")
    ],
    param: Annotated[
        list[str] | None,
        typer.Option(
            "--param",
            "-p",
            help="NAME=VALUES, e.g. beta=linspace(0.1,0.9,9), mass=2,3,4, mass=uniform(1,6).",
        ),
    ] = None,
    mode: Annotated[str | None, typer.Option(help="grid (cartesian, default) or zip.")] = None,
    samples: Annotated[int | None, typer.Option(help="Monte Carlo draws of distributions.")] = None,
    seed: Annotated[int | None, typer.Option(help="Seed of the draws.")] = None,
    lhs: Annotated[bool, typer.Option("--lhs", help="Latin hypercube draws.")] = False,
    replicates: Annotated[
        int | None,
        typer.Option(help="Seeds per point (s0..s0+N-1): every point sees the same N winds."),
    ] = None,
    sample_seeds: Annotated[
        bool, typer.Option("--sample-seeds", help="Monte Carlo: draw i flies seed s0 + i.")
    ] = False,
    paired: Annotated[
        list[str] | None,
        typer.Option(
            "--paired", help="Paired comparison A-B, e.g. fosmc-fbl (default: each vs the first)."
        ),
    ] = None,
    name: Annotated[str | None, typer.Option(help="Sweep name (output folder).")] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("results"),
    max_memory: Annotated[
        str, typer.Option(help="Memory budget of the chunks in flight, e.g. 2GiB.")
    ] = "2GiB",
    chunk_points: Annotated[
        int | None, typer.Option(help="At most this many points per chunk.")
    ] = None,
    executor: Annotated[str, typer.Option(help="local or dask.")] = "local",
    workers: Annotated[int, typer.Option(help="Local worker processes (1: in-process).")] = 1,
    scheduler: Annotated[str | None, typer.Option(help="Dask scheduler address.")] = None,
    scheduler_file: Annotated[str | None, typer.Option(help="Dask scheduler file.")] = None,
    timeseries: Annotated[
        bool, typer.Option("--timeseries", help="Also write decimated time series.")
    ] = False,
    decimation: Annotated[
        int | None, typer.Option(help="Time-series decimation (default: the scenario's).")
    ] = None,
    dry_run: Annotated[
        bool, typer.Option("--dry-run", help="Print the expanded points; write nothing.")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
    fail_on_divergence: Annotated[bool, FAIL_ON_DIVERGENCE] = False,
) -> None:
    """Run SOURCE over a grid, zip or random sample of parameter values, resumably."""
    import pandas as pd
    from rich.progress import ProgressColumn
    from rich.text import Text

    from ..experiments.sweep import (
        build_spec,
        chunk_plan_summary,
        expand,
        headline,
        parse_memory,
        parse_param_option,
        run_sweep,
    )

    _check_out(out)
    try:
        params = dict(parse_param_option(p) for p in param or [])
        spec, base = build_spec(
            source,
            params,
            mode=mode,
            samples=samples,
            seed=seed,
            lhs=lhs or None,
            name=name,
            replicates=replicates,
            sample_seeds=sample_seeds or None,
            paired=paired or None,
        )
        plan = expand(spec, base)
        budget = parse_memory(max_memory)
    except ScenarioError as exc:
        _fail(exc)
    except ValueError as exc:
        err_console.print(f"error: {exc}", markup=False)
        raise typer.Exit(code=2) from None
    if executor not in ("local", "dask"):
        err_console.print(f"error: unknown --executor {executor!r}; choose local or dask")
        raise typer.Exit(code=2)
    if dry_run:
        line = chunk_plan_summary(plan, budget // max(1, workers), chunk_points)
        table = Table(title=f"{spec.name}: {plan.n_points} points")
        for column in plan.points.columns:
            table.add_column(column, justify="right")
        shown = plan.points
        if plan.n_points > 40:  # first and last 20 points
            shown = pd.concat([plan.points.head(20), plan.points.tail(20)])
        for row in shown.itertuples(index=False):
            table.add_row(*(_format(v) for v in row))
        console.print(table)
        console.print(line)
        console.print(f"folder: {out / plan.folder_name()} (dry run: nothing written)")
        return

    class StepsPerSecond(ProgressColumn):
        def render(self, task) -> Text:
            elapsed = task.elapsed or 0.0
            steps = task.fields.get("steps", 0) - (task.fields.get("steps0") or 0)
            rate = steps / elapsed if elapsed > 0 else 0.0
            return Text(f"{rate:,.0f} vehicle-steps/s")

    with progress_bar(
        TextColumn("{task.completed:.0f}/{task.total:.0f} points"), StepsPerSecond(), quiet=quiet
    ) as bar:
        task = bar.add_task(spec.name, total=plan.n_points, steps=0, steps0=None)

        def progress(points: float, steps: int) -> None:
            fields = bar.tasks[task].fields
            if fields.get("steps0") is None:  # resumed work is not part of the rate
                bar.update(task, steps0=steps)
            bar.update(task, completed=points, steps=steps)

        try:
            result = run_sweep(
                plan,
                out,
                max_memory=budget,
                max_points=chunk_points,
                executor=executor,  # type: ignore[arg-type]
                workers=workers,
                scheduler=scheduler,
                scheduler_file=scheduler_file,
                timeseries=timeseries,
                decimation=decimation,
                progress=progress,
                # the plan that runs, which on resume is the manifest's done chunks + the rest
                announce=lambda text: err_console.print(text, markup=False, highlight=False),
            )
        except ScenarioError as exc:
            _fail(exc)
    metrics = [m for m in SWEEP_METRICS if m in result.summary]
    # One table per controller keeps the columns readable: the parameters, then the metrics.
    for controller, rows in headline(result.summary, metrics).groupby("controller", sort=False):
        view = Table(title=f"{spec.name} / {controller}: {plan.n_points} points")
        for column in rows.columns.drop("controller"):
            view.add_column(column.removeprefix("param_"), justify="right")
        for row in rows.drop(columns="controller").itertuples(index=False):
            view.add_row(*(_format(v) for v in row))
        console.print(view)
    statistics = result.extra.get("statistics")
    if statistics is not None:
        _print_statistics(spec.name, statistics, metrics)
    diverged = int(result.summary["diverged"].sum())
    console.print(
        f"{result.chunks_run} chunk(s) run, {result.chunks_reused} reused; "
        f"{diverged} diverged run(s); results: {result.folder}"
    )
    params = [c for c in result.summary.columns if c.startswith("param_")]

    def label(row: dict) -> str:
        values = ", ".join(f"{c.removeprefix('param_')}={_format(row[c])}" for c in params)
        return f"point {row['point']} ({values}) / {row['controller']}"

    report_divergence(result.summary, label, fail_on_divergence)


def _g(value: float) -> str:
    return "-" if value is None or math.isnan(value) else f"{value:.3g}"


def _interval(low: float, high: float) -> str:
    return "-" if math.isnan(low) else f"[{_g(low)}, {_g(high)}]"


def _metric_label(metric: str, unit: str) -> str:
    return f"{metric} [{unit}]" if unit and unit != "-" else metric


def _print_statistics(name: str, statistics, metrics) -> None:
    """The headline of statistics.parquet and paired.parquet, when points repeat."""
    from ..experiments.statistics import headline

    table, pairs = headline(statistics, metrics)
    if table.empty or table["n_runs"].max() < 2:
        return  # one run per group: the tables above are the whole story
    by = [c.removeprefix("param_") for c in statistics.by]
    view = Table(title=f"{name}: statistics over repeats (statistics.parquet)")
    columns = (*by, "controller", "metric", "n (div./NaN)", "mean", "95 % t CI", "p5 / p50 / p95")
    for column in columns:
        view.add_column(column, justify="right")
    for d in table.to_dict("records"):
        view.add_row(
            *(_format(d[c]) for c in statistics.by),
            str(d["controller"]),
            _metric_label(d["metric"], d["unit"]),
            f"{d['n']} ({d['n_diverged']}/{d['n_missing']})",
            _g(d["mean"]),
            _interval(d["ci_low"], d["ci_high"]),
            " / ".join(_g(d[f"p{q}"]) for q in (5, 50, 95)),
        )
    console.print(view)
    if pairs.empty:
        return
    view = Table(title=f"{name}: paired A - B on the same points (paired.parquet)")
    for column in (*by, "A - B", "metric", "n (excl.)", "mean diff", "95 % t CI"):
        view.add_column(column, justify="right")
    for column in ("p t / Wilcoxon", "A < B"):
        view.add_column(column, justify="right")
    for d in pairs.to_dict("records"):
        view.add_row(
            *(_format(d[c]) for c in statistics.by),
            f"{d['a']} - {d['b']}",
            _metric_label(d["metric"], d["unit"]),
            f"{d['n']} ({d['n_pairs'] - d['n']})",
            _g(d["mean_diff"]),
            _interval(d["ci_low"], d["ci_high"]),
            f"{_g(d['p_ttest'])} / {_g(d['p_wilcoxon'])}",
            "-" if math.isnan(d["fraction_a_lower"]) else f"{d['fraction_a_lower']:.0%}",
        )
    console.print(view)


# -- tune -------------------------------------------------------------------------------------


@app.command()
def tune(
    source: Annotated[
        Path, typer.Argument(help="Scenario file, or tuning file (with a tune: block).")
    ],
    controller: Annotated[
        str | None,
        typer.Option(help="Controller to tune: its name in the scenario, or a preset name."),
    ] = None,
    param: Annotated[
        list[str] | None,
        typer.Option(
            "--param", "-p", help="NAME=BOUNDS, e.g. kp.z=log(10,1000), beta=linear(0.1,0.95)."
        ),
    ] = None,
    objective: Annotated[
        str | None, typer.Option(help="To minimise, e.g. 'mean(z_itae) + mean(z_ise)'.")
    ] = None,
    constraint: Annotated[
        list[str] | None,
        typer.Option("--constraint", "-c", help="e.g. 'count(diverged) == 0'."),
    ] = None,
    robust: Annotated[
        list[str] | None,
        typer.Option(
            "--robust", "-r", help="Robustness set member parameter, e.g. mass=1.5,2,3,4,5."
        ),
    ] = None,
    robust_samples: Annotated[
        int | None, typer.Option(help="Draws of the robustness set's distributions.")
    ] = None,
    robust_seed: Annotated[int | None, typer.Option(help="Seed of those draws.")] = None,
    robust_mode: Annotated[str | None, typer.Option(help="grid or zip.")] = None,
    optimizer: Annotated[
        str | None, typer.Option(help="de (differential evolution) or cma (CMA-ES, cma extra).")
    ] = None,
    population: Annotated[int | None, typer.Option(help="Candidates per generation.")] = None,
    budget: Annotated[
        int | None, typer.Option(help="Simulations (candidates x members) at most.")
    ] = None,
    seed: Annotated[int | None, typer.Option(help="Seed of the optimiser.")] = None,
    tol: Annotated[
        float | None, typer.Option(help="DE convergence tolerance (0: whole budget).")
    ] = None,
    name: Annotated[str | None, typer.Option(help="Tuning name (output folder).")] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path("results"),
    max_memory: Annotated[
        str, typer.Option(help="Memory budget of one simulated batch, e.g. 2GiB.")
    ] = "2GiB",
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")] = False,
) -> None:
    """Tune a controller's gains over a robustness set (batched DE), resumably.

    A file with a study: block tunes several controllers alike and compares them on held-out
    members (scenarios/studies/tuned_comparison.yaml).
    """
    from ..experiments.study import load_study
    from ..experiments.sweep import parse_memory, parse_param_option
    from ..experiments.tuning import build_tune, load_tune, merge_spec, run_tune

    try:
        study = load_study(source)
        if study is not None:
            overrides = {"budget": budget, "population": population, "seed": seed, "tol": tol}
            overrides["optimizer"] = optimizer
            study[0].tune.update({k: v for k, v in overrides.items() if v is not None})
            _run_study(study, out, parse_memory(max_memory), quiet)
            return
        spec, base = load_tune(source)
        robustness = {}
        if robust:
            robustness["params"] = {
                **spec.robustness.params,
                **dict(parse_param_option(r) for r in robust),
            }
        for key, value in (("samples", robust_samples), ("seed", robust_seed)):
            if value is not None:
                robustness[key] = value
        if robust_mode is not None:
            robustness["mode"] = robust_mode
        spec = merge_spec(
            spec,
            controller=controller,
            params=dict(parse_param_option(p) for p in param or []) or None,
            objective=objective,
            constraints=list(constraint) if constraint else None,
            robustness=robustness or None,
            optimizer=optimizer,
            population=population,
            budget=budget,
            seed=seed,
            tol=tol,
            name=name,
        )
        plan = build_tune(spec, base)
        memory = parse_memory(max_memory)
    except ScenarioError as exc:
        _fail(exc)
    except ValueError as exc:
        err_console.print(f"error: {exc}", markup=False)
        raise typer.Exit(code=2) from None
    err_console.print(
        f"{spec.name}: {len(plan.parameters)} parameter(s), population {spec.population} x "
        f"{plan.n_members} member(s) = {plan.sims_per_generation} simulations per generation, "
        f"{plan.generations} generation(s) in a budget of {spec.budget}",
        markup=False,
        highlight=False,
    )
    with progress_bar(
        TextColumn("{task.completed:.0f}/{task.total:.0f} sims"),
        TextColumn("best {task.fields[best]}"),
        quiet=quiet,
    ) as bar:
        task = bar.add_task(spec.name, total=plan.generations * plan.sims_per_generation, best="-")

        def progress(done: int, best: float) -> None:
            bar.update(task, completed=done, best=_format(best) if math.isfinite(best) else "-")

        try:
            result = run_tune(plan, out, max_memory=memory, progress=progress)
        except ScenarioError as exc:
            _fail(exc)
    view = Table(title=f"{spec.name}: {plan.objective.text}")
    view.add_column("")
    view.add_column("value", justify="right")
    manifest = result.manifest
    view.add_row("evaluations", str(manifest["evaluations"]))
    view.add_row("simulations", f"{manifest['simulations']} ({result.replayed} from the folder)")
    view.add_row("stopped", str(manifest["stopped"]))
    if result.best is None:
        console.print(view)
        console.print(f"[red]no feasible candidate[/]; history: {result.folder}")
        raise typer.Exit(code=1)
    for key, value in result.best["values"].items():
        view.add_row(key, f"{value:.6g}")
    view.add_row("objective", f"{result.best['objective']:.6g}")
    for text, c in result.best["constraints"].items():
        view.add_row(text, f"{c['left']:.4g} (violation {c['violation']:.3g})")
    for text, value in result.best["aggregates"].items():
        view.add_row(text, _format(value))
    console.print(view)
    console.print(f"best: {result.folder / 'best.yaml'}; results: {result.folder}")


def _run_study(study, out: Path, memory: int, quiet: bool) -> None:
    from ..experiments.study import run_study

    spec, base = study
    with progress_bar(
        TextColumn("{task.completed:.0f}/{task.total:.0f} sims"),
        TextColumn("best {task.fields[best]}"),
        quiet=quiet,
    ) as bar:

        def progress(controller, plan):
            task = bar.add_task(
                controller, total=plan.generations * plan.sims_per_generation, best="-"
            )

            def update(done: int, best: float) -> None:
                shown = _format(best) if math.isfinite(best) else "-"
                bar.update(task, completed=done, best=shown)

            return update

        table = run_study(
            spec,
            base,
            out,
            progress=progress,
            announce=lambda line: err_console.print(line, markup=False, highlight=False),
            max_memory=memory,
        )
    view = Table(title=f"{spec.name}: preset vs tuned")
    columns = ["controller", "variant", "set", "objective", "altitude_error_m"]
    columns += ["z_overshoot_pct", "u1_chattering", "diverged"]
    for column in columns:
        view.add_column(column, justify="left" if column in columns[:3] else "right")
    for row in table.to_dict("records"):
        view.add_row(*(_format(row[c]) for c in columns))
    console.print(view)
    console.print(f"results: {out / spec.name} (comparison.md, comparison.parquet)")


if __name__ == "__main__":  # pragma: no cover
    app()
