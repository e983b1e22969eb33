"""The sweep command: exit codes of bad specs, dry runs, and resuming after SIGKILL."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest
import yaml
from support import SWEEP_BASE as BASE
from typer.testing import CliRunner

from quadsim.cli.app import app
from quadsim.experiments.sweep import SweepSpec, expand
from quadsim.experiments.sweep_run import run_sweep
from quadsim.schema import scenario_from_dict


@pytest.fixture
def base_file(tmp_path):
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(BASE))
    return path


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["-p", "bta=1,2"], "bta"),
        (["-p", "beta=range(0.5,0.1,0.1)"], "empty"),
        (["-p", "beta=linspace(0.1,0.9"], "closing"),
        (["-p", "beta=0.1,0.2", "-p", "mass=2,3,4", "--mode", "zip"], "unequal lengths"),
        (["-p", "beta=0.5,1.5"], "beta=1.5"),
        (["-p", "beta"], "NAME=VALUES"),
        (["-p", "mass=2", "--max-memory", "lots"], "memory size"),
        (["-p", "mass=2", "--mode", "spiral"], "mode"),
        (["-p", "seed=0,1", "-p", "mass=uniform(3,5)", "--mode", "zip", "--samples", "3"], "zip"),
    ],
)
def test_bad_specs_exit_2_naming_the_problem(base_file, tmp_path, args, fragment):
    result = CliRunner().invoke(app, ["sweep", str(base_file), "-o", str(tmp_path / "o"), *args])
    assert result.exit_code == 2, result.output
    assert fragment in result.output
    assert "Traceback" not in result.output
    assert not (tmp_path / "o").exists()


def test_dry_run_prints_the_table_and_writes_nothing(base_file, tmp_path):
    out = tmp_path / "o"
    result = CliRunner().invoke(
        app,
        [
            "sweep",
            str(base_file),
            "-o",
            str(out),
            "-p",
            "beta=linspace(0.1,0.9,5)",
            "-p",
            "mass=2,4",
            "--dry-run",
        ],
    )
    assert result.exit_code == 0, result.output
    assert "10 points x controllers = 20 runs" in result.output
    assert "0.7" in result.output and not out.exists()


def test_sigkill_mid_sweep_then_rerun_equals_uninterrupted(base_file, tmp_path):
    params = ["-p", "beta=linspace(0.1,0.8,8)", "--chunk-points", "1"]
    out = tmp_path / "killed"
    command = [
        sys.executable,
        "-m",
        "quadsim",
        "sweep",
        str(base_file),
        "-o",
        str(out),
        "-q",
        *params,
    ]
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    proc = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    chunk_dir = None
    while time.monotonic() < deadline and proc.poll() is None:
        found = list(out.glob("*/chunks/chunk-00000.parquet"))
        if found:
            chunk_dir = found[0].parent
            break
        time.sleep(0.01)
    assert chunk_dir is not None, proc.stderr.read().decode() if proc.stderr else ""
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before = len(list(chunk_dir.glob("chunk-*.parquet")))
    assert 1 <= done_before < 8  # killed mid-way, not after the end
    assert not (chunk_dir.parent / "summary.parquet").exists()

    rerun = subprocess.run(command, env=env, capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    assert f"{8 - done_before} chunk(s) run, {done_before} reused" in rerun.stdout.replace(
        "\n", " "
    )
    resumed = pd.read_parquet(chunk_dir.parent / "summary.parquet")

    plan = expand(
        SweepSpec(name="short", params={"beta": "linspace(0.1,0.8,8)"}), scenario_from_dict(BASE)
    )
    reference = run_sweep(plan, tmp_path / "clean", max_points=1).summary
    assert not resumed.duplicated(["point", "controller"]).any()
    assert len(resumed) == 16
    pd.testing.assert_frame_equal(resumed, reference)


def test_replicates_write_statistics_and_print_the_headline(base_file, tmp_path):
    out = tmp_path / "o"
    result = CliRunner().invoke(
        app,
        [
            "sweep",
            str(base_file),
            "-o",
            str(out),
            "-q",
            "-p",
            "mass=3,4",
            "--replicates",
            "3",
            "--paired",
            "fosmc-fbl",
        ],  # fmt: skip
        env={"COLUMNS": "200"},
    )
    assert result.exit_code == 0, result.output
    assert "statistics over repeats" in result.output and "paired A - B" in result.output
    folder = next(out.iterdir())
    summary = pd.read_parquet(folder / "summary.parquet")
    stats = pd.read_parquet(folder / "statistics.parquet")
    pairs = pd.read_parquet(folder / "paired.parquet")
    assert len(summary) == 2 * 3 * 2  # masses x replicates x controllers
    assert set(stats["param_mass"]) == {3, 4} and set(stats["n_runs"]) == {3}
    assert set(pairs["pair"]) == {"fosmc-fbl"}
    # The table's mean is the mean over the three replicates of the summary.
    row = stats[
        (stats.param_mass == 4) & (stats.controller == "fosmc") & (stats.metric == "z_rmse")
    ]
    rows = summary[(summary.param_mass == 4) & (summary.controller == "fosmc")]
    assert row["mean"].item() == pytest.approx(rows["z_rmse"].mean())
    manifest = yaml.safe_load((folder / "manifest.json").read_text())
    assert manifest["statistics"]["by"] == ["param_mass"]
    assert {"statistics.parquet", "paired.parquet"} <= set(manifest["files"])


def test_unknown_paired_controller_exits_2(base_file, tmp_path):
    result = CliRunner().invoke(
        app,
        [
            "sweep",
            str(base_file),
            "-o",
            str(tmp_path / "o"),
            "-p",
            "mass=3,4",
            "--paired",
            "pid-fbl",
        ],
    )
    assert result.exit_code == 2 and "pid-fbl" in result.output
    assert not (tmp_path / "o").exists()


def test_the_printed_metrics_are_the_plotted_ones(base_file, tmp_path):
    """One list of sweep metrics: the tables the sweep prints and the figures plot draws."""
    import ast
    from pathlib import Path

    import quadsim
    from quadsim.results.plotting.figures import _chosen_metrics
    from quadsim.simulation.columns import SWEEP_METRICS

    package = Path(quadsim.__file__).parent
    defined = [
        str(path.relative_to(package))
        for path in package.rglob("*.py")
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, ast.Assign)
        and any(getattr(t, "id", None) == "SWEEP_METRICS" for t in node.targets)
    ]
    assert defined == ["simulation/columns.py"]
    out = tmp_path / "o"
    result = CliRunner().invoke(
        app, ["sweep", str(base_file), "-o", str(out), "-q", "-p", "mass=3,4"],
        env={"COLUMNS": "400"},
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    header = next(line for line in result.output.splitlines() if "point" in line and "┃" in line)
    printed = [cell.strip() for cell in header.split("┃") if cell.strip()]
    summary = pd.read_parquet(next(out.iterdir()) / "summary.parquet")
    assert printed == ["point", "mass", *SWEEP_METRICS]
    # the figures leave out a metric without any value (here the settling time)
    drawn = [m for m in SWEEP_METRICS if summary[m].notna().any()]
    assert _chosen_metrics(summary, None) == drawn and len(drawn) >= 5
