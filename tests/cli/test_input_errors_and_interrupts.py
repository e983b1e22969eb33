"""Bad input: one message naming the file and the fix, exit 2, nothing written.

Files that the ``run`` corpus (``tests/bad_scenarios``) cannot hold, other commands (``validate``,
``sweep``, ``compare``, ``plot``), ``--out``, sweep sizes and Ctrl-C.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
import typing
from pathlib import Path
from typing import Annotated, Literal

import pytest
import yaml
from pydantic import Discriminator, Field, Tag, ValidationError
from support import LONG_RUN, signal_when, summary_frame, write_baseline, write_results
from support import SWEEP_BASE as BASE
from typer.testing import CliRunner

from quadsim.cli.app import app
from quadsim.experiments.sweep import SweepSpec, expand
from quadsim.experiments.values import MAX_POINTS, GrammarError, count_points, parse_values
from quadsim.foundation.errors import ScenarioError
from quadsim.foundation.fields import MAX_NAME_LENGTH, StrictModel
from quadsim.foundation.files import MAX_NESTING, StrictLoader
from quadsim.gate.rules import MAX_RULE_DEPTH
from quadsim.schema import load_scenario, scenario_from_dict
from quadsim.schema.loading import problems_from_validation

CORPUS = Path(__file__).resolve().parents[1] / "bad_scenarios"
QUADSIM = Path(sys.executable).with_name("quadsim")


def invoke(*args: str):
    """Run the CLI in-process; returns (exit code, stdout + stderr, exception)."""
    result = CliRunner().invoke(app, [str(a) for a in args])
    text = result.output + (result.stderr if result.stderr_bytes is not None else "")
    return result.exit_code, text, result.exception


def assert_refused(code: int, text: str, exception, *fragments: str) -> None:
    assert code == 2, text
    assert exception is None or isinstance(exception, SystemExit), repr(exception)
    assert "Traceback" not in text
    for fragment in fragments:
        assert fragment in text, (fragment, text)


@pytest.fixture
def good(tmp_path) -> Path:
    path = tmp_path / "good.yaml"
    path.write_text(yaml.safe_dump(BASE))
    return path


# --- 1, 2, 8: files that are not UTF-8, nested too deep or with a key twice -------------------

#: Corpus files refused alike by run (test_bad_input), validate and sweep.
NEW_CORPUS = [
    "not_utf8.yaml",
    "binary_file.yaml",
    "deeply_nested.yaml",
    "deeply_nested_block.yaml",
    "duplicate_key_duration.yaml",
    "duplicate_key_beta.yaml",
    "name_too_long.yaml",
    "fosmc_unknown_key.yaml",
]


def _expected(path: Path) -> str:
    first = path.read_bytes().decode("utf-8", errors="replace").splitlines()[0]
    return first.removeprefix("# expect: ").strip()


@pytest.mark.parametrize("name", NEW_CORPUS)
@pytest.mark.parametrize("command", ["validate", "sweep"])
def test_new_corpus_is_refused_by_validate_and_sweep(command, name, tmp_path):
    path = CORPUS / name
    out = tmp_path / "out"
    args = (
        [command, path] if command == "validate" else [command, path, "-p", "mass=2,3", "-o", out]
    )
    code, text, exc = invoke(*args)
    assert_refused(code, text, exc, str(path), f"- {_expected(path)}")
    assert not out.exists()


def test_png_is_refused_naming_the_first_byte(tmp_path):
    path = tmp_path / "figure.yaml"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR")
    for args in (["validate", path], ["run", path, "-o", tmp_path / "o"]):
        code, text, exc = invoke(*args)
        assert_refused(code, text, exc, str(path), "not a UTF-8 text file (byte 0x89 at offset 0)")
        assert "save it as UTF-8 YAML" in text
    assert not (tmp_path / "o").exists()


def test_sweep_file_not_utf8_names_the_file(tmp_path):
    path = tmp_path / "sweep.yaml"
    path.write_bytes(yaml.safe_dump(BASE).encode() + b"description: caf\xe9\n")  # Latin-1
    code, text, exc = invoke("sweep", path, "-p", "mass=2,3", "-o", tmp_path / "o")
    assert_refused(code, text, exc, str(path), "not a UTF-8 text file")
    assert not (tmp_path / "o").exists()


def test_real_process_non_utf8_validate(tmp_path):
    """Through the installed entry point: no UnicodeDecodeError traceback."""
    proc = subprocess.run(
        [str(QUADSIM), "validate", str(CORPUS / "not_utf8.yaml")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and "not_utf8.yaml" in proc.stderr
    assert "not a UTF-8 text file" in proc.stderr


def test_nesting_limit_is_the_constant_and_is_inclusive():
    at_limit = "a: " + "[" * (MAX_NESTING - 1) + "]" * (MAX_NESTING - 1)
    assert yaml.load(at_limit, Loader=StrictLoader) is not None  # the top mapping is level 1
    with pytest.raises(yaml.YAMLError, match=f"more than {MAX_NESTING} levels"):
        yaml.load("a: " + "[" * MAX_NESTING + "]" * MAX_NESTING, Loader=StrictLoader)


def test_duplicate_key_in_a_sweep_block_names_both_lines(tmp_path):
    path = tmp_path / "dup_sweep.yaml"
    text = yaml.safe_dump(BASE) + "sweep:\n  params: {mass: '2,3'}\n  seed: 1\n  seed: 2\n"
    path.write_text(text)
    line = text.splitlines().index("  seed: 2") + 1
    code, text_out, exc = invoke("sweep", path, "-o", tmp_path / "o", "--dry-run")
    assert_refused(code, text_out, exc, str(path), "duplicate key 'seed'")
    assert f"first at line {line - 1}, again at line {line}" in text_out
    assert not (tmp_path / "o").exists()


def test_merge_keys_may_still_be_overridden(tmp_path):
    """``<<: *anchor`` followed by a key of the anchor is an override, not a duplicate."""
    path = tmp_path / "merge.yaml"
    path.write_text(
        "name: merge\nduration: 1.0\ndt: 0.01\nvehicle: paper_2kg\n"
        "common: &c {type: hover, position: [0, 0, 2]}\n"
        "trajectory: {<<: *c, position: [0, 0, 3]}\ncontrollers: [fbl_paper]\n"
    )
    data = yaml.load(path.read_text(), Loader=StrictLoader)
    assert data["trajectory"] == {"type": "hover", "position": [0, 0, 3]}


def test_shipped_presets_have_no_duplicate_keys():
    configs = Path(__file__).resolve().parents[2] / "configs"
    files = sorted(configs.rglob("*.yaml"))
    assert files
    for path in files:
        assert isinstance(yaml.load(path.read_text(), Loader=StrictLoader), dict), path


# --- 3: --out that is a file ---------------------------------------------------------------


@pytest.mark.parametrize("below", [False, True], ids=["file", "below-a-file"])
def test_run_out_is_a_file_refused_before_simulating(good, tmp_path, monkeypatch, below):
    import quadsim.simulation.batch

    def must_not_run(*args, **kwargs):
        raise AssertionError("simulated before checking --out")

    monkeypatch.setattr(quadsim.simulation.batch, "simulate", must_not_run)
    blocker = tmp_path / "results.txt"
    blocker.write_text("notes\n")
    out = blocker / "sub" if below else blocker
    code, text, exc = invoke("run", good, "--out", out, "--quiet")
    assert_refused(code, text, exc, "--out", str(out), "not a folder")
    assert blocker.read_text() == "notes\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["good.yaml", "results.txt"]


@pytest.mark.parametrize("dry_run", [False, True])
def test_sweep_out_is_a_file_refused_before_expanding(good, tmp_path, monkeypatch, dry_run):
    import quadsim.experiments.sweep_run

    def must_not_run(*args, **kwargs):
        raise AssertionError("expanded before checking --out")

    monkeypatch.setattr(quadsim.experiments.sweep_run, "build_spec", must_not_run)
    blocker = tmp_path / "out"
    blocker.write_text("")
    args = ["sweep", good, "-p", "mass=2,3", "-o", blocker] + (["--dry-run"] if dry_run else [])
    code, text, exc = invoke(*args)
    assert_refused(code, text, exc, "--out", str(blocker), "not a folder")
    assert blocker.read_text() == ""


# --- 4: names too long for a folder --------------------------------------------------------


def test_long_scenario_name_refused_by_validate_naming_the_limit(tmp_path):
    path = tmp_path / "long.yaml"
    path.write_text(yaml.safe_dump({**BASE, "name": "n" * 250}))
    code, text, exc = invoke("validate", path)
    assert_refused(code, text, exc, str(path), "- name:", f"at most {MAX_NAME_LENGTH} characters")


def test_name_at_the_limit_runs_and_writes(tmp_path):
    """The limit leaves room for the hash suffix and the temporary folder name."""
    name = "n" * MAX_NAME_LENGTH
    path = tmp_path / "limit.yaml"
    path.write_text(yaml.safe_dump({**BASE, "name": name}))
    code, text, exc = invoke("run", path, "-o", tmp_path / "o", "-q")
    assert code == 0, text
    (folder,) = (tmp_path / "o").iterdir()
    assert folder.name.startswith(name + "-") and (folder / "summary.parquet").is_file()


@pytest.mark.parametrize("where", ["option", "file"])
def test_long_sweep_name_refused(good, tmp_path, where):
    name = "s" * 300
    if where == "option":
        args = ["sweep", good, "-p", "mass=2,3", "--name", name]
    else:
        path = tmp_path / "sw.yaml"
        path.write_text(yaml.safe_dump({**BASE, "sweep": {"name": name, "params": {"mass": "2"}}}))
        args = ["sweep", path]
    code, text, exc = invoke(*args, "-o", tmp_path / "o")
    assert_refused(code, text, exc, "name", f"at most {MAX_NAME_LENGTH} characters")
    assert not (tmp_path / "o").exists()


# --- 5: compare ----------------------------------------------------------------------------


@pytest.fixture
def results(tmp_path) -> Path:
    return write_results(tmp_path, summary_frame())


def _baseline_data(folder: Path) -> dict:
    """A valid baseline of :func:`summary_frame`, as JSON data (written into ``folder``)."""
    return json.loads(write_baseline(folder, summary_frame()).read_text())


@pytest.fixture
def baseline_dir(tmp_path) -> Path:
    (tmp_path / "b").mkdir()
    return tmp_path / "b"


def test_compare_baseline_is_a_folder(results, tmp_path):
    code, text, exc = invoke("compare", results, "-b", tmp_path)
    assert_refused(code, text, exc, str(tmp_path), "is a folder")


def test_compare_baseline_not_utf8(results, tmp_path):
    path = tmp_path / "baseline.json"
    raw = b'{"format": "quadsim-baseline/1", "description": "caf\xe9"}'
    path.write_bytes(raw)
    code, text, exc = invoke("compare", results, "-b", path)
    where = f"(byte 0xe9 at offset {raw.index(0xE9)})"
    assert_refused(code, text, exc, str(path), f"not a UTF-8 text file {where}")


def test_compare_baseline_nested_too_deep(results, tmp_path):
    path = tmp_path / "baseline.json"
    path.write_text(
        '{"format": "quadsim-baseline/1", "description": ' + "[" * 5000 + "]" * 5000 + "}"
    )
    code, text, exc = invoke("compare", results, "-b", path)
    assert_refused(code, text, exc, str(path), f"nested more than {MAX_NESTING} levels")


def test_compare_baseline_duplicate_key(results, tmp_path, baseline_dir):
    data = _baseline_data(baseline_dir)
    text = json.dumps(data, indent=2)
    # "z_rmse" twice in the values of one controller: json would keep the second silently.
    text = text.replace('"z_rmse": 0.05,', '"z_rmse": 0.05,\n        "z_rmse": 9.0,', 1)
    path = tmp_path / "baseline.json"
    path.write_text(text)
    code, out, exc = invoke("compare", results, "-b", path)
    assert_refused(code, out, exc, str(path), "duplicate key 'z_rmse'")


@pytest.mark.parametrize(
    "rule",
    ["(" * 5000 + "fosmc.z_rmse" + ")" * 5000 + " <= 1", "-" * 5000 + "fosmc.z_rmse <= 1"]
    + [" + ".join(["fosmc.z_rmse"] * 5000) + " <= 1"],
    ids=["parentheses", "signs", "chain"],
)
def test_compare_rule_nested_too_deep(results, rule):
    code, text, exc = invoke("compare", results, "-r", rule)
    assert_refused(code, text, exc, f"nests deeper than {MAX_RULE_DEPTH} levels")


def test_compare_rule_at_a_normal_depth_still_works(results):
    rule = "(" * 20 + "fosmc.z_rmse" + ")" * 20 + " <= fbl.z_rmse"
    code, text, _ = invoke("compare", results, "-r", rule)
    assert code == 0, text


def test_compare_truncated_summary_parquet(results):
    path = next(results.rglob("summary.parquet"))
    path.write_bytes(path.read_bytes()[:100])
    code, text, exc = invoke("compare", results, "-r", "fosmc.z_rmse <= fbl.z_rmse")
    assert_refused(code, text, exc, str(path), "not a readable Parquet file")


def test_plot_truncated_summary_parquet(results, tmp_path):
    pytest.importorskip("matplotlib")
    folder = next(results.iterdir())
    (folder / "summary.parquet").write_bytes(b"PAR1\x00\x00")
    code, text, exc = invoke("plot", folder, "-o", tmp_path / "fig")
    assert_refused(code, text, exc, str(folder / "summary.parquet"), "not a readable Parquet")
    assert not (tmp_path / "fig").exists()


@pytest.mark.parametrize(
    "metric, value, allowed",
    [("z_rmse", True, "a number"), ("diverged", 0.5, "true or false")],
)
def test_compare_boolean_for_a_number_and_the_reverse(
    results, tmp_path, baseline_dir, metric, value, allowed
):
    data = _baseline_data(baseline_dir)
    data["values"]["hover4"]["fbl"][metric] = value
    path = tmp_path / "baseline.json"
    path.write_text(json.dumps(data))
    code, text, exc = invoke("compare", results, "-b", path)
    assert_refused(code, text, exc, str(path), f"values.hover4.fbl.{metric}", allowed)


# --- 6: sweep size -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "params",
    [
        ["-p", "mass=uniform(1,6)", "--samples", "10000000"],
        ["-p", "mass=linspace(1,6,3163)", "-p", "beta=linspace(0.1,0.9,3163)"],
    ],
    ids=["samples", "grid"],
)
def test_huge_sweep_refused_before_building(good, params):
    start = time.perf_counter()
    code, text, exc = invoke("sweep", good, *params, "--dry-run")
    assert_refused(code, text, exc, f"the limit is {MAX_POINTS:,}")
    assert time.perf_counter() - start < 20  # refused from the counts, not after expanding
    assert "10,0" in text  # the count itself: 10,000,000 or 10,004,569


def test_huge_sweep_refused_by_the_library_from_a_file(tmp_path):
    spec = SweepSpec(
        name="big", params={"mass": "uniform(1,6)", "beta": "0.2,0.5"}, samples=600_000
    )
    with pytest.raises(ScenarioError, match="1,200,000 points"):
        expand(spec, scenario_from_dict(BASE))


def test_replicates_count_towards_the_limit(tmp_path):
    spec = SweepSpec(name="big", params={"mass": "linspace(1,6,2000)"}, replicates=1000)
    with pytest.raises(ScenarioError, match="2,000,000 points"):
        expand(spec, scenario_from_dict(BASE))


def test_count_points():
    lists = {"a": parse_values("1,2,3"), "b": parse_values("linspace(0,1,4)")}
    assert count_points(lists) == 12
    assert count_points({"a": [1, 2], "b": [3, 4]}, mode="zip") == 2
    dist = parse_values("uniform(0,1)")
    assert count_points({**lists, "c": dist}, samples=5) == 60
    # zip pairs draw i with value i of each list (the lists then hold `samples` values)
    assert count_points({"a": [1, 2, 3], "c": dist}, mode="zip", samples=3) == 3
    assert count_points({"c": dist}, mode="zip", samples=7) == 7
    assert count_points(lists, replicates=10) == 120
    assert count_points({"a": list(range(1000)), "b": list(range(1000))}) == MAX_POINTS
    with pytest.raises(GrammarError, match="1,001,000 points"):
        count_points({"a": list(range(1001)), "b": list(range(1000))})


# --- 9: unknown key of a union member -----------------------------------------------------


def test_fosmc_unknown_key_lists_fosmc_keys_not_fbl_keys(tmp_path):
    path = tmp_path / "typo.yaml"
    path.write_text(
        yaml.safe_dump({**BASE, "controllers": [{"preset": "fosmc_paper", "gain_typo": 3}]})
    )
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    (problem,) = info.value.problems
    assert problem.location == "controllers[0].gain_typo"
    keys = set(problem.allowed.removeprefix("keys ").split(", "))
    assert {"beta", "lambda", "eta", "k"} <= keys
    assert not {"kp", "kd", "ki"} & keys


class _A(StrictModel):
    type: Literal["a"]
    alpha: float = 1.0


class _B(StrictModel):
    type: Literal["b", "b2"]
    bravo: float = 1.0


def _kind(value) -> str:
    return value.get("type") if isinstance(value, dict) else value.type


#: A union built at run time (as from a registry): the error text must follow its tags.
_Dynamic = typing.Union[tuple([_A, _B])]  # noqa: UP007


class _Holder(StrictModel):
    by_field: _Dynamic = Field(discriminator="type")
    in_list: list[Annotated[_Dynamic, Field(discriminator="type")]] = []
    tagged: (
        Annotated[
            Annotated[_A, Tag("first")] | Annotated[_B, Tag("second")],
            Discriminator(lambda v: "first" if _kind(v) == "a" else "second"),
        ]
        | None
    ) = None


@pytest.mark.parametrize(
    "data, location, keys",
    [
        ({"by_field": {"type": "b2", "oops": 1}}, "by_field.oops", "bravo, type"),
        ({"by_field": {"type": "a"}, "in_list": [{"type": "b", "x": 1}]}, "in_list[0].x", "bravo"),
        ({"by_field": {"type": "a"}, "tagged": {"type": "b", "y": 1}}, "tagged.y", "bravo, type"),
    ],
)
def test_unknown_key_lists_the_keys_of_the_member_the_tag_selects(data, location, keys):
    with pytest.raises(ValidationError) as info:
        _Holder.model_validate(data)
    (problem,) = problems_from_validation(info.value, _Holder)
    assert problem.location == location
    assert keys in problem.allowed and "alpha" not in problem.allowed


# --- 10: plot of a path that does not exist ------------------------------------------------


def test_plot_nonexistent_says_it_does_not_exist(tmp_path):
    pytest.importorskip("matplotlib")
    missing = tmp_path / "nonexistent"
    code, text, exc = invoke("plot", missing, "-o", tmp_path / "fig")
    assert_refused(code, text, exc, str(missing), "does not exist")
    assert "cannot compare" not in text
    assert not (tmp_path / "fig").exists()


# --- 7: Ctrl-C -----------------------------------------------------------------------------


def _interrupt(command: list[str], wait) -> subprocess.CompletedProcess:
    return signal_when(command, wait, signal.SIGINT)


@pytest.mark.parametrize("delay", [0.4, 3.0], ids=["during-imports", "while-simulating"])
def test_ctrl_c_in_run_exits_130_with_one_line(tmp_path, delay):
    path = tmp_path / "long.yaml"
    path.write_text(yaml.safe_dump(LONG_RUN))
    out = tmp_path / "out"
    proc = _interrupt(
        [str(QUADSIM), "run", str(path), "-o", str(out), "-q"], lambda p: time.sleep(delay)
    )
    assert proc.returncode == 130, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == ["quadsim run: interrupted"]
    assert not out.exists() or not any(out.iterdir())  # no half-written result folder


def test_ctrl_c_in_sweep_says_how_to_resume_and_resume_works(tmp_path):
    base = tmp_path / "short.yaml"
    base.write_text(yaml.safe_dump(BASE))
    out = tmp_path / "o"
    # Enough chunks that the interrupt lands while some are still to run: a signal that
    # arrives once the sweep has finished its work leaves the sweep's exit status standing
    # (quadsim.__main__), and a few short chunks can all finish while a loaded machine
    # schedules this test again.
    points = 48
    command = [
        str(QUADSIM), "sweep", str(base), "-o", str(out), "-q",
        "-p", f"beta=linspace(0.1,0.8,{points})", "--chunk-points", "1",
    ]  # fmt: skip

    def first_chunk_done(proc: subprocess.Popen) -> None:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and proc.poll() is None:
            if list(out.glob("*/chunks/chunk-00000.parquet")):
                return
            time.sleep(0.01)

    proc = _interrupt(command, first_chunk_done)
    assert proc.returncode == 130, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert [line for line in lines if "interrupted" in line] == lines[-1:]
    assert "re-run the same command to resume the sweep" in lines[-1]
    (folder,) = out.iterdir()
    done = len(list((folder / "chunks").glob("chunk-*.parquet")))
    assert 1 <= done < points and not (folder / "summary.parquet").exists()

    rerun = subprocess.run(command, capture_output=True, text=True, timeout=180)
    assert rerun.returncode == 0, rerun.stderr
    assert f"{points - done} chunk(s) run, {done} reused" in rerun.stdout.replace("\n", " ")


def test_python_dash_m_quadsim_is_the_same_command(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "quadsim", "validate", str(CORPUS / "duplicate_key_beta.yaml")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and "duplicate key 'beta'" in proc.stderr
    assert "Traceback" not in proc.stderr
