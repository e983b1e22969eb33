"""numba's disk cache lives outside the package folder, and quadsim runs without one."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from quadsim.foundation import jit

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def fresh_cache_choice(monkeypatch):
    for name in ("NUMBA_CACHE_DIR", "QUADSIM_CACHE_DIR", "XDG_CACHE_HOME"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(jit, "_cache_dir", False)
    yield monkeypatch
    monkeypatch.setattr(jit, "_cache_dir", False)


def test_cache_goes_to_the_user_cache_folder(fresh_cache_choice, tmp_path):
    fresh_cache_choice.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert jit.cache_dir() == tmp_path / "quadsim" / "numba"


def test_unwritable_home_falls_back_to_the_temporary_folder(fresh_cache_choice, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")  # a folder below a file cannot be made, even by root
    fresh_cache_choice.setenv("HOME", str(blocker / "home"))
    fresh_cache_choice.setenv("TMPDIR", str(tmp_path))
    fresh_cache_choice.setattr("tempfile.tempdir", None)
    folder = jit.cache_dir()
    assert folder is not None and folder.is_relative_to(tmp_path) and "a_file" not in str(folder)


def test_no_writable_candidate_means_no_disk_cache_and_says_so(fresh_cache_choice, capsys):
    fresh_cache_choice.setattr(jit, "_writable", lambda folder: False)
    assert jit.cache_dir() is None
    assert "compiling without a disk cache" in capsys.readouterr().err


def test_empty_quadsim_cache_dir_disables_the_disk_cache(fresh_cache_choice):
    fresh_cache_choice.setenv("QUADSIM_CACHE_DIR", "")
    assert jit.cache_dir() is None


def test_runs_with_unwritable_home_and_writes_nothing_into_the_package(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(QUADSIM_CACHE_DIR=str(blocker / "cache"), HOME=str(blocker / "home"),
               TMPDIR=str(blocker / "tmp"))  # fmt: skip
    before = {p for p in (ROOT / "quadsim").rglob("*") if p.suffix in (".nbi", ".nbc")}
    code = (
        "import quadsim\n"
        "s = quadsim.load_scenario('scenarios/hover.yaml').model_copy(update={'duration': 0.02})\n"
        "print(quadsim.simulate(s).summary.shape[0])\n"
    )
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().endswith("2")
    after = {p for p in (ROOT / "quadsim").rglob("*") if p.suffix in (".nbi", ".nbc")}
    assert after == before == set()
