"""A command whose optional extra is missing says which extra and the pip command, exits 2,
and does no work first. The missing module is simulated (``sys.modules[name] = None``
makes ``import name`` fail as if it were not installed)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from support import CLI_SCENARIO, make_scenario
from typer.testing import CliRunner

from quadsim.cli.app import app
from quadsim.foundation.extras import EXTRAS, install_command, require_extra

TUNE = {
    **yaml.safe_load(CLI_SCENARIO),
    "tune": {
        "controller": "fbl_paper",
        "params": {"kp.z": "log(30, 300)"},
        "objective": "mean(z_ss_error_abs)",
        "robustness": {"params": {"mass": "3, 4"}},
        "optimizer": "cma",
        "population": 5,
        "budget": 20,
    },
}


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory) -> Path:
    from quadsim.results.folders import write_run
    from quadsim.simulation.batch import simulate

    spec = make_scenario(duration=0.2, output={"decimation": 5})
    return write_run(simulate(spec), tmp_path_factory.mktemp("run"))


def invoke(*args) -> tuple[int, str]:
    result = CliRunner().invoke(app, [str(a) for a in args])
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(
        result.exception
    )
    return result.exit_code, result.output


def assert_needs(code: int, text: str, feature: str, module: str, extra: str) -> None:
    assert code == 2, text
    assert "Traceback" not in text and "ModuleNotFoundError" not in text
    assert f"{feature}: needs an optional extra that is not installed" in text, text
    assert f"{module}: is not installed; it comes with the '{extra}' extra" in text
    assert f"pip install 'quadsim[{extra}]'" in text


def missing(monkeypatch, extra: str) -> None:
    for module in EXTRAS[extra]:
        monkeypatch.setitem(sys.modules, module, None)


def test_install_command_is_quoted_for_every_shell():
    assert install_command("plot") == "pip install 'quadsim[plot]'"


@pytest.mark.parametrize("command", ["plot", "report"])
def test_plot_and_report_without_matplotlib(command, run_folder, tmp_path, monkeypatch):
    missing(monkeypatch, "plot")
    out = tmp_path / ("fig" if command == "plot" else "report.html")
    code, text = invoke(command, run_folder, "-o", out)
    assert_needs(code, text, f"quadsim {command}", "matplotlib", "plot")
    assert not out.exists()


def tripwire(monkeypatch, module, name: str) -> None:
    """``module.name`` fails the test if called: the extra must be checked before it."""

    def must_not_run(*args, **kwargs):
        raise AssertionError(f"{name} started before its extra was checked")

    monkeypatch.setattr(module, name, must_not_run)


def test_sweep_on_dask_without_distributed(tmp_path, monkeypatch):
    import quadsim.experiments.sweep_run

    tripwire(monkeypatch, quadsim.experiments.sweep_run, "run_sweep")
    missing(monkeypatch, "distributed")
    scenario = tmp_path / "s.yaml"
    scenario.write_text(CLI_SCENARIO)
    out = tmp_path / "o"
    code, text = invoke("sweep", scenario, "-p", "mass=2,3", "--executor", "dask", "-o", out)
    assert_needs(code, text, "quadsim sweep --executor dask", "dask", "distributed")
    assert not out.exists()


def test_tune_with_cma_without_cma(tmp_path, monkeypatch):
    import quadsim.experiments.tuning

    tripwire(monkeypatch, quadsim.experiments.tuning, "run_tune")
    missing(monkeypatch, "cma")
    path = tmp_path / "t.yaml"
    path.write_text(yaml.safe_dump(TUNE))
    out = tmp_path / "o"
    code, text = invoke("tune", path, "-o", out, "-q")
    assert_needs(code, text, "quadsim tune (optimizer: cma)", "cma", "cma")
    assert not out.exists()


def test_tune_option_cma_without_cma(tmp_path, monkeypatch):
    missing(monkeypatch, "cma")
    path = tmp_path / "t.yaml"
    path.write_text(yaml.safe_dump({**TUNE, "tune": {**TUNE["tune"], "optimizer": "de"}}))
    code, text = invoke("tune", path, "--optimizer", "cma", "-o", tmp_path / "o", "-q")
    assert_needs(code, text, "quadsim tune (optimizer: cma)", "cma", "cma")


def test_library_refuses_cma_when_planning(monkeypatch):
    from quadsim.experiments.tuning import TuneSpec, build_tune
    from quadsim.foundation.extras import MissingExtraError

    missing(monkeypatch, "cma")
    spec = TuneSpec.model_validate({**TUNE["tune"], "name": "t"})
    with pytest.raises(MissingExtraError, match=r"pip install 'quadsim\[cma\]'"):
        build_tune(spec, make_scenario(yaml.safe_load(CLI_SCENARIO)))


def test_a_broken_install_is_named_too(monkeypatch):
    """An extra that is installed but fails to import says so, with the same command."""
    import importlib

    real = importlib.import_module

    def broken(name, *args):
        if name == "matplotlib":
            raise ImportError("libfreetype.so.6: cannot open shared object file", name="ft2font")
        return real(name, *args)

    monkeypatch.setattr(importlib, "import_module", broken)
    with pytest.raises(Exception, match="cannot be imported") as info:
        require_extra("plot", "quadsim plot")
    assert "pip install 'quadsim[plot]'" in str(info.value)


def test_the_installed_command_without_matplotlib(run_folder, tmp_path):
    """The real entry point: no ModuleNotFoundError traceback, exit 2."""
    code = (
        "import sys; sys.modules['matplotlib'] = None\n"
        "from quadsim.__main__ import main\n"
        f"main(['plot', {str(run_folder)!r}, '-o', {str(tmp_path / 'fig')!r}])\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "pip install 'quadsim[plot]'" in proc.stderr
