"""A disk that fills while quadsim writes: exit 2 with one message, nothing half-written, and
a sweep or tuning run that resumes to the results of an uninterrupted one.

Two ways to fill a disk without root: a file-size limit (``RLIMIT_FSIZE`` in a subprocess:
the kernel fails the write that crosses it with EFBIG, at whatever byte it falls, inside
pyarrow or Python alike; Python ignores the SIGXFSZ that comes with it), and ``ENOSPC``
raised by pyarrow's ``write_table`` from its n-th call on, which fails a sweep or tuning
run between two of its chunks or batches. As root, a 1 MiB tmpfs is a real full disk too.
"""

from __future__ import annotations

import errno
import json
import os
import resource
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest
import yaml
from support import CLI_SCENARIO, CLI_TUNE
from typer.testing import CliRunner

from quadsim.cli.app import app

QUADSIM = Path(sys.executable).with_name("quadsim")

#: Bytes a file may reach under the limit: more than a manifest (about 6 kB), less than a
#: run's summary, a sweep's chunk or a tuning batch (20-50 kB each, measured).
LIMIT = 16_000


@pytest.fixture
def files(tmp_path) -> dict[str, Path]:
    scenario = tmp_path / "cli_short.yaml"
    scenario.write_text(CLI_SCENARIO)
    tune = tmp_path / "tune_short.yaml"
    tune.write_text(yaml.safe_dump(CLI_TUNE))
    return {"scenario": scenario, "tune": tune}


def invoke(*args):
    result = CliRunner().invoke(app, [str(a) for a in args])
    return result.exit_code, result.output, result.exception


def limited(args: list, limit: int = LIMIT) -> subprocess.CompletedProcess:
    """``quadsim ARGS`` in a process whose files may not grow beyond ``limit`` bytes."""

    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return subprocess.run(
        [str(QUADSIM), *map(str, args)], capture_output=True, text=True, timeout=300,
        preexec_fn=cap,
    )  # fmt: skip


def assert_disk_full(code: int, text: str) -> None:
    assert code == 2, text
    assert "Traceback" not in text
    assert "the disk is full, or a quota or file-size limit was reached" in text, text
    assert "nothing was left half-written" in text


def temporaries(folder: Path) -> list[Path]:
    """What an interrupted write would leave: temporary files and result folders."""
    return [p for p in folder.rglob(".*") if p.name.endswith((".tmp", ".partial"))]


def fail_write_table_from(monkeypatch, call: int) -> None:
    """pyarrow's ``write_table`` raises ENOSPC from its ``call``-th call on (1-based)."""
    real = pq.write_table
    calls = [0]

    def write_table(*args, **kwargs):
        calls[0] += 1
        if calls[0] >= call:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(*args, **kwargs)

    monkeypatch.setattr(pq, "write_table", write_table)


# -- run ---------------------------------------------------------------------------------------


def test_run_under_a_file_size_limit_writes_nothing(files, tmp_path):
    reference = invoke("run", files["scenario"], "-o", tmp_path / "ref", "-q")  # warms the cache
    assert reference[0] == 0, reference[1]
    out = tmp_path / "out"
    proc = limited(["run", files["scenario"], "-o", out, "-q"])
    assert_disk_full(proc.returncode, proc.stderr)
    assert "File too large" in proc.stderr and str(out) in proc.stderr
    assert not out.exists() or not any(out.rglob("*"))  # no result folder, not even a partial


def test_run_with_enospc_writes_nothing_and_names_the_file(files, tmp_path, monkeypatch):
    fail_write_table_from(monkeypatch, 1)
    out = tmp_path / "out"
    code, text, _ = invoke("run", files["scenario"], "-o", out, "-q")
    assert_disk_full(code, text)
    assert "No space left on device" in text and "summary.parquet" in text
    assert ".partial" not in text  # the message names the result folder, not its temporary
    assert not out.exists()


@pytest.fixture
def tmpfs(tmp_path):
    """A 4 MiB tmpfs (root only), unmounted after the test."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    disk = tmp_path / "disk"
    disk.mkdir()
    mount = ["mount", "-t", "tmpfs", "-o", "size=4m", "quadsim-test", str(disk)]
    if subprocess.run(mount, capture_output=True).returncode != 0:
        pytest.skip("mount is not allowed here")
    try:
        yield disk
    finally:
        subprocess.run(["umount", str(disk)], capture_output=True)


def _fill(disk: Path, leave: int) -> None:
    """Fill ``disk`` until ``leave`` bytes are free (tmpfs counts whole 4 kB pages)."""
    free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
    (disk / "filler").write_bytes(b"\0" * (free - leave))


def test_run_on_a_real_full_disk(files, tmp_path, tmpfs):
    """1.1 MiB free passes the check before work (1 MiB), and the time series (about 2 MB:
    20 s at 200 Hz, every sample, two controllers) does not fit: ENOSPC while writing."""
    long = {**yaml.safe_load(CLI_SCENARIO), "duration": 20.0, "output": {"decimation": 1}}
    scenario = tmp_path / "long.yaml"
    scenario.write_text(yaml.safe_dump(long))
    _fill(tmpfs, 1_100_000)
    free = os.statvfs(tmpfs).f_bavail
    code, text, _ = invoke("run", scenario, "-o", tmpfs / "out", "-q")
    assert_disk_full(code, text)
    assert "No space left on device" in text
    assert not (tmpfs / "out").exists()
    assert os.statvfs(tmpfs).f_bavail == free  # every byte written was given back


def test_run_refused_before_any_work_on_a_full_disk(files, tmpfs):
    _fill(tmpfs, 500_000)
    code, text, _ = invoke("run", files["scenario"], "-o", tmpfs / "out", "-q")
    assert code == 2 and "Traceback" not in text
    assert f"the disk holding {tmpfs} is full" in text, text
    assert not (tmpfs / "out").exists()


# -- sweep -------------------------------------------------------------------------------------


SWEEP = ["-p", "beta=0.3,0.5,0.7", "--chunk-points", "1", "-q"]


def _sweep_folder(out: Path) -> Path:
    (folder,) = [p for p in out.iterdir() if p.is_dir()]
    return folder


def test_sweep_under_a_file_size_limit_then_resumes_to_the_same_results(files, tmp_path):
    code, text, _ = invoke("sweep", files["scenario"], *SWEEP, "-o", tmp_path / "ref")
    assert code == 0, text
    reference = pd.read_parquet(_sweep_folder(tmp_path / "ref") / "summary.parquet")
    out = tmp_path / "out"
    proc = limited(["sweep", files["scenario"], *SWEEP, "-o", out])
    assert_disk_full(proc.returncode, proc.stderr)
    assert "chunk-00000.parquet" in proc.stderr
    folder = _sweep_folder(out)
    assert temporaries(folder) == []
    assert not (folder / "summary.parquet").exists()
    code, text, _ = invoke("sweep", files["scenario"], *SWEEP, "-o", out)
    assert code == 0, text
    pd.testing.assert_frame_equal(pd.read_parquet(folder / "summary.parquet"), reference)


def test_sweep_disk_full_after_a_chunk_resumes_and_reuses_it(files, tmp_path, monkeypatch):
    code, text, _ = invoke("sweep", files["scenario"], *SWEEP, "-o", tmp_path / "ref")
    assert code == 0, text
    reference = pd.read_parquet(_sweep_folder(tmp_path / "ref") / "summary.parquet")
    out = tmp_path / "out"
    with monkeypatch.context() as patch:
        fail_write_table_from(patch, 2)  # the first chunk is written, the second is not
        code, text, _ = invoke("sweep", files["scenario"], *SWEEP, "-o", out)
    assert_disk_full(code, text)
    folder = _sweep_folder(out)
    assert [p.name for p in (folder / "chunks").iterdir()] == ["chunk-00000.parquet"]
    assert temporaries(folder) == []
    code, text, _ = invoke("sweep", files["scenario"], *SWEEP, "-o", out)
    assert code == 0, text
    assert "2 chunk(s) run, 1 reused" in " ".join(text.split())
    pd.testing.assert_frame_equal(pd.read_parquet(folder / "summary.parquet"), reference)


# -- tune --------------------------------------------------------------------------------------


def _history(out: Path) -> pd.DataFrame:
    (folder,) = [p for p in out.iterdir() if p.is_dir()]
    history = pd.read_parquet(folder / "history.parquet")
    return history.drop(columns=[c for c in history.columns if "time" in c])


def test_tune_under_a_file_size_limit_then_resumes_to_the_same_history(files, tmp_path):
    code, text, _ = invoke("tune", files["tune"], "-o", tmp_path / "ref", "-q")
    assert code == 0, text
    out = tmp_path / "out"
    proc = limited(["tune", files["tune"], "-o", out, "-q"])
    assert_disk_full(proc.returncode, proc.stderr)
    assert "batch-00000.parquet" in proc.stderr
    assert temporaries(out) == []
    code, text, _ = invoke("tune", files["tune"], "-o", out, "-q")
    assert code == 0, text
    pd.testing.assert_frame_equal(_history(out), _history(tmp_path / "ref"))


def test_tune_disk_full_after_a_batch_resumes_and_replays_it(files, tmp_path, monkeypatch):
    code, text, _ = invoke("tune", files["tune"], "-o", tmp_path / "ref", "-q")
    assert code == 0, text
    out = tmp_path / "out"
    with monkeypatch.context() as patch:
        fail_write_table_from(patch, 2)  # the first batch is written, the second is not
        code, text, _ = invoke("tune", files["tune"], "-o", out, "-q")
    assert_disk_full(code, text)
    (folder,) = [p for p in out.iterdir() if p.is_dir()]
    assert [p.name for p in (folder / "evaluations").iterdir()] == ["batch-00000.parquet"]
    assert temporaries(folder) == []
    code, text, _ = invoke("tune", files["tune"], "-o", out, "-q")
    assert code == 0, text
    kept = len(pd.read_parquet(folder / "evaluations" / "batch-00000.parquet"))  # one per sim
    manifest = json.loads((folder / "manifest.json").read_text())
    assert kept > 0 and manifest["timing"]["replayed"] == kept
    pd.testing.assert_frame_equal(_history(out), _history(tmp_path / "ref"))
