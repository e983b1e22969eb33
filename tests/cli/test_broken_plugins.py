"""Broken controller plugins installed next to the example: each is refused with one clear
message naming it, and every command keeps working for every other controller.

The plugins are installed as a folder on ``PYTHONPATH`` (a module and its distribution's
metadata, :func:`support.install_plugin`) and the commands run as subprocesses, as a user
runs them: a plugin's import-time ``SystemExit`` or a law's out-of-bounds write would end the
process, so nothing here runs in the test process.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from support import ROOT, install_plugin

#: A valid plugin: PD on altitude with hover feedforward, a sample counter as its state.
TEMPLATE = """
import numpy as np
from typing import Literal
from pydantic import Field
from quadsim.controllers import Controller, ControllerSpecBase, ParamLayout
from quadsim.controllers.base import COS_TILT, E, E_DOT, GRAVITY, MASS, label_field
from quadsim.jit import jit
from quadsim.schema.common import PositivePerChannel


class Spec(ControllerSpecBase):
    type: Literal["TYPE"] = Field(description="controller type")
    name: str = label_field("TYPE")
    kp: PositivePerChannel = Field(4.0, description="altitude gain [1/s^2], > 0")


LAYOUT = ParamLayout(kp=4)
KP = LAYOUT.kp
STATE_SIZE = 1


@jit
def law(params, state, signals, ops, lane, k, u, diag, work):
    accel = params[KP] * signals[E] + 4.0 * signals[E_DOT]
    u[0] = signals[MASS] * (signals[GRAVITY] + accel) / signals[COS_TILT]
    u[1] = 0.0
    u[2] = 0.0
    u[3] = 0.0
    state[0] += 1.0


class Toy(Controller):
    type = "TYPE"
    spec = Spec
    law = law
    state_size = STATE_SIZE
    sweep_names = {"kp": "kp"}

    @classmethod
    def params(cls, specs, design, dt):
        return LAYOUT.pack(len(specs), kp=cls.per_channel(specs, "kp"))
"""

#: Broken plugins refused when they load: name -> (edits of the template, what the one
#: warning line must say).
REFUSED = {
    "wrong_size": (
        [("STATE_SIZE = 1", "STATE_SIZE = 2"),
         ("    state[0] += 1.0", "    for i in range(4):\n        state[i] += 1.0")],
        "reads state[2], outside state, which has 2 floats (state_size = 2)",
    ),
    "no_state": ([("STATE_SIZE = 1", "STATE_SIZE = 0")], "outside state, which has 0 floats"),
    "offset_write": ([("u[3] = 0.0", "u[4] = 0.0")], "writes u[4], outside u, which has 4"),
    "negative_index": ([("state[0] += 1.0", "state[-2] += 1.0")], "reads state[-2], outside"),
    "unresolvable_spec": (
        [("    kp: Positive", '    extra: "NotDefinedAnywhere" = Field(None, description="[-]")'
                             "\n    kp: Positive")],
        "spec Spec cannot be built by pydantic (PydanticUndefinedAnnotation: name "
        "'NotDefinedAnywhere' is not defined)",
    ),
    "import_exit": ([("import numpy as np", "raise SystemExit(7)")],
                    "SystemExit(7) while importing"),
    "name_clash": ([('{"kp": "kp"}', '{"beta": "kp"}')], "sweep name 'beta' means 'kp' here"),
    "missing_unit": ([("altitude gain [1/s^2], > 0", "altitude gain")],
                     "field toy_missing_unit.kp names no unit in its description"),
    "layout_mismatch": (
        [('return LAYOUT.pack(len(specs), kp=cls.per_channel(specs, "kp"))',
          "return np.ones((len(specs), 2))")],
        "params() returns rows of 2 floats, but its ParamLayout has 4",
    ),
}  # fmt: skip
#: Broken plugins that load (their law's Python form is fine) but do not compile: name ->
#: (edits, the line blamed, the reading).
UNCOMPILABLE = {
    "allocation": ([("    u[1] = 0.0", "    x = np.zeros(4)\n    u[1] = x[0]")],
                   "x = np.zeros(4)", "allocates an array (np.zeros)"),
    "module_constant": ([("params[KP]", "params[LAYOUT.kp]")], "params[LAYOUT.kp]",
                        "uses the global LAYOUT, a ParamLayout, which numba cannot freeze"),
}  # fmt: skip

SHORT = {"duration": 0.2, "dt": 0.001, "vehicle": "paper_2kg",
         "trajectory": {"type": "hover", "position": [0, 0, 1]}}  # fmt: skip


def _source(name: str, edits: list) -> str:
    source = TEMPLATE.replace("TYPE", f"toy_{name}")
    for old, new in edits:
        assert old in source, (name, old)
        source = source.replace(old, new)
    return source


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """Every broken plugin, a good one and the example plugin, installed in one folder."""
    site = tmp_path_factory.mktemp("site")
    cases = {**{n: e for n, (e, _) in REFUSED.items()},
             **{n: e for n, (e, _, _) in UNCOMPILABLE.items()}, "good": []}  # fmt: skip
    for name, edits in cases.items():
        install_plugin(site, f"quadsim-{name.replace('_', '-')}", f"toy_{name}",
                       _source(name, edits), {name: f"toy_{name}:Toy"})  # fmt: skip
    install_plugin(site, "quadsim-stsmc", "quadsim_stsmc", None,
                   {"stsmc": "quadsim_stsmc.controller:SuperTwisting"})  # fmt: skip
    return site


def _quadsim(site: Path, *args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    example = ROOT / "examples" / "plugins" / "quadsim-stsmc" / "src"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(example)])}
    return subprocess.run([sys.executable, "-m", "quadsim", *args], capture_output=True,
                          text=True, env=env, cwd=cwd, timeout=600)  # fmt: skip


def _warnings(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("quadsim: controller plugin")]


def _scenario(tmp_path: Path, controllers: list) -> Path:
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump({"name": "plugins", **SHORT, "controllers": controllers}))
    return path


def test_each_refused_plugin_gets_one_warning_line_and_validate_works(site):
    done = _quadsim(site, "validate", "scenarios/paper_square.yaml")
    assert done.returncode == 0, done.stderr
    assert "# valid:" in done.stdout
    lines = _warnings(done.stderr)
    assert len(lines) == len(REFUSED), done.stderr
    for name, (_, says) in REFUSED.items():
        (line,) = [
            line for line in lines if line.startswith(f"quadsim: controller plugin {name!r}")
        ]
        assert f"(quadsim-{name.replace('_', '-')} 0.1.0) refused: " in line and says in line
    assert "Traceback" not in done.stderr


def test_version_loads_no_plugin(site):
    done = _quadsim(site, "--version")
    assert done.returncode == 0 and done.stderr == ""


@pytest.mark.parametrize("name", sorted(REFUSED))
def test_a_scenario_of_a_refused_type_exits_2_naming_the_plugin(site, tmp_path, name):
    out = tmp_path / "out"
    done = _quadsim(site, "run", str(_scenario(tmp_path, ["fbl_paper", {"type": f"toy_{name}"}])),
                    "--out", str(out), "--quiet")  # fmt: skip
    assert done.returncode == 2, done.stderr
    errors = [line for line in done.stderr.splitlines() if line not in _warnings(done.stderr)]
    assert "Traceback" not in done.stderr
    message = "\n".join(errors)
    if name == "import_exit":  # the module never ran: its type is unknown, the plugin named
        assert "unknown type 'toy_import_exit'" in message and "import_exit: " in message
    else:
        assert f"unknown type 'toy_{name}'; it is the type of plugin {name} " in message
        assert REFUSED[name][1] in message
    assert not out.exists()


@pytest.mark.parametrize("name", sorted(UNCOMPILABLE))
def test_a_law_that_does_not_compile_exits_2_with_its_line_first(site, tmp_path, name):
    out = tmp_path / "out"
    done = _quadsim(site, "run", str(_scenario(tmp_path, [{"type": f"toy_{name}"}])),
                    "--out", str(out), "--quiet")  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    errors = [line for line in done.stderr.splitlines() if line not in _warnings(done.stderr)]
    assert errors[0] == f"quadsim: compiling the toy_{name} loop (first use only)"
    _, code, reading = UNCOMPILABLE[name]
    first = errors[1]
    assert first.startswith(f"controller type 'toy_{name}': its loop does not compile: ")
    assert f"toy_{name}.py:" in first and code in first and reading in first
    assert "numba's report (TypingError):" in done.stderr  # numba's own text after it
    assert not out.exists()


def test_the_paper_scenario_the_example_and_sweeps_run_with_them_installed(site, tmp_path):
    out = tmp_path / "out"
    paper = _quadsim(site, "run", "scenarios/paper_square.yaml", "--set", "duration=0.2",
                     "--out", str(out), "--quiet")  # fmt: skip
    assert paper.returncode == 0, paper.stderr
    example = _quadsim(site, "run", "examples/plugins/stsmc_hover.yaml", "--set", "duration=0.2",
                       "--set", "k2=50", "--out", str(out), "--quiet")  # fmt: skip
    assert example.returncode == 0, example.stderr
    sweep = _quadsim(site, "sweep", str(_scenario(tmp_path, ["fbl_paper", {"type": "toy_good"}])),
                     "--param", "kp=2,4", "--out", str(out), "--quiet")  # fmt: skip
    assert sweep.returncode == 0, sweep.stderr
    for done in (paper, example, sweep):
        assert "Traceback" not in done.stderr
        assert len(_warnings(done.stderr)) == len(REFUSED)


def test_a_late_write_outside_the_state_is_caught_by_a_bounds_checked_loop(tmp_path):
    # A write the first-use check's samples never reach (sample 150): NUMBA_BOUNDSCHECK=1 builds
    # a checked loop (its own cache entry) whose IndexError names the type, not a traceback.
    site = tmp_path / "site"
    late = [
        ("    state[0] += 1.0", "    state[0] += 1.0\n    if k == 150:\n        state[3] = 1.0")
    ]
    install_plugin(
        site, "quadsim-late", "toy_late", _source("late", late), {"late": "toy_late:Toy"}
    )
    env = {**os.environ, "PYTHONPATH": str(site), "NUMBA_BOUNDSCHECK": "1"}
    out = tmp_path / "out"
    done = subprocess.run(
        [sys.executable, "-m", "quadsim", "run", str(_scenario(tmp_path, [{"type": "toy_late"}])),
         "--out", str(out), "--quiet"],
        capture_output=True, text=True, env=env, cwd=ROOT, timeout=600,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert "controller type 'toy_late': its loop raised IndexError: index is out of bounds" in (
        done.stderr
    )
    assert not out.exists()


def test_provenance_records_a_digest_of_the_plugin_source(tmp_path):
    # An editable plugin keeps its version while its code changes: the digest does not.
    site = tmp_path / "site"
    install_plugin(site, "quadsim-good", "toy_good", _source("good", []), {"good": "toy_good:Toy"})
    code = ("import json; from quadsim.simulation.provenance import provenance; "
            "print(json.dumps(provenance()['controller_plugins']['toy_good']))")  # fmt: skip

    def recorded() -> dict:
        env = {**os.environ, "PYTHONPATH": str(site)}
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              env=env, timeout=120, check=True)  # fmt: skip
        return json.loads(done.stdout)

    before = recorded()
    (site / "toy_good.py").write_text((site / "toy_good.py").read_text() + "\n# edited\n")
    after = recorded()
    assert before["distribution"] == after["distribution"] == "quadsim-good"
    assert before["version"] == after["version"] == "0.1.0"
    assert before["source_sha256"] != after["source_sha256"]
