"""The options of running a sweep or a tuning run: checked by the library before anything is
written, memory sizes read strictly, and one per-chunk budget for the dry run and the run."""

from __future__ import annotations

import pytest
import yaml
from support import SWEEP_BASE
from typer.testing import CliRunner

from quadsim.cli.app import app
from quadsim.experiments.run_options import (
    CHUNK_POINTS,
    EXECUTORS,
    MEMORY,
    WORKERS,
    chunk_budget,
    parse_memory,
)
from quadsim.experiments.sweep import SweepSpec, expand
from quadsim.experiments.sweep_run import run_sweep
from quadsim.experiments.tuning import TuneError, TuneSpec, build_tune, run_tune
from quadsim.experiments.values import MAX_POINTS
from quadsim.foundation.errors import ScenarioError
from quadsim.schema import scenario_from_dict

GiB = 1024**3


@pytest.mark.parametrize(
    "text, size",
    [
        ("2GiB", 2 * GiB),
        ("2GB", 2 * GiB),  # kB, MB, GB are read as powers of 1024, as memory is counted
        ("2G", 2 * GiB),
        ("2g", 2 * GiB),
        ("512MiB", 512 * 1024**2),
        ("1.5G", 3 * GiB // 2),
        ("1 KiB", 1024),
        ("1000", 1000),
        ("1000B", 1000),
        (1000, 1000),
        ("1024TiB", 2**50),
    ],
)
def test_memory_sizes(text, size):
    assert parse_memory(text) == size


@pytest.mark.parametrize(
    "text",
    ["0", "0GiB", "0.5", "1.5", "-1", "+1G", "1e9", "2GiBs", "2Gb", "2gib", "2iB", "lots", "",
     "1PiB", "1025TiB", 0, -5, 2**50 + 1, True, 1.5],
)  # fmt: skip
def test_memory_sizes_refused_naming_the_value_and_the_range(text):
    with pytest.raises(ValueError) as info:
        parse_memory(text)
    assert repr(text) in str(info.value) and "1 byte to 1 PiB" in str(info.value)


def test_tables():
    assert EXECUTORS.values == ("local", "dask")
    assert (WORKERS.low, CHUNK_POINTS.low, MEMORY.low) == (1, 1, 1)
    assert CHUNK_POINTS.high == MAX_POINTS  # more points per chunk than a sweep has is a typo


@pytest.fixture
def plan():
    return expand(SweepSpec(name="opts", params={"mass": "3,4"}), scenario_from_dict(SWEEP_BASE))


@pytest.mark.parametrize(
    "options, location",
    [
        ({"workers": 0}, "--workers"),
        ({"workers": -2}, "--workers"),
        ({"executor": "k8s"}, "--executor"),
        ({"max_points": 0}, "--chunk-points"),
        ({"max_memory": 0}, "--max-memory"),
        ({"timeseries": True, "decimation": 0}, "--decimation"),
        ({"timeseries": True, "decimation": -5}, "--decimation"),
        ({"timeseries": True, "decimation": 10**8}, "--decimation"),
        ({"decimation": 5}, "--decimation"),  # without time series it would change nothing
    ],
)
def test_run_sweep_refuses_bad_options_before_writing(plan, tmp_path, options, location):
    with pytest.raises(ScenarioError) as info:
        run_sweep(plan, tmp_path / "out", **options)
    assert [p.location for p in info.value.problems] == [location]
    assert not (tmp_path / "out").exists()


def test_decimation_given_is_used_as_given(plan, tmp_path):
    result = run_sweep(plan, tmp_path, timeseries=True, decimation=3)
    assert result.manifest["options"] == {"timeseries": True, "decimation": 3}
    result = run_sweep(plan, tmp_path / "default", timeseries=True)
    assert result.manifest["options"]["decimation"] == plan.base.output.decimation


def test_run_tune_refuses_a_bad_memory_budget_before_writing(tmp_path):
    spec = TuneSpec(
        name="m", controller="fbl", params={"kp.z": "log(10, 100)"}, objective="mean(z_ise)",
        population=5, budget=10,
    )  # fmt: skip
    tuning = build_tune(spec, scenario_from_dict(SWEEP_BASE))
    with pytest.raises(TuneError, match="--max-memory"):
        run_tune(tuning, tmp_path / "out", max_memory=0)
    assert not (tmp_path / "out").exists()


def test_per_chunk_budget():
    assert chunk_budget(4 * GiB, "local", 4) == GiB  # shared by the chunks in flight
    assert chunk_budget(4 * GiB, "dask", 4) == 4 * GiB  # cluster workers have their own


@pytest.mark.parametrize("executor, workers, budget", [("local", 4, 512), ("dask", 4, 2048)])
def test_dry_run_plans_chunks_under_the_budget_of_the_run(tmp_path, executor, workers, budget):
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(SWEEP_BASE))
    args = ["sweep", str(path), "-p", "mass=3,4", "--dry-run", "--max-memory", "2GiB"]
    args += ["--executor", executor, "--workers", str(workers)]
    result = CliRunner().invoke(app, args, env={"COLUMNS": "300"})
    assert result.exit_code == 0, result.output
    assert f"(budget {budget} MiB)" in result.output
