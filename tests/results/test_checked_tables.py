"""The readers check their tables and manifests: what the writers write fits the declared
layouts, and anything else (a valid Parquet file with the wrong columns, text where a metric
should be, an empty, truncated or foreign manifest) is exit 2 naming the file and the columns,
for ``plot``, ``report`` and ``compare`` alike.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pandas as pd
import pytest
import yaml
from support import SWEEP_BASE, make_scenario
from typer.testing import CliRunner

from quadsim.cli.app import app
from quadsim.experiments.sweep import SweepSpec, expand
from quadsim.experiments.sweep_run import run_sweep
from quadsim.results.folders import write_run
from quadsim.results.layout import (
    PAIRED,
    RUN_SUMMARY,
    STATISTICS,
    SWEEP_SUMMARY,
    TIMESERIES,
    TableLayout,
    manifest_problems,
)
from quadsim.simulation.batch import simulate
from quadsim.simulation.columns import ID_COLUMNS
from quadsim.simulation.metrics import metric_unit

pytest.importorskip("matplotlib")


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory) -> Path:
    # Every signal group but a controller's own diagnostics, whose names are its own.
    signals = ["state", "reference", "error", "input", "wind"]
    spec = make_scenario(duration=0.5, dt=0.005, output={"decimation": 5, "signals": signals})
    return write_run(simulate(spec), tmp_path_factory.mktemp("run"))


@pytest.fixture(scope="module")
def sweep_folder(tmp_path_factory) -> Path:
    """Two masses x two seeds: statistics over repeats and a paired comparison."""
    spec = SweepSpec(name="masses", params={"mass": "2, 4"}, replicates=2)
    plan = expand(spec, make_scenario(SWEEP_BASE))
    return run_sweep(plan, tmp_path_factory.mktemp("sweep")).folder


def invoke(*args) -> tuple[int, str]:
    result = CliRunner().invoke(app, [str(a) for a in args])
    assert result.exception is None or isinstance(result.exception, SystemExit), repr(
        result.exception
    )
    return result.exit_code, result.output


def copy(folder: Path, tmp_path: Path) -> Path:
    target = tmp_path / folder.name
    shutil.copytree(folder, target)
    return target


# -- the layouts are those of the writers -------------------------------------------------------


def test_what_a_run_writes_fits_its_layouts(run_folder):
    summary = pd.read_parquet(run_folder / "summary.parquet")
    timeseries = pd.read_parquet(run_folder / "timeseries.parquet")
    assert RUN_SUMMARY.problems(summary) == []
    assert TIMESERIES.problems(timeseries) == []
    # Every column a run writes has a declared kind, so every one is checked.
    summary_declared = {*RUN_SUMMARY.required, *RUN_SUMMARY.optional}
    unchecked = [c for c in summary.columns if c not in summary_declared and not metric_unit(c)]
    assert unchecked == []
    assert set(timeseries.columns) <= {*TIMESERIES.required, *TIMESERIES.optional}
    assert set(ID_COLUMNS) <= set(RUN_SUMMARY.optional)


def test_what_a_sweep_writes_fits_its_layouts(sweep_folder):
    tables = [
        (SWEEP_SUMMARY, "summary.parquet"),
        (STATISTICS, "statistics.parquet"),
        (PAIRED, "paired.parquet"),
    ]
    for layout, name in tables:
        frame = pd.read_parquet(sweep_folder / name)
        assert len(frame) > 0, name
        assert layout.problems(frame) == [], name
        # All declared columns are written (the optional ones too): none is made up.
        assert set(layout.required) | set(layout.optional) <= set(frame.columns) | set(
            ID_COLUMNS
        ), name
    manifest = json.loads((sweep_folder / "manifest.json").read_text())
    assert manifest_problems(manifest) == []


def test_the_empty_paired_table_of_one_controller_fits(tmp_path):
    spec = SweepSpec(name="one", params={"mass": "2, 4"})
    base = make_scenario(SWEEP_BASE, controllers=["fbl_paper"])
    folder = run_sweep(expand(spec, base), tmp_path).folder
    paired = pd.read_parquet(folder / "paired.parquet")
    assert len(paired) == 0 and PAIRED.problems(paired) == []


def test_a_layout_names_missing_columns_and_wrong_kinds():
    layout = TableLayout("t.parquet", "a test", {"a": "text", "n": "integer"}, {"x": "number"})
    frame = pd.DataFrame({"n": ["1"], "x": [True]})
    problems = {p.location: p.problem for p in layout.problems(frame)}
    assert problems == {
        "columns": "missing a",
        "n": "holds text, not integers",
        "x": "holds true/false values, not numbers",
    }


# -- wrong tables: exit 2 naming the file and the columns -------------------------------------


def _summary(folder: Path) -> pd.DataFrame:
    return pd.read_parquet(folder / "summary.parquet")


SUMMARY_DEFECTS = {
    "foreign": (lambda f: pd.DataFrame({"a": [1, 2], "b": ["x", "y"]}), "missing run_id"),
    "no controller": (lambda f: _summary(f).drop(columns="controller"), "missing controller"),
    "metric as text": (
        lambda f: _summary(f).assign(z_rmse=lambda d: d["z_rmse"].astype(str)),
        "z_rmse: holds text, not numbers",
    ),
    "flag as text": (
        lambda f: _summary(f).assign(diverged="no"),
        "diverged: holds text, not true/false values",
    ),
    "controller as numbers": (
        lambda f: _summary(f).assign(controller=1.5),
        "controller: holds numbers, not text",
    ),
    "no rows": (lambda f: _summary(f).iloc[:0], "the table is empty"),
    "a column twice": (
        lambda f: (_summary(f), "z_rmse"),
        "not a readable Parquet file",
    ),
}

COMMANDS = {
    "plot": lambda folder, tmp: ["plot", folder, "-o", tmp / "fig"],
    "report": lambda folder, tmp: ["report", folder, "-o", tmp / "report.html"],
    "compare": lambda folder, tmp: ["compare", folder, "-r", "fosmc_paper.z_rmse <= 1"],
}


def _write(frame: pd.DataFrame | tuple[pd.DataFrame, str], path: Path) -> None:
    """Write ``frame``, or ``(frame, column)``: the frame with ``column`` once more."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    if isinstance(frame, pd.DataFrame):
        frame.to_parquet(path)
        return
    frame, twice = frame
    names = [*frame.columns, twice]
    table = pa.Table.from_arrays([pa.array(frame[c]) for c in names], names=names)
    pq.write_table(table, path)  # pyarrow writes a name twice where pandas refuses to


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("defect", SUMMARY_DEFECTS)
def test_wrong_summary_is_exit_2_naming_the_file(command, defect, run_folder, tmp_path):
    folder = copy(run_folder, tmp_path)
    make, expected = SUMMARY_DEFECTS[defect]
    _write(make(folder), folder / "summary.parquet")
    code, text = invoke(*COMMANDS[command](folder, tmp_path))
    assert code == 2, text
    assert "Traceback" not in text
    assert f"{folder / 'summary.parquet'}: cannot read results" in text
    assert expected in " ".join(text.split()), text
    assert not (tmp_path / "fig").exists() and not (tmp_path / "report.html").exists()


@pytest.mark.parametrize("command", ["plot", "report"])
@pytest.mark.parametrize(
    ("column", "value", "expected"),
    [("t", None, "missing t"), ("z", "high", "z: holds text, not numbers")],
)
def test_wrong_timeseries_is_exit_2(command, column, value, expected, run_folder, tmp_path):
    folder = copy(run_folder, tmp_path)
    frame = pd.read_parquet(folder / "timeseries.parquet")
    frame = frame.drop(columns=column) if value is None else frame.assign(**{column: value})
    frame.to_parquet(folder / "timeseries.parquet")
    code, text = invoke(*COMMANDS[command](folder, tmp_path))
    assert code == 2 and "Traceback" not in text, text
    assert f"{folder / 'timeseries.parquet'}: cannot read results" in text
    assert expected in text


@pytest.mark.parametrize("command", ["plot", "report"])
@pytest.mark.parametrize(
    ("table", "change", "expected"),
    [
        ("statistics.parquet", lambda f: f.drop(columns="mean"), "missing mean"),
        ("statistics.parquet", lambda f: f.assign(n_runs="many"), "n_runs: holds text"),
        ("paired.parquet", lambda f: f.drop(columns=["a", "b"]), "missing a, b"),
        ("paired.parquet", lambda f: f.assign(mean_diff="x"), "mean_diff: holds text"),
        ("summary.parquet", lambda f: f.drop(columns="point"), "missing point"),
    ],
)
def test_wrong_sweep_tables_are_exit_2(command, table, change, expected, sweep_folder, tmp_path):
    folder = copy(sweep_folder, tmp_path)
    change(pd.read_parquet(folder / table)).to_parquet(folder / table)
    code, text = invoke(*COMMANDS[command](folder, tmp_path))
    assert code == 2 and "Traceback" not in text, text
    assert f"{folder / table}: cannot read results" in text
    assert expected in text


# -- manifests ----------------------------------------------------------------------------------


def _manifest(folder: Path) -> dict:
    return json.loads((folder / "manifest.json").read_text())


MANIFEST_DEFECTS = {
    "empty": (lambda f: "", "is empty"),
    "truncated": (lambda f: (f / "manifest.json").read_text()[:150], "not valid JSON"),
    "a list": (lambda f: "[1, 2]", "is a JSON list, not an object"),
    "foreign": (lambda f: '{"name": "mine"}', "no kind: not the manifest of a run or sweep"),
    "of a tuning run": (lambda f: '{"kind": "tune"}', "kind 'tune': not the manifest"),
    "a field of the wrong type": (
        lambda f: json.dumps({**_manifest(f), "overrides": 5}),
        "overrides",
    ),
    "not UTF-8": (lambda f: b"\xff\xfe{}", "not a UTF-8 text file"),
}


@pytest.mark.parametrize("command", ["plot", "report"])
@pytest.mark.parametrize("defect", MANIFEST_DEFECTS)
def test_bad_manifest_is_exit_2_naming_it(command, defect, run_folder, tmp_path):
    folder = copy(run_folder, tmp_path)
    make, expected = MANIFEST_DEFECTS[defect]
    content = make(folder)
    path = folder / "manifest.json"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    code, text = invoke(*COMMANDS[command](folder, tmp_path))
    assert code == 2 and "Traceback" not in text, text
    assert f"{path}: cannot read results" in text
    assert expected in text, text


@pytest.mark.parametrize("name", ["../../outside", "/abs/name", ""])
def test_sweep_manifest_name_must_be_a_plain_name(name, sweep_folder, tmp_path):
    """The figures of a sweep are named after it: a name that is a path would escape."""
    folder = copy(sweep_folder, tmp_path)
    (folder / "manifest.json").write_text(json.dumps({**_manifest(folder), "name": name}))
    code, text = invoke("plot", folder, "-o", tmp_path / "fig")
    assert code == 2 and "Traceback" not in text, text
    assert f"{folder / 'manifest.json'}: cannot read results" in text and "name" in text
    assert not (tmp_path / "fig").exists() and not (tmp_path.parent / "outside").exists()


def test_scenario_name_in_a_summary_cannot_escape_the_figure_folder(run_folder, tmp_path):
    """Run figures are named after the summary's scenario: a name with '/' is refused."""
    folder = copy(run_folder, tmp_path)
    summary = _summary(folder).assign(scenario="../../outside")
    summary.to_parquet(folder / "summary.parquet")
    (folder / "manifest.json").unlink()
    code, text = invoke("plot", folder, "-o", tmp_path / "fig")
    assert code == 2 and "Traceback" not in text, text
    assert "is a path ('/')" in text and "--name" in text
    assert not list(tmp_path.parent.glob("outside*"))


# -- the run figures a time series supports ----------------------------------------------------


def _plot_files(text: str) -> list[str]:
    return sorted(Path(line).stem.split("_", 2)[-1] for line in text.split() if ".png" in line)


@pytest.mark.parametrize(
    ("signals", "figures"),
    [
        (["state", "reference"], ["path_3d", "path_top", "position_x", "position_y",
                                  "position_z", "tracking_error"]),
        (["state", "input"], ["inputs"]),
        (["error", "input"], ["inputs", "tracking_error"]),
    ],
)  # fmt: skip
def test_run_figures_follow_the_written_signals(signals, figures, tmp_path):
    spec = make_scenario(duration=0.3, output={"decimation": 5, "signals": signals})
    folder = write_run(simulate(spec), tmp_path / "res")
    code, text = invoke("plot", folder, "-o", tmp_path / "fig")
    assert code == 0, text
    stems = sorted(re.sub(r"^short_hover_", "", p.stem) for p in (tmp_path / "fig").iterdir())
    assert stems == figures


def test_a_time_series_without_figure_columns_is_exit_2(tmp_path):
    spec = make_scenario(duration=0.3, output={"decimation": 5, "signals": ["wind"]})
    folder = write_run(simulate(spec), tmp_path / "res")
    code, text = invoke("plot", folder, "-o", tmp_path / "fig")
    assert code == 2 and "Traceback" not in text, text
    assert "timeseries.parquet" in text and "none of the columns of a run figure" in text


def test_scenario_yaml_that_is_not_yaml_is_exit_2(run_folder, tmp_path):
    folder = copy(run_folder, tmp_path)
    (folder / "scenario.yaml").write_text(yaml.safe_dump({"a": 1}) + "  - :\n:")
    code, text = invoke("report", folder, "-o", tmp_path / "r.html")
    assert code == 2 and "Traceback" not in text, text
    assert str(folder / "scenario.yaml") in text
