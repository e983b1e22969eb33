"""Resuming a sweep safely: changed options, one process per folder, what kills leave behind,
and worker processes that die with their parent."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from support import SWEEP_BASE as BASE
from typer.testing import CliRunner

from quadsim.cli.app import app
from quadsim.experiments.sweep import SweepSpec, expand
from quadsim.experiments.sweep_run import LOCK_FILE, SweepFolderError, run_sweep
from quadsim.foundation.storage import FolderLock
from quadsim.schema import scenario_from_dict

PARAMS = ["-p", "beta=0.3,0.5,0.7,0.9"]


@pytest.fixture
def base_file(tmp_path):
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(BASE))
    return path


def sweep(base_file, out, *args):
    """``quadsim sweep`` in this process; stdout and stderr together."""
    return CliRunner().invoke(app, ["sweep", str(base_file), "-o", str(out), "-q", *PARAMS, *args])


def folder_of(out: Path) -> Path:
    (folder,) = [p for p in out.iterdir() if p.is_dir()]
    return folder


# -- item 3: options that change outputs --------------------------------------------------------


@pytest.mark.parametrize(
    "first, again, named, values",
    [
        (["--timeseries"], [], "--timeseries", ("with --timeseries", "without it")),
        ([], ["--timeseries"], "--timeseries", ("without --timeseries", "with it")),
        (["--timeseries", "--decimation", "30"], ["--timeseries"], "--decimation", ("30", "1")),
    ],
)
def test_resume_with_changed_output_options_is_refused(base_file, tmp_path, first, again, named,
                                                       values):  # fmt: skip
    out = tmp_path / "o"
    assert sweep(base_file, out, "--chunk-points", "2", *first).exit_code == 0
    folder = folder_of(out)
    before = {p: p.stat().st_mtime_ns for p in folder.rglob("*.parquet")}
    (folder / "chunks" / "chunk-00001.parquet").unlink()  # killed before the second chunk
    result = sweep(base_file, out, "--chunk-points", "2", *again)
    assert result.exit_code == 2, result.output
    assert named in result.output and "Traceback" not in result.output
    for value in values:
        assert value in result.output
    # Nothing was run or rewritten: the folder is as the first run (and the kill) left it.
    del before[folder / "chunks" / "chunk-00001.parquet"]
    assert {p: p.stat().st_mtime_ns for p in folder.rglob("*.parquet")} == before
    # A complete sweep is refused too: re-running it must not report "complete" for a mix.
    assert sweep(base_file, out, "--chunk-points", "2", *first).exit_code == 0
    assert sweep(base_file, out, "--chunk-points", "2", *again).exit_code == 2


def test_decimation_is_recorded_in_the_manifest(base_file, tmp_path):
    out = tmp_path / "o"
    assert sweep(base_file, out, "--timeseries", "--decimation", "30").exit_code == 0
    manifest = json.loads((folder_of(out) / "manifest.json").read_text())
    assert manifest["options"] == {"timeseries": True, "decimation": 30}


def test_resume_with_another_budget_runs_the_plan_it_prints(base_file, tmp_path):
    """A resume with another --max-memory runs the plan it prints."""
    out = tmp_path / "o"
    first = sweep(base_file, out, "--chunk-points", "2")
    assert first.exit_code == 0
    assert "4 points x controllers = 8 runs in 2 chunk(s)" in first.output
    folder = folder_of(out)
    (folder / "chunks" / "chunk-00001.parquet").unlink()  # points 2 and 3 to do again

    # One point (2 lanes of 301 samples) needs ~0.06 MiB by bytes_per_lane, a chunk also its
    # references (~0.03 MiB): 0.12 MiB fits one point, not two.
    again = sweep(base_file, out, "--max-memory", "0.12MiB")
    assert again.exit_code == 0, again.output
    text = " ".join(again.output.split())
    assert "in 3 chunk(s), 1 done, 2 to run" in text  # the done chunk + points 2, 3 alone
    assert "2 chunk(s) run, 1 reused" in text
    manifest = json.loads((folder / "manifest.json").read_text())
    assert [c["points"] for c in manifest["chunks"]] == [[0, 1], [2], [3]]
    assert all(c["status"] == "done" for c in manifest["chunks"])
    assert sorted(p.name for p in (folder / "chunks").iterdir()) == [
        "chunk-00000.parquet",
        "chunk-00002.parquet",
        "chunk-00003.parquet",
    ]

    # Chunking does not change results (to round-off): the same as one uninterrupted run.
    plan = expand(SweepSpec(name="short", params={"beta": "0.3,0.5,0.7,0.9"}),
                  scenario_from_dict(BASE))  # fmt: skip
    clean = run_sweep(plan, tmp_path / "clean").summary
    resumed = pd.read_parquet(folder / "summary.parquet")
    assert resumed[["point", "controller"]].equals(clean[["point", "controller"]])
    numbers = clean.select_dtypes("number").columns.drop("chunk")
    np.testing.assert_allclose(resumed[numbers], clean[numbers], rtol=1e-12, atol=1e-12)


# -- item 7: one process per sweep folder -------------------------------------------------------


def test_second_process_on_a_running_sweep_is_refused(base_file, tmp_path):
    out = tmp_path / "o"
    plan = expand(SweepSpec(name="short", params={"beta": "0.3,0.5,0.7,0.9"}),
                  scenario_from_dict(BASE))  # fmt: skip
    folder = out / plan.folder_name()
    folder.mkdir(parents=True)
    # flock locks belong to an open file, so a lock held here blocks the command below as one
    # held by another process would.
    with FolderLock(folder, LOCK_FILE):
        result = sweep(base_file, out)
        assert result.exit_code == 2, result.output
        assert "another process is running this sweep now" in result.output
        assert f"pid {os.getpid()}" in result.output
        assert "Traceback" not in result.output
        assert not (folder / "chunks").exists()  # nothing computed
        with pytest.raises(SweepFolderError, match="another process"):
            run_sweep(plan, out)
    # Released when its holder ends: the sweep runs now.
    assert sweep(base_file, out).exit_code == 0


def test_two_concurrent_resumes_do_not_both_compute(base_file, tmp_path):
    out = tmp_path / "o"
    command = [sys.executable, "-m", "quadsim", "sweep", str(base_file), "-o", str(out),
               "-q", "-p", "beta=linspace(0.1,0.9,12)", "--chunk-points", "1"]  # fmt: skip
    first = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not list(out.glob("*/chunks/chunk-00000.parquet")):
            time.sleep(0.01)
        # Stopped mid-sweep, so the second one is sure to start while the first holds the lock.
        first.send_signal(signal.SIGSTOP)
        second = subprocess.run(command, capture_output=True, text=True, timeout=120)
    finally:
        first.send_signal(signal.SIGCONT)
    first_out, first_err = first.communicate(timeout=120)
    assert first.returncode == 0, first_err
    assert second.returncode == 2, second.stdout + second.stderr
    assert "another process is running this sweep now" in second.stderr
    assert f"pid {first.pid}" in second.stderr
    assert "12 chunk(s) run, 0 reused" in " ".join(first_out.split())


# -- item 6: what a killed sweep leaves behind --------------------------------------------------


KILLED_WRITE = """
import os, signal, sys
from pathlib import Path
from quadsim.foundation.storage import atomic_write
def write(tmp):
    tmp.write_bytes(b"x" * 100_000)
    os.kill(os.getpid(), signal.SIGKILL)  # killed mid-write, as a sweep killed in a chunk
atomic_write(Path(sys.argv[1]), write)
"""


def test_resume_removes_temporaries_of_a_killed_write_and_nothing_else(base_file, tmp_path):
    out = tmp_path / "o"
    assert sweep(base_file, out, "--timeseries", "--chunk-points", "2").exit_code == 0
    folder = folder_of(out)
    (folder / "chunks" / "chunk-00001.parquet").unlink()
    killed = [
        folder / "chunks" / "chunk-00001.parquet",
        folder / "timeseries" / "controller=fbl" / "chunk-00001.parquet",
        folder / "manifest.json",
    ]
    for target in killed:
        run = subprocess.run([sys.executable, "-c", KILLED_WRITE, str(target)])
        assert run.returncode == -signal.SIGKILL
    leaked = [p for p in folder.rglob("*.tmp")]
    assert len(leaked) == 3 and all(re.fullmatch(r"\..+\.[a-z0-9_]{8}\.tmp", p.name)
                                    for p in leaked)  # fmt: skip
    foreign = [folder / "chunks" / ".notes.abcdefgh.tmp", folder / "mine.tmp",
               folder / "timeseries" / ".chunk-00001.parquet.keep"]  # fmt: skip
    for path in foreign:
        path.write_text("not quadsim's")

    result = sweep(base_file, out, "--timeseries", "--chunk-points", "2")
    assert result.exit_code == 0, result.output
    assert "removed 0.3 MiB of temporary files a killed run left" in " ".join(result.output.split())
    assert not any(p.exists() for p in leaked)
    assert all(p.read_text() == "not quadsim's" for p in foreign)


# -- item 5: workers die with their parent ------------------------------------------------------


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.append(int(entry.name))
    return found


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has exited; only its parent's wait is missing


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_workers_end_when_the_sweep_process_is_killed(base_file, tmp_path, sig):
    command = [sys.executable, "-m", "quadsim", "sweep", str(base_file),
               "-o", str(tmp_path / "o"), "-q", "-p", "beta=linspace(0.05,0.95,40)",
               "--chunk-points", "1", "--workers", "2"]  # fmt: skip
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(workers) < 2 and proc.poll() is None:
            workers = _children(proc.pid)
            time.sleep(0.05)
        assert len(workers) >= 2, "the pool never started"
        proc.send_signal(sig)
        proc.wait(timeout=10)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and any(_running(w) for w in workers):
            time.sleep(0.05)
        alive = [w for w in workers if _running(w)]
        assert not alive, f"workers {alive} outlived their parent by 5 s"
    finally:
        proc.kill()
        for w in workers:  # on failure: leave no orphan behind (these pids are ours)
            if _running(w):
                os.kill(w, signal.SIGKILL)
