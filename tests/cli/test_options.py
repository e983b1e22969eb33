"""Every numeric and choice option of every command is checked before any work.

A bad value (zero where zero is meaningless, negative, huge, the wrong type, not one of the
choices) ends the command with exit 2 and one usage error naming the option, the value and
what is allowed, without a traceback and without writing anything. The ranges are the
library's: the tests read them from the schema fields and tables themselves, and the boundary
tests show that the command line takes exactly those (the largest value is accepted, one more
is refused), so the two cannot drift.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import typer.main
import yaml
from support import SWEEP_BASE
from typer.testing import CliRunner

from quadsim.cli.app import app
from quadsim.experiments.run_options import (
    CHUNK_POINTS,
    CHUNK_SIMS,
    EXECUTORS,
    MEMORY,
    SCHEDULER_TIMEOUT,
    WORKERS,
)
from quadsim.experiments.sweep import SweepSpec
from quadsim.experiments.tuning.spec import RobustnessSpec, TuneSpec
from quadsim.foundation.ranges import Choices, Range
from quadsim.foundation.streams import MAX_SEED
from quadsim.results.figure_files import DPI, FORMATS
from quadsim.schema.scenario import OutputSpec

#: Options that take free text, paths or names, which the library reads and judges (their
#: bad values are tested with the grammar they follow), and flags.
FREE_TEXT = {
    "--out", "--baseline", "--rule", "--metrics", "--name", "--set", "--param", "--paired",
    "--scheduler", "--scheduler-file", "--controller", "--objective", "--constraint", "--robust",
}  # fmt: skip

HUGE = str(10**30)


def _counts(limits: Range) -> list[str]:
    """Bad values of a count: zero, negative, past the top, and not integers."""
    bad = ["0", "-1", HUGE, "abc", "1.5", "1e3"]
    if limits.high is not None and limits.high < 10**30:
        bad.append(str(int(limits.high) + 1))
    return bad


def _seconds(limits: Range) -> list[str]:
    """Bad values of a time out: none, negative, past the top, not finite, not a number."""
    return ["0", "-1", str(limits.high * 2), "nan", "inf", "abc"]


def _seeds(limits: Range) -> list[str]:
    """Zero is a seed; negative, past numpy's range and non-integers are not."""
    return ["-1", str(int(limits.high) + 1), HUGE, "abc", "2.5"]


#: command -> option -> (what is allowed, as the library describes it; bad values).
BAD: dict[str, dict[str, tuple[str, list[str]]]] = {
    "sweep": {
        "--mode": (Choices.of_field(SweepSpec, "mode").describe(), ["spiral", "GRID", "0"]),
        "--samples": ((r := Range.of_field(SweepSpec, "samples")).describe(), _counts(r)),
        "--seed": ((r := Range.of_field(SweepSpec, "seed")).describe(), _seeds(r)),
        "--replicates": ((r := Range.of_field(SweepSpec, "replicates")).describe(), _counts(r)),
        "--max-memory": ("a memory size", ["0", "-1", "0.5", "2048TiB", "lots", "1e9", "2Gb"]),
        "--chunk-points": (CHUNK_POINTS.describe(), _counts(CHUNK_POINTS)),
        "--executor": (EXECUTORS.describe(), ["k8s", "LOCAL", "0"]),
        "--workers": (WORKERS.describe(), _counts(WORKERS)),
        "--scheduler-timeout": (SCHEDULER_TIMEOUT.describe(), _seconds(SCHEDULER_TIMEOUT)),
        "--decimation": ((r := Range.of_field(OutputSpec, "decimation")).describe(), _counts(r)),
    },
    "tune": {
        "--robust-samples": (
            (r := Range.of_field(RobustnessSpec, "samples")).describe(),
            _counts(r),
        ),
        "--robust-seed": ((r := Range.of_field(RobustnessSpec, "seed")).describe(), _seeds(r)),
        "--robust-mode": (Choices.of_field(RobustnessSpec, "mode").describe(), ["spiral", "1"]),
        "--optimizer": (Choices.of_field(TuneSpec, "optimizer").describe(), ["nelder-mead", "0"]),
        "--population": ((r := Range.of_field(TuneSpec, "population")).describe(), _counts(r)),
        "--budget": ((r := Range.of_field(TuneSpec, "budget")).describe(), _counts(r)),
        "--seed": ((r := Range.of_field(TuneSpec, "seed")).describe(), _seeds(r)),
        "--tol": (Range.of_field(TuneSpec, "tol").describe(), ["-1", "-1e-9", "nan", "inf", "x"]),
        "--max-memory": ("a memory size", ["0", "-1", "0.5", "2048TiB", "lots", "1e9"]),
        "--chunk-sims": (CHUNK_SIMS.describe(), _counts(CHUNK_SIMS)),
        "--executor": (EXECUTORS.describe(), ["k8s", "LOCAL", "0"]),
        "--workers": (WORKERS.describe(), _counts(WORKERS)),
        "--scheduler-timeout": (SCHEDULER_TIMEOUT.describe(), _seconds(SCHEDULER_TIMEOUT)),
    },
    "plot": {
        "--format": (FORMATS.describe(), ["gif", "png,,svg", ",", "0", "PNG"]),
        "--dpi": (DPI.describe(), ["0", "-100", str(int(DPI.high) + 1), HUGE, "abc", "72.5"]),
    },
    "run": {},
    "validate": {},
    "compare": {},
    "report": {},
}


def _checked_options() -> dict[str, set[str]]:
    """command -> its options that take a value other than free text."""
    group = typer.main.get_command(app)
    found = {}
    for name, command in group.commands.items():
        found[name] = {
            p.opts[0]
            for p in command.params
            if p.param_type_name == "option" and not p.is_flag and p.opts[0] not in FREE_TEXT
        }
    return found


def test_every_numeric_and_choice_option_of_every_command_has_bad_values():
    options = _checked_options()
    assert set(options) == set(BAD), "a command without an entry in BAD"
    for command, names in options.items():
        assert names == set(BAD[command]), (command, names ^ set(BAD[command]))


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """A scenario and a sweep results folder, outside the folders the commands write to."""
    from quadsim.experiments.sweep import expand
    from quadsim.experiments.sweep_run import run_sweep
    from quadsim.schema import scenario_from_dict

    root = tmp_path_factory.mktemp("inputs")
    scenario = root / "short.yaml"
    scenario.write_text(yaml.safe_dump(SWEEP_BASE))
    plan = expand(SweepSpec(name="mass", params={"mass": "3,4"}), scenario_from_dict(SWEEP_BASE))
    return {"scenario": scenario, "sweep": run_sweep(plan, root / "results").folder}


def _command(command: str, files: dict[str, Path], out: Path) -> list[str]:
    """A command line that runs and writes to ``out``."""
    if command == "sweep":
        return ["sweep", str(files["scenario"]), "-p", "mass=3,4", "-o", str(out), "-q"]
    if command == "tune":
        return [
            "tune", str(files["scenario"]), "--controller", "fbl", "-p", "kp.z=log(10,100)",
            "--objective", "mean(z_ise)", "--population", "5", "--budget", "10",
            "-o", str(out), "-q",
        ]  # fmt: skip
    assert command == "plot"
    return ["plot", str(files["sweep"]), "-o", str(out)]


def _tree(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


CASES = [
    pytest.param(command, option, allowed, value, id=f"{command} {option}={value}")
    for command, options in BAD.items()
    for option, (allowed, values) in options.items()
    for value in values
]


@pytest.mark.parametrize("command, option, allowed, value", CASES)
def test_bad_option_value_exits_2_naming_option_value_and_allowed(
    command, option, allowed, value, files, tmp_path
):
    out = tmp_path / "out"
    args = _command(command, files, out) + [f"{option}={value}"]
    if option == "--decimation":
        args.append("--timeseries")
    before = _tree(tmp_path)
    # A wide terminal keeps typer's error panel on one line, so the fragments are not wrapped.
    result = CliRunner().invoke(app, args, env={"COLUMNS": "300"})
    text = result.output + (result.stderr if result.stderr_bytes is not None else "")
    assert result.exit_code == 2, text
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(
        result.exception
    )
    assert "Traceback" not in text
    assert f"'{option}'" in text and value in text and allowed in text, text
    assert _tree(tmp_path) == before and not out.exists()


@pytest.mark.parametrize("command", ["sweep", "tune", "plot"])
def test_the_command_lines_of_the_bad_cases_run_and_write(command, files, tmp_path):
    """The control: without the bad value, each command line writes its folder."""
    if command == "plot":
        pytest.importorskip("matplotlib")
    out = tmp_path / "out"
    result = CliRunner().invoke(app, _command(command, files, out))
    assert result.exit_code == 0, result.output
    assert out.is_dir() and any(out.iterdir())


# --- the ranges are the library's ---------------------------------------------------------


def _field_bounds(model, name: str) -> tuple[int, int]:
    """(ge, le) of a field, read from pydantic's metadata here (not through Range)."""
    metadata = model.model_fields[name].metadata
    low = next(m.ge for m in metadata if hasattr(m, "ge"))
    high = next(m.le for m in metadata if hasattr(m, "le"))
    return low, high


def _dry_sweep(files, tmp_path, *options: str, param: str = "mass=3,4"):
    args = ["sweep", str(files["scenario"]), "-p", param, "-o", str(tmp_path / "o")]
    return CliRunner().invoke(app, [*args, "--dry-run", *options], env={"COLUMNS": "300"})


@pytest.mark.parametrize(
    "option, model, field, extra",
    [
        ("--decimation", OutputSpec, "decimation", ["--timeseries"]),
        ("--replicates", SweepSpec, "replicates", []),
        ("--seed", SweepSpec, "seed", []),
        ("--samples", SweepSpec, "samples", []),
    ],
)
def test_sweep_options_take_exactly_the_schema_fields_range(
    option, model, field, extra, files, tmp_path
):
    """The bounds pass the option (a sweep of a million replicates or ten million draws is then
    refused by the sweep's size limit, a check of its own); one past them does not."""
    low, high = _field_bounds(model, field)
    param = "beta=uniform(0.2,0.8)" if option == "--samples" else "mass=3,4"
    for value in (low, high):
        result = _dry_sweep(files, tmp_path, f"{option}={value}", *extra, param=param)
        assert "Invalid value" not in result.output, result.output
        assert result.exit_code == 0 or "the limit is" in result.output, result.output
    for value in (low - 1, high + 1):
        result = _dry_sweep(files, tmp_path, f"{option}={value}", *extra, param=param)
        assert result.exit_code == 2, result.output
        assert f"Invalid value for '{option}'" in result.output, result.output


def test_seed_ranges_are_numpys():
    assert Range.of_field(SweepSpec, "seed") == Range(int, 0, MAX_SEED)
    assert Range.of_field(RobustnessSpec, "seed") == Range(int, 0, MAX_SEED)
    # cma is seeded with seed + 1, which must stay in numpy's range too
    assert Range.of_field(TuneSpec, "seed") == Range(int, 0, MAX_SEED - 1)
    import numpy as np

    np.random.RandomState(MAX_SEED)  # the top of the range is a legacy seed
    with pytest.raises(ValueError):
        np.random.RandomState(MAX_SEED + 1)


def test_max_memory_range_is_the_librarys(files, tmp_path):
    assert (MEMORY.low, MEMORY.high) == (1, 2**50)
    for size in ("1", "1024TiB", str(2**50)):
        assert _dry_sweep(files, tmp_path, f"--max-memory={size}").exit_code == 0, size
    for size in (str(2**50 + 1), "1025TiB", "1PiB"):  # P is not a unit
        assert _dry_sweep(files, tmp_path, f"--max-memory={size}").exit_code == 2, size
