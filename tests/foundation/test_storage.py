"""Result folders: what a killed run leaves is cleaned up, and provenance names the commit."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import quadsim
import quadsim.simulation.provenance
from quadsim.foundation.storage import (
    OWNER_FILE,
    clean_abandoned_partials,
    owner_gone,
    owner_record,
)

ROOT = Path(__file__).resolve().parents[2]

KILLED_RUN = """
import os, signal, sys
from pathlib import Path
from quadsim.foundation.storage import publish_folder
def fill(folder):
    (folder / "timeseries.parquet").write_bytes(b"x" * 200_000)
    os.kill(os.getpid(), signal.SIGKILL)  # killed while the result folder is assembled
publish_folder(Path(sys.argv[1]) / "hover-0123456789", fill)
"""

SCENARIO = """\
name: tiny
duration: 0.05
dt: 0.005
vehicle: paper_2kg
trajectory: {type: hover, position: [0.0, 0.0, 2.0]}
controllers: [fbl_paper]
"""


def dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_owner_records(tmp_path):
    me = owner_record()
    assert me["pid"] == os.getpid() and not owner_gone(me)
    assert owner_gone({**me, "pid": dead_pid()})
    assert not owner_gone({**me, "host": "elsewhere", "pid": dead_pid()})  # cannot tell
    assert not owner_gone({**me, "tool": "other", "pid": dead_pid()})
    if me["start_ticks"] is not None:  # the pid now names a process started at another time
        assert owner_gone({**me, "start_ticks": me["start_ticks"] - 1})


def test_next_run_removes_the_partial_folder_of_a_killed_run_only(tmp_path):
    out = tmp_path / "results"
    killed = subprocess.run([sys.executable, "-c", KILLED_RUN, str(out)])
    assert killed.returncode == -signal.SIGKILL
    (leak,) = list(out.glob(".hover-0123456789.*.partial"))
    assert (leak / "timeseries.parquet").stat().st_size == 200_000
    assert json.loads((leak / OWNER_FILE).read_text())["pid"] > 0

    # Look-alikes that are not provably abandoned quadsim folders stay.
    no_owner = out / ".old-quadsim.abcdefgh.partial"  # e.g. of a version without owner files
    running = out / ".running.abcdefgh.partial"  # its owner (this process) is alive
    other = out / ".not-ours.partial"
    for folder in (no_owner, running, other):
        folder.mkdir()
        (folder / "data").write_text("keep")
    (running / OWNER_FILE).write_text(json.dumps(owner_record()))
    (other / OWNER_FILE).write_text(json.dumps({**owner_record(), "pid": dead_pid()}))

    scenario = tmp_path / "tiny.yaml"
    scenario.write_text(SCENARIO)
    from typer.testing import CliRunner

    from quadsim.cli.app import app

    result = CliRunner().invoke(app, ["run", str(scenario), "-o", str(out), "-q"])
    assert result.exit_code == 0, result.output
    assert not leak.exists()
    for folder in (no_owner, running, other):
        assert (folder / "data").read_text() == "keep"
    (published,) = list(out.glob("tiny-*"))
    assert not (published / OWNER_FILE).exists()  # the owner file is not part of results
    assert clean_abandoned_partials(out) == []


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_a_built_wheel_records_its_commit(tmp_path):
    """A run from a wheel built in a checkout records the checkout's commit."""
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    if head.returncode != 0:
        pytest.skip("not a git checkout")
    # A clone is a clean tree of the committed code: the stamp must be exactly its HEAD.
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    commit = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=clone, capture_output=True, text=True, check=True
    ).stdout.strip()
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(wheels), str(clone)],
        check=True,
        capture_output=True,
    )
    site = tmp_path / "site"
    (wheel,) = list(wheels.glob("quadsim-*.whl"))
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site),
         str(wheel)],
        check=True,
        capture_output=True,
    )  # fmt: skip
    shutil.rmtree(clone)  # the installed copy must not depend on the source tree
    probe = (
        "import json, sys\n"
        # Import the installed copy, not this checkout (whose editable finder comes first).
        "sys.meta_path = [f for f in sys.meta_path if 'editable' not in repr(f)]\n"
        f"sys.path.insert(0, {str(site)!r})\n"
        "import quadsim, quadsim.simulation.provenance\n"
        "print(json.dumps([quadsim.__file__, quadsim.simulation.provenance.provenance()]))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe], cwd=tmp_path, capture_output=True, text=True, check=True
    )
    where, prov = json.loads(done.stdout)
    assert where.startswith(str(site))
    assert prov["quadsim"] == quadsim.__version__
    assert prov["git_commit"] == commit
    assert prov["git_commit_source"] == "build"


def test_a_checkout_records_its_head():
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    if head.returncode != 0 or not Path(quadsim.__file__).is_relative_to(ROOT):
        pytest.skip("not running from a git checkout")
    prov = quadsim.simulation.provenance.provenance()
    assert prov["git_commit"].removesuffix("+dirty") == head.stdout.strip()
    assert prov["git_commit_source"] == "checkout"


def test_vcs_install_records_the_commit_pip_recorded(monkeypatch):
    monkeypatch.setattr(quadsim.simulation.provenance, "git_commit", lambda start=None: None)
    monkeypatch.setattr(
        quadsim.simulation.provenance, "BUILD_INFO", Path("/nonexistent/_build_info.json")
    )
    monkeypatch.setattr(
        quadsim.simulation.provenance,
        "_installed_direct_url",
        lambda: {"url": "https://example.org/q.git", "vcs_info": {"vcs": "git", "commit_id": "ab"}},
    )
    assert quadsim.simulation.provenance.source_commit() == ("ab", "vcs_url")
    monkeypatch.setattr(quadsim.simulation.provenance, "_installed_direct_url", lambda: {})
    assert (
        quadsim.simulation.provenance.provenance()["git_commit"] is None
    )  # nothing to know it from
    assert quadsim.simulation.provenance.provenance()["quadsim"] == quadsim.__version__
