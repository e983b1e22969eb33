"""Helpers shared by the tests: short scenarios, result tables and the command runner."""

from __future__ import annotations

import contextlib
import copy
import json
import os
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd
import yaml
from typer.testing import CliRunner

from quadsim.cli.app import app
from quadsim.gate.baseline import update_baseline
from quadsim.plant.model import INPUT_NAMES, STATE_NAMES
from quadsim.schema import Scenario, scenario_from_dict

#: The repository's root folder.
ROOT = Path(__file__).resolve().parents[1]
#: Broken scenario files, each refused with one message (tests/schema/test_bad_scenarios.py).
BAD_SCENARIOS = Path(__file__).resolve().parent / "bad_scenarios"

#: A level hover at 2 m with a small step in x and z at 0.2 s; 2 s at 500 Hz (1000 steps).
SHORT_HOVER: dict[str, Any] = {
    "name": "short_hover",
    "duration": 2.0,
    "dt": 0.002,
    "vehicle": "paper_2kg",
    "trajectory": {
        "type": "hover",
        "position": [0.0, 0.0, 2.0],
        "step": {"time": 0.2, "position": [0.5, 0.0, 2.5], "transition_time": 0.5},
    },
    "controllers": ["fbl_paper", "fosmc_paper", "smc_classical"],
}


def make_scenario(base: dict[str, Any] | None = None, **overrides: Any) -> Scenario:
    """A validated scenario: ``base`` (default :data:`SHORT_HOVER`) with top-level overrides."""
    data = copy.deepcopy(SHORT_HOVER if base is None else base)
    data.update(copy.deepcopy(overrides))
    return scenario_from_dict(data, source="<test>")


#: A short sweep base: hover with a step under the 2 kg -> 4 kg mismatch.
SWEEP_BASE: dict[str, Any] = {
    "name": "short",
    "duration": 1.5,
    "dt": 0.005,
    "vehicle": "paper_2kg",
    "plant": {"mass": 4.0},
    "trajectory": {
        "type": "hover",
        "position": [0.0, 0.0, 2.0],
        "step": {"time": 0.3, "position": [0.5, 0.0, 2.5], "transition_time": 0.4},
    },
    "disturbances": [
        {"kind": "step", "target": "force", "axis": "z", "t_start": 1.0, "magnitude": -2.0}
    ],
    "controllers": ["fbl_paper", "fosmc_paper"],
}


#: A tuning problem of a few short simulations: FBL's altitude Kp over two plant masses.
TUNE_BASE = {
    **SWEEP_BASE,
    "name": "kp_short",
    "duration": 1.0,
    "controllers": ["fbl_paper"],
    "disturbances": [],
}
TUNE_BLOCK = {
    "controller": "fbl",
    "params": {"kp.z": "log(30, 300)"},
    "objective": "mean(z_itae)",
    "robustness": {"params": {"mass": [3.0, 4.0]}},
    "population": 5,
    "budget": 30,
    "tol": 0.0,
}


#: A short run scenario for the command tests (YAML text).
CLI_SCENARIO = """\
name: cli_short
duration: 0.5
dt: 0.005
vehicle: paper_2kg
plant: {mass: 3.0}
trajectory:
  type: hover
  position: [0.0, 0.0, 2.0]
  step: {time: 0.1, position: [0.2, 0.0, 2.2], transition_time: 0.2}
wind: {constant: [1.0, 0.0, 0.0]}
controllers: [fbl_paper, fosmc_paper]
output: {decimation: 2}
"""

#: A short tuning file for the command tests: two generations of five candidates on two
#: members (the CLI_SCENARIO with a ``tune:`` block).
CLI_TUNE: dict[str, Any] = {
    **yaml.safe_load(CLI_SCENARIO),
    "name": "tune_short",
    "tune": {
        "controller": "fbl_paper",
        "params": {"kp.z": "log(30, 300)"},
        "objective": "mean(z_ss_error_abs)",
        "robustness": {"params": {"mass": "3, 4"}},
        "population": 5,
        "budget": 20,
    },
}

REQUIRED_SUMMARY = [
    "z_ss_error_abs", "z_ss_error_pct", "x_ss_error_abs", "y_ss_error_abs",
    *(f"{a}_{m}" for m in ("rmse", "iae", "itae", "overshoot_pct") for a in "xyz"),
    "z_settling_time", "u1_effort", "u1_chattering", "u_phi_chattering",
    "u_theta_chattering", "u_psi_chattering", "u_phi_effort", "u_theta_effort",
    "u_psi_effort", "max_tilt_deg", "diverged",
]  # fmt: skip
REQUIRED_TIMESERIES = [
    "run_id", "controller", "step", "t", *STATE_NAMES,
    "x_ref", "y_ref", "z_ref", "e_x", "e_y", "e_z", *INPUT_NAMES,
    "wind_x", "wind_y", "wind_z",
]  # fmt: skip


def invoke(*args: str):
    return CliRunner().invoke(app, list(args))


def summary_frame(**overrides: float) -> pd.DataFrame:
    """Two scenarios x two controllers with round-number metrics."""
    rows = []
    for scenario, scale in (("hover4", 1.0), ("square4", 2.0)):
        for ctrl, err in (("fbl", 1.4), ("fosmc", 0.1)):
            rows.append(
                {
                    "run_id": f"{scenario}-0",
                    "scenario": scenario,
                    "controller": ctrl,
                    "controller_type": ctrl,
                    "design_mass": 2.0,
                    "plant_mass": 4.0,
                    "z_ss_error_pct": err * scale,
                    "x_overshoot_pct": (10.0 if ctrl == "fbl" else 8.0) * scale,
                    "z_rmse": 0.05 * scale,
                    "diverged": False,
                }
            )
    frame = pd.DataFrame(rows)
    for key, value in overrides.items():
        scenario, ctrl, metric = key.split("__")
        mask = (frame.scenario == scenario) & (frame.controller == ctrl)
        frame.loc[mask, metric] = value
    return frame


def write_results(tmp_path: Path, frame: pd.DataFrame, name: str = "results") -> Path:
    """One results folder per scenario below ``tmp_path/name`` (as ``quadsim run`` writes)."""
    top = tmp_path / name
    for scenario, rows in frame.groupby("scenario"):
        folder = top / f"{scenario}-abc"
        folder.mkdir(parents=True)
        rows.to_parquet(folder / "summary.parquet", index=False)
    return top


def write_baseline(tmp_path: Path, frame: pd.DataFrame, rules=(), tol=None) -> Path:
    path = tmp_path / "baseline.json"
    path.write_text(
        json.dumps(
            {
                "format": "quadsim-baseline/1",
                "metrics": ["z_ss_error_pct", "x_overshoot_pct", "z_rmse", "diverged"],
                "tolerances": tol or {"default": {"abs": 1e-6, "rel": 0.02}},
                "rules": list(rules),
            }
        )
    )
    update_baseline(frame, path)
    return path


#: A run still going when a signal comes seconds after it started: 400 000 steps of 1 ms with
#: 100 RK4 substeps each, about 9 s here (without substeps the two controllers, one per
#: thread, took under 3 s, and a signal at 3 s could land after the run had ended).
LONG_RUN: dict[str, Any] = {
    **SWEEP_BASE,
    "name": "long",
    "duration": 400.0,
    "dt": 0.001,
    "substeps": 100,
}


def signal_when(
    command: list[str], wait: Callable[[subprocess.Popen], None], sig: int
) -> subprocess.CompletedProcess:
    """Start ``command``, call ``wait(proc)``, send it ``sig`` and collect its end."""
    proc = subprocess.Popen(
        command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ
    )
    try:
        wait(proc)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    return subprocess.CompletedProcess(command, proc.returncode, stdout, stderr)


def until(ready: Callable[[], bool], timeout: float = 120.0) -> Callable[[subprocess.Popen], None]:
    """A ``wait`` for :func:`signal_when`: until ``ready()`` (or the process ends, or timeout)."""

    def wait(proc: subprocess.Popen) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and proc.poll() is None and not ready():
            time.sleep(0.01)

    return wait


def install_plugin(site: Path, distribution: str, module: str, source: str | None,
                   entry_points: dict[str, str]) -> None:  # fmt: skip
    """Install a controller plugin into the folder ``site`` (to be put on ``PYTHONPATH``): the
    module ``module`` with ``source`` (None: a module found elsewhere on the path) and a
    distribution's metadata naming ``entry_points`` (label -> ``module:attribute``) in the
    group ``quadsim.controllers``, which is all ``importlib.metadata`` reads."""
    site.mkdir(parents=True, exist_ok=True)
    if source is not None:
        (site / f"{module}.py").write_text(source)
    info = site / f"{distribution.replace('-', '_')}-0.1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {distribution}\nVersion: 0.1.0\n")
    lines = "".join(f"{label} = {target}\n" for label, target in entry_points.items())
    (info / "entry_points.txt").write_text(f"[quadsim.controllers]\n{lines}")


@contextlib.contextmanager
def read_only_folder(path: Path):
    """A folder no file can be created in, for this user, removed after the block.

    An ordinary user gets a folder without write permission; root writes there anyway, so
    root gets a read-only tmpfs mount (EROFS), or where mounting is not allowed an immutable
    folder (``chattr +i``); the test is skipped if neither is possible.
    """
    import subprocess

    import pytest

    path.mkdir(parents=True)
    if os.geteuid() != 0:
        path.chmod(0o555)
        try:
            yield path
        finally:
            path.chmod(0o755)
        return
    mount = ["mount", "-t", "tmpfs", "-o", "ro,size=64k", "quadsim-test", str(path)]
    if subprocess.run(mount, capture_output=True).returncode == 0:
        try:
            yield path
        finally:
            subprocess.run(["umount", str(path)], capture_output=True)
        return
    if subprocess.run(["chattr", "+i", str(path)], capture_output=True).returncode == 0:
        try:
            yield path
        finally:
            subprocess.run(["chattr", "-i", str(path)], capture_output=True)
        return
    pytest.skip("running as root without mount or chattr: no folder is read-only for root")


def snapshot(root: Path) -> dict[str, tuple[int, int, bytes] | None]:
    """Every file (size, mtime, content) and folder (None) below ``root``, by relative path."""
    state: dict[str, tuple[int, int, bytes] | None] = {}
    for path in sorted(root.rglob("*")):
        key = str(path.relative_to(root))
        if path.is_dir() and not path.is_symlink():
            state[key] = None
        else:
            info = path.lstat()
            content = path.read_bytes() if path.is_file() else b""
            state[key] = (info.st_size, info.st_mtime_ns, content)
    return state
