"""Memory of large sweeps without a time series: the chunk plan and the peak resident set.

Run::

    python benchmarks/bench_sweep_memory.py   # 4096 points x 60 s, FBL and FOSMC on soe
        [--points 4096] [--duration 60] [--study] [--against CHECKOUT] [--json PATH]

For each controller it writes a base scenario (hover step, design 2 kg, the plant mass swept
over ``linspace(1.5, 5, points)``, dt = 1 ms), prints what ``quadsim sweep --dry-run`` plans
under the default ``--max-memory`` (2 GiB), runs the sweep in a child process and reports its
wall time and peak resident set (``ru_maxrss`` of the child, from ``wait4``). ``--study`` also
runs ``scenarios/studies/monte_carlo_mass_wind.yaml`` (1000 draws x 3 controllers x 15 s);
with ``--against`` the study runs a second time with another checkout first on the Python
path (e.g. an export of ``main``), and its ``statistics.parquet`` is compared value for value.
``--json PATH`` writes every figure (``python -m tools.gendocs measure bench_sweep_memory``
records them with the machine, load, date and commit in docs/results/).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
QUADSIM = [sys.executable, "-m", "quadsim"]


def _base(controller: str, duration: float, method: str | None) -> str:
    fractional = f"fractional: {{method: {method}}}\n" if method else ""
    return (
        f"name: mass_{controller}\nduration: {duration}\ndt: 0.001\nvehicle: paper_2kg\n"
        "trajectory:\n  type: hover\n  position: [0.0, 0.0, 2.0]\n"
        "  step: {time: 2.0, position: [1.0, 0.0, 3.0], transition_time: 1.0}\n"
        f"controllers: [{controller}]\n{fractional}"
    )


def _run(args: list[str], env: dict | None = None) -> tuple[float, float, str]:
    """Wall time [s], peak resident set [MiB] and standard output of one child process.

    It runs in a scratch folder: ``python -m`` puts the working directory first on the path,
    where this checkout would shadow another one given on ``PYTHONPATH`` (``--against``).
    """
    start = time.perf_counter()
    env = dict(os.environ if env is None else env, COLUMNS="300")  # one line per message
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=env, cwd=tempfile.gettempdir())  # fmt: skip
    output = proc.stdout.read() if proc.stdout else ""
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} failed ({proc.returncode}):\n{output}")
    return wall, usage.ru_maxrss / 1024, output  # KiB -> MiB (Linux)


def mass_sweeps(points: int, duration: float) -> list[dict]:
    figures = []
    for controller, method in (("fbl_paper", None), ("fosmc_paper", "soe")):
        with tempfile.TemporaryDirectory() as folder:
            base = Path(folder) / "base.yaml"
            base.write_text(_base(controller, duration, method))
            param = ["--param", f"mass=linspace(1.5,5,{points})"]
            _, _, plan = _run([*QUADSIM, "sweep", str(base), *param, "--dry-run"])
            plan_line = next(line for line in plan.splitlines() if "chunk(s)" in line)
            wall, rss, _ = _run([*QUADSIM, "sweep", str(base), *param, "--quiet",
                                 "--out", str(Path(folder) / "out")])  # fmt: skip
        figure = {"controller": controller, "method": method or "partitioned (no operators)",
                  "points": points, "duration_s": duration, "dry_run": plan_line.strip(),
                  "wall_s": round(wall, 2), "peak_rss_mib": round(rss)}  # fmt: skip
        print(
            f"{controller} ({figure['method']}), {points} points x {duration:g} s: "
            f"{figure['dry_run']}; ran in {wall:.1f} s, peak RSS {rss:.0f} MiB (target <= 1024)"
        )
        figures.append(figure)
    return figures


def study(against: str | None) -> dict:
    import numpy as np
    import pandas as pd

    study_file = ROOT / "scenarios" / "studies" / "monte_carlo_mass_wind.yaml"
    out: dict = {}
    tables = {}
    for label, checkout in (("this", None), ("against", against)):
        if label == "against" and checkout is None:
            continue
        env = dict(os.environ)
        if checkout is not None:
            env["PYTHONPATH"] = str(checkout)
        probe = [sys.executable, "-c", "import quadsim; print(quadsim.__file__)"]
        measured = _run(probe, env)[2].strip()
        with tempfile.TemporaryDirectory() as folder:
            wall, rss, output = _run(
                [*QUADSIM, "sweep", str(study_file), "--quiet", "--out", folder], env
            )
            (result,) = Path(folder).glob("monte_carlo_mass_wind-*")
            tables[label] = pd.read_parquet(result / "statistics.parquet")
            plan_line = next((ln for ln in output.splitlines() if "chunk(s)" in ln), "")
        out[label] = {"quadsim": measured, "wall_s": round(wall, 1), "peak_rss_mib": round(rss),
                      "plan": plan_line.strip()}  # fmt: skip
        print(f"monte_carlo_mass_wind ({label}, {measured}): {wall:.1f} s, peak RSS {rss:.0f} MiB; "
              f"{plan_line.strip()}")  # fmt: skip
    if "against" in tables:
        a, b = tables["this"], tables["against"]
        # A row is named by the columns up to its metric's unit (the grouping, the controller,
        # the metric); the figures follow.
        keys = list(a.columns[: list(a.columns).index("unit") + 1])
        numeric = [c for c in a.select_dtypes("number").columns if c in b.columns and c not in keys]
        # The rows both versions have (a newer version may add metrics: more rows), by key.
        both = a.merge(b, on=keys, how="inner", suffixes=("", "_against"))
        x = both[numeric].to_numpy(dtype=float)
        y = both[[f"{c}_against" for c in numeric]].to_numpy(dtype=float)
        difference = np.abs(x - y)
        largest = float(np.nanmax(difference / np.abs(y).clip(min=1e-300), initial=0.0))
        # Identical: every number equal, NaN (undefined, e.g. not settled) at the same places.
        out["statistics_identical"] = bool(
            len(both) == len(b) and np.array_equal(x, y, equal_nan=True)
        )
        out["statistics_rows_compared"] = len(both)
        out["statistics_rows_only_here"] = len(a) - len(both)
        out["statistics_largest_relative_difference"] = largest
        print(f"statistics.parquet: {len(both)} rows in both, identical: "
              f"{out['statistics_identical']} (largest relative difference {largest:.1e}); "
              f"{len(a) - len(both)} rows only here")  # fmt: skip
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=4096)
    parser.add_argument("--duration", type=float, default=60.0, help="[s]")
    parser.add_argument("--study", action="store_true", help="also the Monte Carlo study")
    parser.add_argument("--against", default=None, help="another checkout for the study")
    parser.add_argument("--skip-sweeps", action="store_true", help="only the study")
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    args = parser.parse_args()
    report: dict = {"load_average_start": os.getloadavg()}
    if not args.skip_sweeps:
        report["mass_sweeps"] = mass_sweeps(args.points, args.duration)
    if args.study:
        report["monte_carlo_mass_wind"] = study(args.against)
    report["load_average_end"] = os.getloadavg()
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=1) + "\n")


if __name__ == "__main__":
    main()
