"""Every command that writes, against every defect of its output: exit 2, one message naming
the path and the fix, no traceback, and nothing written or changed.

The commands: ``run``, ``sweep``, ``tune``, ``tune`` of a study, ``plot``, ``report`` and
``compare --update-baseline``. The defects: the output is a file (or, where a file is
written, a folder), lies under a file, is read-only, has a name longer than NAME_MAX, a name
that escapes the output folder, would overwrite an existing file, or the disk is full (before
any work, and while writing). Each command's work is replaced by a tripwire where the check
must come first, so a check that comes after the work fails the test.
"""

from __future__ import annotations

import errno
import os
import re
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
from support import CLI_SCENARIO, CLI_TUNE, ROOT, make_scenario, read_only_folder, snapshot
from typer.testing import CliRunner

from quadsim.cli.app import app
from quadsim.foundation import paths, storage
from quadsim.results.folders import run_folder_name, write_run
from quadsim.simulation.batch import simulate

#: A name longer than any file system's NAME_MAX (255 bytes on Linux).
LONG = "n" * 300


def invoke(*args) -> tuple[int, str, BaseException | None]:
    result = CliRunner().invoke(app, [str(a) for a in args])
    return result.exit_code, result.output, result.exception  # stdout and stderr, interleaved


def assert_one_refusal(code: int, text: str, exc, *fragments: str) -> None:
    """Exit 2, no traceback, one message (one heading line) holding every fragment."""
    assert code == 2, text
    assert exc is None or isinstance(exc, SystemExit), repr(exc)
    assert "Traceback" not in text
    headings = [line for line in text.splitlines() if re.search(r"\(\d+ problem\(s\)\)$", line)]
    assert len(headings) == 1, text
    for fragment in fragments:
        assert fragment in text, (fragment, text)


@dataclass
class Inputs:
    scenario: Path
    tune: Path
    study: Path
    results: Path  # a run's folder


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Inputs:
    root = tmp_path_factory.mktemp("inputs")
    scenario = root / "cli_short.yaml"
    scenario.write_text(CLI_SCENARIO)
    tune = root / "tune_short.yaml"
    tune.write_text(yaml.safe_dump(CLI_TUNE))
    study = ROOT / "scenarios" / "studies" / "tuned_comparison.yaml"
    spec = make_scenario(yaml.safe_load(CLI_SCENARIO))
    results = write_run(simulate(spec), root / "results")
    return Inputs(scenario, tune, study, results)


#: Each command with what it is given as output: a folder (``-o``) or a file.
FOLDER_COMMANDS: dict[str, Callable[[Inputs, Path], list]] = {
    "run": lambda i, out: ["run", i.scenario, "-o", out, "-q"],
    "sweep": lambda i, out: ["sweep", i.scenario, "-p", "mass=2,3", "-o", out, "-q"],
    "tune": lambda i, out: ["tune", i.tune, "-o", out, "-q"],
    "study": lambda i, out: ["tune", i.study, "-o", out, "-q"],
    "plot": lambda i, out: ["plot", i.results, "-o", out],
}
FILE_COMMANDS: dict[str, Callable[[Inputs, Path], list]] = {
    "report": lambda i, out: ["report", i.results, "-o", out],
    "compare": lambda i, out: ["compare", i.results, "--update-baseline", "-b", out],
}
#: The option each command names in its message.
OPTION = {"compare": "--baseline"}


@pytest.fixture
def tripwires(monkeypatch):
    """Make every command's work fail the test: the checks must come before it."""
    import quadsim.experiments.study
    import quadsim.experiments.sweep_run
    import quadsim.experiments.tuning
    import quadsim.gate.baseline
    import quadsim.results.plotting
    import quadsim.results.report
    import quadsim.results.tables
    import quadsim.simulation.batch

    def work(*args, **kwargs):
        raise AssertionError("work started before the output was checked")

    monkeypatch.setattr(quadsim.simulation.batch, "simulate", work)
    monkeypatch.setattr(quadsim.experiments.sweep_run, "run_sweep", work)
    monkeypatch.setattr(quadsim.experiments.tuning, "run_tune", work)
    monkeypatch.setattr(quadsim.experiments.study, "run_study", work)
    monkeypatch.setattr(quadsim.results.plotting.figures, "load_run", work)
    monkeypatch.setattr(quadsim.results.report, "render_report", work)
    monkeypatch.setattr(quadsim.results.tables, "load_summaries", work)


def _run_unchanged(tmp_path, args, *fragments) -> None:
    before = snapshot(tmp_path)
    code, text, exc = invoke(*args)
    assert_one_refusal(code, text, exc, *fragments)
    assert snapshot(tmp_path) == before


# -- the output is of the wrong kind, or lies under a file ------------------------------------


@pytest.mark.parametrize("command", FOLDER_COMMANDS)
def test_output_folder_is_a_file(command, inputs, tmp_path, tripwires):
    out = tmp_path / "out"
    out.write_text("notes\n")
    args = FOLDER_COMMANDS[command](inputs, out)
    _run_unchanged(tmp_path, args, "--out", str(out), "not a folder")


@pytest.mark.parametrize("command", FILE_COMMANDS)
def test_output_file_is_a_folder(command, inputs, tmp_path, tripwires):
    out = tmp_path / "out"
    out.mkdir()
    args = FILE_COMMANDS[command](inputs, out)
    _run_unchanged(tmp_path, args, OPTION.get(command, "--out"), str(out), "is a folder")


@pytest.mark.parametrize("command", [*FOLDER_COMMANDS, *FILE_COMMANDS])
def test_output_under_a_file(command, inputs, tmp_path, tripwires):
    blocker = tmp_path / "notes.txt"
    blocker.write_text("notes\n")
    out = blocker / "sub" / "out"
    args = {**FOLDER_COMMANDS, **FILE_COMMANDS}[command](inputs, out)
    _run_unchanged(tmp_path, args, str(blocker), "which exists and is not a folder")


# -- read-only --------------------------------------------------------------------------------


@pytest.mark.parametrize("command", [*FOLDER_COMMANDS, *FILE_COMMANDS])
def test_output_in_a_read_only_folder(command, inputs, tmp_path, tripwires):
    with read_only_folder(tmp_path / "locked") as locked:
        out = locked / "out"
        args = {**FOLDER_COMMANDS, **FILE_COMMANDS}[command](inputs, out)
        _run_unchanged(tmp_path, args, f"{locked} is not writable", "a folder you may write in")


# -- names too long, names escaping the output folder -----------------------------------------


@pytest.mark.parametrize("command", [*FOLDER_COMMANDS, *FILE_COMMANDS])
def test_output_name_longer_than_name_max(command, inputs, tmp_path, tripwires):
    out = tmp_path / LONG
    args = {**FOLDER_COMMANDS, **FILE_COMMANDS}[command](inputs, out)
    _run_unchanged(tmp_path, args, "300 bytes", "255 bytes per name", repr(LONG[:57] + "..."))


@pytest.mark.parametrize("command", [*FOLDER_COMMANDS, *FILE_COMMANDS])
def test_output_path_longer_than_path_max(command, inputs, tmp_path, tripwires):
    out = tmp_path.joinpath(*["d" * 200] * 21)  # 4221 bytes and more: over PATH_MAX (4096)
    args = {**FOLDER_COMMANDS, **FILE_COMMANDS}[command](inputs, out)
    _run_unchanged(tmp_path, args, "file system's limit of 4096", "a shorter path")


ESCAPING = ["../outside", "/tmp/outside", "a/b", "..", "bad\0name", "tab\tname"]


@pytest.mark.parametrize(
    "name", ESCAPING, ids=["dotdot", "absolute", "slash", "parent", "nul", "tab"]
)
def test_plot_name_is_confined_to_the_output_folder(name, inputs, tmp_path, tripwires):
    _run_unchanged(
        tmp_path, ["plot", inputs.results, "-o", tmp_path / "fig", "--name", name], "--name"
    )


@pytest.mark.parametrize("command", ["sweep", "tune"])
@pytest.mark.parametrize("name", ESCAPING[:4], ids=["dotdot", "absolute", "slash", "parent"])
def test_sweep_and_tune_names_are_confined(command, name, inputs, tmp_path, tripwires):
    args = FOLDER_COMMANDS[command](inputs, tmp_path / "o") + ["--name", name]
    _run_unchanged(tmp_path, args, "name")


def test_run_name_from_set_is_confined(inputs, tmp_path, tripwires):
    args = FOLDER_COMMANDS["run"](inputs, tmp_path / "o") + ["--set", "name=../../outside"]
    _run_unchanged(tmp_path, args, "name")


def test_plot_name_too_long(inputs, tmp_path, tripwires):
    args = ["plot", inputs.results, "-o", tmp_path / "fig", "--name", LONG]
    _run_unchanged(tmp_path, args, "--name", "300 bytes", "255 bytes per name")


def test_tuning_folder_name_with_its_hash_too_long_for_the_file_system(inputs, tmp_path):
    """A tuning name has no length limit of its own: the file system's is checked up front."""
    name = "t" * 240  # fits NAME_MAX alone, not with "-<hash>" and the temporary suffix
    args = FOLDER_COMMANDS["tune"](inputs, tmp_path / "o") + ["--name", name]
    _run_unchanged(tmp_path, args, "--out", "255 bytes per name")


# -- never overwrite ---------------------------------------------------------------------------


def test_report_into_an_existing_file(inputs, tmp_path, tripwires):
    target = tmp_path / "summary.parquet"
    shutil.copy(inputs.results / "summary.parquet", target)
    _run_unchanged(
        tmp_path, ["report", inputs.results, "-o", target], str(target), "exists already",
        "--overwrite",
    )  # fmt: skip


def test_report_into_its_own_summary_is_refused(inputs, tmp_path, tripwires):
    own = inputs.results / "summary.parquet"
    before = own.read_bytes()
    code, text, exc = invoke("report", inputs.results, "--out", own)
    assert_one_refusal(code, text, exc, str(own), "exists already")
    assert own.read_bytes() == before


def test_report_overwrite_replaces_a_report(inputs, tmp_path):
    target = tmp_path / "report.html"
    target.write_text("old report\n")
    code, text, exc = invoke("report", inputs.results, "-o", target, "--overwrite")
    assert code == 0, text
    assert target.read_text().startswith("<!DOCTYPE html>")


def test_plot_over_an_existing_figure(inputs, tmp_path, monkeypatch):
    figures = tmp_path / "fig"
    figures.mkdir()
    existing = figures / "cli_short_position_z.png"
    existing.write_bytes(b"a figure someone kept")
    # The figure names are known once the folders are read: read them, but draw nothing.
    import quadsim.results.plotting.figures as figures_module

    planned = figures_module.figure_plan

    def undrawable(*args, **kwargs):
        def draw():
            raise AssertionError("drew a figure before checking its file")

        return dict.fromkeys(planned(*args, **kwargs), draw)

    monkeypatch.setattr(figures_module, "figure_plan", undrawable)
    _run_unchanged(
        tmp_path, ["plot", inputs.results, "-o", figures], str(existing), "exists already",
        "--overwrite",
    )  # fmt: skip


def test_compare_update_baseline_over_a_file_that_is_no_baseline(inputs, tmp_path, tripwires):
    target = tmp_path / "notes.json"
    target.write_text('{"notes": "mine"}\n')
    _run_unchanged(
        tmp_path, ["compare", inputs.results, "--update-baseline", "-b", target], str(target)
    )


def _folder_name(command: str, inputs: Inputs) -> str:
    from quadsim.experiments.sweep import expand
    from quadsim.experiments.sweep_run import build_spec
    from quadsim.experiments.tuning import build_tune, load_tune
    from quadsim.schema import load_scenario

    if command == "run":
        return run_folder_name(load_scenario(inputs.scenario))
    if command == "sweep":
        return expand(*build_spec(inputs.scenario, {"mass": "2,3"})).folder_name()
    if command == "tune":
        return build_tune(*load_tune(inputs.tune)).folder_name()
    return "tuned_comparison"


@pytest.mark.parametrize("command", ["run", "sweep", "tune", "study"])
def test_a_file_where_the_command_makes_its_folder(command, inputs, tmp_path, tripwires):
    out = tmp_path / "o"
    out.mkdir()
    blocker = out / _folder_name(command, inputs)
    blocker.write_text("notes\n")
    args = FOLDER_COMMANDS[command](inputs, out)
    _run_unchanged(tmp_path, args, str(blocker), "exists and is not a folder")


# -- a full disk -------------------------------------------------------------------------------


@pytest.mark.parametrize("command", [*FOLDER_COMMANDS, *FILE_COMMANDS])
def test_full_disk_refused_before_any_work(command, inputs, tmp_path, tripwires, monkeypatch):
    real = shutil.disk_usage

    def full(path):
        usage = real(path)
        return type(usage)(usage.total, usage.total, 0)

    monkeypatch.setattr(paths.shutil, "disk_usage", full)
    out = tmp_path / "out"
    args = {**FOLDER_COMMANDS, **FILE_COMMANDS}[command](inputs, out)
    _run_unchanged(tmp_path, args, "is full (0 bytes free)", "free some space")


#: Commands whose writing can be made to fail in this process (a study would tune first).
WRITING = {k: v for k, v in {**FOLDER_COMMANDS, **FILE_COMMANDS}.items() if k != "study"}


@pytest.mark.parametrize("command", WRITING)
def test_disk_full_while_writing(command, inputs, tmp_path, monkeypatch):
    """Every writer fails alike when the disk fills (here at the flush of the first file):
    exit 2 naming the file, its temporary removed, nothing else written but a sweep's or a
    tuning run's lock (the folder a re-run resumes in)."""

    def no_space(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(storage.os, "fsync", no_space)
    out = tmp_path / "out"
    out_arg = out / "report.html" if command == "report" else out
    out_arg = out / "baseline.json" if command == "compare" else out_arg
    code, text, exc = invoke(*WRITING[command](inputs, out_arg))
    assert_one_refusal(code, text, exc, "No space left on device", "the disk is full")
    assert "nothing was left half-written" in text and str(out) in text
    left = [p for p in out.rglob("*") if p.is_file()] if out.exists() else []
    assert [p.name for p in left] == (
        [".quadsim-sweep.lock"] if command == "sweep" else
        [".quadsim-tune.lock"] if command == "tune" else []
    ), left  # fmt: skip
