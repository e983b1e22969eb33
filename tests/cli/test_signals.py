"""SIGTERM ends run, sweep and tune like Ctrl-C, and a closed pipe ends a command quietly.

Real processes (the installed ``quadsim`` entry point): the signal is sent once a marker file
shows the command is at work, and the resumed result is compared with an uninterrupted one.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pytest
import yaml
from support import LONG_RUN, SWEEP_BASE, TUNE_BASE, TUNE_BLOCK, signal_when, until

QUADSIM = Path(sys.executable).with_name("quadsim")


def _terminate(command: list[str], ready: Callable[[], bool]) -> subprocess.CompletedProcess:
    """Start ``command`` and send SIGTERM once ``ready()``."""
    return signal_when(command, until(ready), signal.SIGTERM)


def _temporaries(folder: Path) -> list[Path]:
    """What atomic writes and result folders leave while unfinished."""
    return [p for p in folder.rglob("*") if p.name.endswith((".tmp", ".partial"))]


def test_sigterm_in_run_exits_143_with_one_line_and_no_partial_folder(tmp_path):
    path = tmp_path / "long.yaml"
    path.write_text(yaml.safe_dump(LONG_RUN))
    out = tmp_path / "out"
    started = time.monotonic()
    proc = _terminate(
        [str(QUADSIM), "run", str(path), "-o", str(out), "-q"],
        lambda: time.monotonic() - started > 3.0,  # imported, and simulating
    )
    assert proc.returncode == 143, proc.stderr
    assert proc.stderr.strip().splitlines() == ["quadsim run: terminated"]
    assert not out.exists() or not any(out.iterdir())  # no .partial folder left


def test_sigterm_in_sweep_keeps_chunks_and_the_resume_equals_an_uninterrupted_sweep(tmp_path):
    base = tmp_path / "short.yaml"
    base.write_text(yaml.safe_dump(SWEEP_BASE))

    def command(out: Path) -> list[str]:
        return [str(QUADSIM), "sweep", str(base), "-o", str(out), "-q",
                "-p", "beta=linspace(0.1,0.8,8)", "--chunk-points", "1"]  # fmt: skip

    out = tmp_path / "o"
    proc = _terminate(command(out), lambda: bool(list(out.glob("*/chunks/chunk-00000.parquet"))))
    assert proc.returncode == 143, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines[-1] == (
        "quadsim sweep: terminated; completed chunks are kept, re-run the same command to "
        "resume the sweep"
    )
    assert "Traceback" not in proc.stderr
    (folder,) = out.iterdir()
    assert not _temporaries(folder)
    done = len(list((folder / "chunks").glob("chunk-*.parquet")))
    assert 1 <= done < 8 and not (folder / "summary.parquet").exists()

    resumed = subprocess.run(command(out), capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{8 - done} chunk(s) run, {done} reused" in " ".join(resumed.stdout.split())
    clean = subprocess.run(command(tmp_path / "clean"), capture_output=True, timeout=300)
    assert clean.returncode == 0
    pd.testing.assert_frame_equal(
        pd.read_parquet(folder / "summary.parquet"),
        pd.read_parquet(next((tmp_path / "clean").glob("*/summary.parquet"))),
        check_exact=True,
    )


def test_sigterm_in_tune_keeps_batches_and_the_resume_equals_an_uninterrupted_run(tmp_path):
    path = tmp_path / "kp.yaml"
    # 40 generations of 10 simulations of 2000 steps: still running when the third batch is
    # stored (about 0.1 s a generation here).
    slower = {**TUNE_BASE, "duration": 4.0, "dt": 0.002}
    path.write_text(yaml.safe_dump({**slower, "tune": {**TUNE_BLOCK, "budget": 400}}))

    def command(out: Path) -> list[str]:
        return [str(QUADSIM), "tune", str(path), "-o", str(out), "-q"]

    out = tmp_path / "o"
    proc = _terminate(command(out), lambda: bool(list(out.glob("*/evaluations/batch-00002.*"))))
    assert proc.returncode == 143, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == (
        "quadsim tune: terminated; evaluated batches are kept, re-run the same command to "
        "resume the tuning"
    )
    (folder,) = out.iterdir()
    assert not _temporaries(folder) and not (folder / "history.parquet").exists()
    assert len(list(folder.glob("evaluations/batch-*.parquet"))) >= 3

    resumed = subprocess.run(command(out), capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert "from the folder" in resumed.stdout
    clean = subprocess.run(command(tmp_path / "clean"), capture_output=True, timeout=300)
    assert clean.returncode == 0
    (clean_folder,) = (tmp_path / "clean").iterdir()
    pd.testing.assert_frame_equal(
        pd.read_parquet(folder / "history.parquet"),
        pd.read_parquet(clean_folder / "history.parquet"),
        check_exact=True,
    )
    assert (folder / "best.yaml").read_bytes() == (clean_folder / "best.yaml").read_bytes()


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_sigterm_in_a_pooled_sweep_ends_the_workers_and_leaves_no_temporary(tmp_path):
    base = tmp_path / "short.yaml"
    base.write_text(yaml.safe_dump(SWEEP_BASE))
    out = tmp_path / "o"
    command = [str(QUADSIM), "sweep", str(base), "-o", str(out), "-q", "--workers", "2",
               "-p", "beta=linspace(0.05,0.95,24)", "--chunk-points", "1"]  # fmt: skip
    proc = _terminate(command, lambda: bool(list(out.glob("*/chunks/chunk-0000[0-9].parquet"))))
    assert proc.returncode == 143, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("quadsim sweep: terminated;")
    (folder,) = out.iterdir()
    assert not _temporaries(folder)


# -- a closed pipe ----------------------------------------------------------------------------


@pytest.mark.parametrize("command", ["run", "sweep", "validate"])
def test_a_closed_pipe_ends_quietly_with_141(tmp_path, command):
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump({**SWEEP_BASE, "duration": 0.5, "disturbances": []}))
    args = {
        "run": ["run", str(path), "-o", str(tmp_path / "o"), "-q"],
        "sweep": ["sweep", str(path), "-p", "beta=0.3,0.6", "-o", str(tmp_path / "o"), "-q"],
        "validate": ["validate", str(path)],
    }[command]
    proc = subprocess.Popen(
        [str(QUADSIM), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=os.environ
    )
    proc.stdout.close()  # the reader has gone before anything is written (`| head -0`)
    stderr = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141, stderr
    assert "Traceback" not in stderr and "Exception ignored" not in stderr
    assert "BrokenPipe" not in stderr
    if command != "validate":  # the results are complete: written before the tables
        (folder,) = (tmp_path / "o").iterdir()
        assert (folder / "summary.parquet").is_file() and not _temporaries(folder)


def test_help_into_a_closed_pipe_is_quiet_too():
    proc = subprocess.Popen([str(QUADSIM), "--help"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)  # fmt: skip
    proc.stdout.close()
    stderr = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141 and not stderr
