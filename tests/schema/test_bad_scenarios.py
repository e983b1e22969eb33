"""Every broken scenario in ``tests/bad_scenarios`` is refused cleanly by ``quadsim run``.

Each file starts with ``# expect: <field location>`` (the field the message must name) and
may continue with ``# allowed: <text>`` (what the message must say the field accepts).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from quadsim.cli.app import app

CORPUS = Path(__file__).resolve().parents[1] / "bad_scenarios"
FILES = sorted(CORPUS.glob("*.yaml"))


def expectations(path: Path) -> tuple[str, str | None]:
    # Some files of the corpus are deliberately not UTF-8; their first lines are ASCII.
    lines = path.read_bytes().decode("utf-8", errors="replace").splitlines()
    assert lines and lines[0].startswith("# expect: "), f"{path.name} lacks '# expect:'"
    field = lines[0].removeprefix("# expect: ").strip()
    allowed = None
    if len(lines) > 1 and lines[1].startswith("# allowed: "):
        allowed = lines[1].removeprefix("# allowed: ").strip()
    return field, allowed


def test_corpus_is_large_enough():
    assert len(FILES) >= 20


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_bad_scenario_is_refused_with_a_clear_message(path, tmp_path):
    field, allowed = expectations(path)
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["run", str(path), "--out", str(out), "--quiet"])
    text = result.output + (result.stderr if result.stderr_bytes is not None else "")
    assert result.exit_code == 2, text
    assert not isinstance(result.exception, Exception) or isinstance(
        result.exception, SystemExit
    ), repr(result.exception)
    assert "Traceback" not in text
    assert str(path) in text, text
    # The field is named as the location of a problem line: "  - <field>: ...".
    assert f"- {field}" in text, text
    if allowed is not None:
        assert "allowed:" in text and allowed in text, text
    assert not out.exists() or not any(out.iterdir())


def test_real_process_exit_code_and_no_traceback(tmp_path):
    """The same through the installed entry point (not CliRunner): one representative file."""
    path = CORPUS / "negative_mass.yaml"
    quadsim = Path(sys.executable).with_name("quadsim")
    proc = subprocess.run(
        [str(quadsim), "run", str(path), "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stdout + proc.stderr
    assert "vehicle.mass" in proc.stderr and str(path) in proc.stderr
    assert not (tmp_path / "out").exists()


def test_missing_file_is_a_clean_error(tmp_path):
    missing = tmp_path / "nope.yaml"
    result = CliRunner().invoke(app, ["run", str(missing), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert "Traceback" not in result.output
    assert "nope.yaml" in result.output + result.stderr
