"""What the docs quote, the command that measures it, and the results file it writes.

A *source* is one study, run or benchmark that README.md or docs/ quotes. Measuring it runs
its command exactly as a reader would (``quadsim run``, ``quadsim sweep``, ``quadsim tune``
or ``python benchmarks/<script>.py``, in a subprocess, into a temporary folder) and writes
``docs/results/<name>.json``::

    {"name": ..., "command": "quadsim sweep scenarios/sweeps/beta_sensitivity.yaml",
     "commit": "<git commit of the checkout>", "date": "YYYY-MM-DD",
     "machine": {"cpu": ..., "cores": ..., "load_average": [start, end]},
     "deterministic": true, "figures": {...}}

``figures`` holds the numbers (floats as Python's shortest round-trip repr, NaN as null), and
for a benchmark the timings, which depend on the machine and its load and are labelled with
them, never checked. A *deterministic* source gives the same figures on every run of the same
code on this machine kind: ``check`` re-measures those and fails when a generated table
would change.
"""

from __future__ import annotations

import glob
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "results"

__all__ = ["RESULTS", "ROOT", "SOURCES", "Source", "load_results", "measure"]


@dataclass(frozen=True)
class Source:
    """One measured thing the docs quote.

    Attributes
    ----------
    name : str
        Results file stem (``docs/results/<name>.json``) and the prefix of its tables.
    kind : str
        ``run`` (``quadsim run``), ``sweep`` (``quadsim sweep``), ``tune`` (``quadsim tune``
        of a study file) or ``script`` (a benchmark script that writes its own figures with
        ``--json PATH``).
    path : str
        The scenario, sweep or study file, or the script, relative to the repository root.
    deterministic : bool
        Its figures reproduce exactly on re-measurement (no timing, no unseeded draw).
    metrics : tuple of str
        For sweeps, the summary metrics kept in the results file (every metric of 400 points
        would be megabytes no page quotes); for runs, empty means every metric column.
    args : tuple of str
        Extra command-line arguments (part of the documented command).
    check_args : tuple of str
        Further arguments when ``check`` re-measures it (e.g. no figure written into docs/).
    """

    name: str
    kind: str
    path: str
    deterministic: bool = True
    metrics: tuple[str, ...] = ()
    args: tuple[str, ...] = field(default=())
    check_args: tuple[str, ...] = field(default=())

    @property
    def command(self) -> str:
        """The command a reader types from the repository root."""
        head = {
            "run": "quadsim run",
            "sweep": "quadsim sweep",
            "tune": "quadsim tune",
            "script": "python",
        }[self.kind]
        return " ".join([head, self.path, *self.args])

    @property
    def results_file(self) -> Path:
        return RESULTS / f"{self.name}.json"


_SWEEP_METRICS = (
    "z_ss_error_abs",
    "z_settling_time",
    "x_rmse",
    "u1_chattering",
    "z_overshoot_pct",
)

SOURCES: dict[str, Source] = {
    s.name: s
    for s in [
        Source("paper_square", "run", "scenarios/paper_square.yaml"),
        Source("paper_square_nominal", "run", "scenarios/paper_square_nominal.yaml"),
        Source("chattering_fosmc_vs_smc", "run", "scenarios/chattering_fosmc_vs_smc.yaml"),
        Source("all_controllers", "run", "scenarios/all_controllers.yaml"),
        Source("disturbance_rejection", "run", "scenarios/disturbance_rejection.yaml"),
        Source("fractional_baselines", "run", "scenarios/fractional_baselines.yaml"),
        Source("rotor_saturation", "run", "scenarios/rotor_saturation.yaml"),
        Source("all_controllers_sensors", "run", "scenarios/all_controllers_sensors.yaml"),
        Source("beta_sensitivity", "sweep", "scenarios/sweeps/beta_sensitivity.yaml",
               metrics=_SWEEP_METRICS),
        Source("mass_uncertainty", "sweep", "scenarios/sweeps/mass_uncertainty.yaml",
               metrics=_SWEEP_METRICS),
        Source("beta_mass_map", "sweep", "scenarios/studies/beta_mass_map.yaml",
               metrics=("z_ss_error_abs", "u1_chattering")),
        Source("monte_carlo_mass_wind", "sweep", "scenarios/studies/monte_carlo_mass_wind.yaml",
               metrics=("z_ss_error_abs", "u1_chattering")),
        Source("tuned_comparison", "tune", "scenarios/studies/tuned_comparison.yaml"),
        Source("memory_realisation", "script", "benchmarks/memory_realisation.py",
               check_args=("--no-figure",)),
        Source("oustaloup_accuracy", "script", "benchmarks/oustaloup_accuracy.py"),
        Source("bench_fractional", "script", "benchmarks/bench_fractional.py",
               deterministic=False, args=("--quick",)),
        Source("bench_closed_loop", "script", "benchmarks/bench_closed_loop.py",
               deterministic=False),
        Source("bench_online_metrics", "script", "benchmarks/bench_closed_loop.py",
               deterministic=False, args=("--targets",)),
        Source("floor_exact_memory", "script", "benchmarks/floor_exact_memory.py",
               deterministic=False),
        Source("bench_sweep_memory", "script", "benchmarks/bench_sweep_memory.py",
               deterministic=False, args=("--study",)),
        Source("bench_tune", "script", "benchmarks/bench_tune.py", deterministic=False),
        Source("bench_dask_sweep", "script", "benchmarks/bench_dask.py", deterministic=False),
        Source("bench_dask_tune", "script", "benchmarks/bench_dask.py", deterministic=False,
               args=("--tune",)),
        Source("bench_compile", "script", "benchmarks/bench_compile.py", deterministic=False,
               args=("--part", "targets")),
        Source("reader_scaling", "script", "benchmarks/reader_scaling.py", deterministic=False,
               args=("--repeats", "2")),
        Source("bench_sweep", "script", "benchmarks/bench_sweep.py", deterministic=False,
               args=("--points", "1000", "--duration", "20", "--dask")),
    ]
}  # fmt: skip


# -- the record around the figures -------------------------------------------------------------


def _git(*args: str) -> str:
    try:
        return subprocess.run(
            ["git", *args], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


#: What the figures depend on: a change here, uncommitted, marks the commit ``+dirty``.
CODE_PATHS = ("quadsim/", "configs/", "scenarios/", "benchmarks/", "examples/", "pyproject.toml")


def commit() -> str:
    """The checkout's commit, with ``+dirty`` when tracked code or inputs differ from it."""
    head = _git("rev-parse", "--short=12", "HEAD") or "unknown"
    changed = [
        line
        for line in _git("status", "--porcelain", "--untracked-files=no").splitlines()
        if line[3:].startswith(CODE_PATHS)
    ]
    return head + ("+dirty" if changed else "")


def machine() -> dict[str, Any]:
    """What the timings depend on: the CPU, the cores and the Python/numpy/numba versions."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba
    import numpy

    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "numba": numba.__version__,
    }


def clean(value: Any) -> Any:
    """JSON-safe figures: NaN and infinities as null, numpy scalars as Python numbers."""
    if isinstance(value, dict):
        return {str(k): clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [clean(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, str):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


# -- measuring ---------------------------------------------------------------------------------


def _quadsim(args: list[str], log: Callable[[str], None]) -> None:
    """Run the quadsim command line in a subprocess (as the documented command does)."""
    command = [sys.executable, "-m", "quadsim", *args]
    log("$ quadsim " + " ".join(args))
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    if done.returncode not in (0, 1):  # 1: the command ran and reports a failed check
        raise RuntimeError(f"quadsim {' '.join(args)} exited {done.returncode}:\n{done.stderr}")


def _folder(out: Path, stem: str) -> Path:
    found = sorted(glob.glob(str(out / f"{stem}-*")))
    if len(found) != 1:
        raise RuntimeError(f"expected one result folder {stem}-* in {out}, found {found}")
    return Path(found[0])


def _records(frame: Any, columns: list[str]) -> list[dict[str, Any]]:
    return clean(frame[columns].to_dict("records"))


def _measure_run(source: Source, out: Path, log: Callable[[str], None]) -> dict[str, Any]:
    import pandas as pd

    from quadsim.simulation.columns import metric_columns

    _quadsim(["run", source.path, "--out", str(out), "--quiet", *source.args], log)
    summary = pd.read_parquet(_folder(out, Path(source.path).stem) / "summary.parquet")
    metrics = list(source.metrics) or metric_columns(summary)
    return {
        "controllers": {
            str(row["controller"]): {"type": str(row["controller_type"])}
            | {m: row[m] for m in metrics}
            for row in clean(summary.to_dict("records"))
        }
    }


def _measure_sweep(source: Source, out: Path, log: Callable[[str], None]) -> dict[str, Any]:
    import pandas as pd

    from quadsim.simulation.columns import param_columns

    _quadsim(["sweep", source.path, "--out", str(out), "--quiet", *source.args], log)
    folder = _folder(out, Path(source.path).stem)
    summary = pd.read_parquet(folder / "summary.parquet")
    params = param_columns(summary)
    metrics = list(source.metrics)
    figures: dict[str, Any] = {
        "n_points": int(summary["point"].nunique()),
        "params": [p.removeprefix("param_") for p in params],
        "rows": _records(summary, ["point", *params, "controller", *metrics, "status"]),
    }
    statistics = pd.read_parquet(folder / "statistics.parquet")
    if statistics["n_runs"].max() > 1:
        keep = [c for c in statistics.columns if c != "metric_unit"]
        figures["statistics"] = _records(statistics[statistics.metric.isin(metrics)], keep)
        paired = pd.read_parquet(folder / "paired.parquet")
        figures["paired"] = _records(paired[paired.metric.isin(metrics)], list(paired.columns))
    return figures


def _measure_tune(source: Source, out: Path, log: Callable[[str], None]) -> dict[str, Any]:
    import pandas as pd

    from quadsim.experiments.study import load_study
    from quadsim.experiments.tuning import TuneSpec, build_tune, merge_spec
    from quadsim.experiments.tuning.plan import _members

    _quadsim(["tune", source.path, "--out", str(out), "--quiet", *source.args], log)
    spec, base = load_study(ROOT / source.path)
    table = pd.read_parquet(out / spec.name / "comparison.parquet")
    shared = TuneSpec.model_validate({**spec.tune, "params": {}})
    first, params = next(iter(spec.controllers.items()))
    plan = build_tune(
        TuneSpec.model_validate(
            {**merge_spec(shared, name="masses", controller=first).model_dump(), "params": params}
        ),
        base,
    )
    holdout, _ = _members(spec.holdout, plan.base)
    masses = {
        "tuning": [m.plant.mass for m in plan.members],
        "holdout": [m.plant.mass for m in holdout],
    }
    return {
        "objective": shared.objective,
        "constraints": list(shared.constraints),
        "budget": shared.budget,
        "population": shared.population,
        "seed": shared.seed,
        "member_masses": masses,
        "rows": clean(table.to_dict("records")),
    }


def _measure_script(
    source: Source, out: Path, log: Callable[[str], None], extra: tuple[str, ...] = ()
) -> dict[str, Any]:
    target = out / f"{source.name}.json"
    args = [source.path, *source.args, *extra, "--json", str(target)]
    log("$ python " + " ".join(args))
    command = [sys.executable, *args]
    done = subprocess.run(command, cwd=ROOT, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{source.command} exited {done.returncode}")
    return json.loads(target.read_text())


_MEASURE = {
    "run": _measure_run,
    "sweep": _measure_sweep,
    "tune": _measure_tune,
}


def measure(
    source: Source,
    into: Path = RESULTS,
    log: Callable[[str], None] = print,
    checking: bool = False,
    script_args: tuple[str, ...] = (),
) -> dict[str, Any]:
    """Run ``source``'s command and write its results file into ``into``; return the record.

    ``checking`` adds the source's ``check_args`` (a re-measurement writes nothing into the
    repository); ``script_args`` are more arguments of a script, recorded in its command
    (e.g. another checkout to measure beside this one).
    """
    started = time.time()
    load_start = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix=f"gendocs-{source.name}-") as tmp:
        if source.kind == "script":
            extra = (source.check_args if checking else ()) + tuple(script_args)
            figures = _measure_script(source, Path(tmp), log, extra)
        else:
            figures = _MEASURE[source.kind](source, Path(tmp), log)
    record = {
        "name": source.name,
        "command": " ".join([source.command, *script_args]),
        "commit": commit(),
        "date": time.strftime("%Y-%m-%d", time.gmtime()),
        "wall_time_s": round(time.time() - started, 1),
        "machine": machine() | {"load_average": [load_start, os.getloadavg()[0]]},
        "deterministic": source.deterministic,
        "figures": clean(figures),
    }
    into.mkdir(parents=True, exist_ok=True)
    path = into / f"{source.name}.json"
    path.write_text(json.dumps(record, indent=1, ensure_ascii=False) + "\n")
    log(f"wrote {path} ({record['wall_time_s']} s)")
    return record


def load_results(folder: Path = RESULTS) -> dict[str, dict[str, Any]]:
    """Every results file of ``folder``, by name."""
    return {p.stem: json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))}
