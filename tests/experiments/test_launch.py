"""Where chunks run (experiments.launch): schedulers that are not there, options that do not go
together, and tuning runs and studies on a process pool or a Dask cluster that write exactly
what a local run writes."""

from __future__ import annotations

import json
import socket
import time
from pathlib import Path

import pandas as pd
import pytest
from support import SWEEP_BASE, TUNE_BASE, TUNE_BLOCK, invoke

from quadsim.experiments.launch import LaunchError, LaunchSpec, open_launcher
from quadsim.experiments.study import StudySpec, run_study
from quadsim.experiments.tuning import TuneSpec, build_tune, run_tune
from quadsim.schema import scenario_from_dict

distributed = pytest.importorskip("distributed")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _command(kind: str, sweep_file: Path, tune_file: Path, out: Path, *options: str):
    if kind == "sweep":
        return invoke("sweep", str(sweep_file), "-p", "beta=0.3", "-o", str(out), "-q", *options)
    return invoke("tune", str(tune_file), "-o", str(out), "-q", *options)


def _refused(result, *fragments: str) -> None:
    text = " ".join(result.output.split())
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert "Traceback" not in text
    for fragment in fragments:
        assert fragment in text, (fragment, text)


# -- schedulers that are not there ------------------------------------------------------------


@pytest.mark.parametrize("kind", ["sweep", "tune"])
def test_nothing_listening_is_refused_at_once(sweep_file, tune_file, tmp_path, kind):
    address = f"tcp://127.0.0.1:{_free_port()}"
    start = time.perf_counter()
    result = _command(kind, sweep_file, tune_file, tmp_path / "o", "--executor", "dask",
                      "--scheduler", address)  # fmt: skip
    assert time.perf_counter() - start < 20  # not Dask's 30 s of retries
    _refused(result, "--scheduler", f"no Dask scheduler answered at {address}", "refused")
    assert not (tmp_path / "o").exists()  # refused before the folder was made


@pytest.mark.parametrize("kind", ["sweep", "tune"])
def test_a_silent_peer_is_refused_within_the_timeout(sweep_file, tune_file, tmp_path, kind):
    """A port that accepts connections and never answers: Dask's client would wait forever."""
    with socket.socket() as silent:
        silent.bind(("127.0.0.1", 0))
        silent.listen(8)
        address = f"tcp://127.0.0.1:{silent.getsockname()[1]}"
        start = time.perf_counter()
        result = _command(kind, sweep_file, tune_file, tmp_path / "o", "--executor", "dask",
                          "--scheduler", address, "--scheduler-timeout", "1")  # fmt: skip
        elapsed = time.perf_counter() - start
    _refused(result, "no answer within 1 s", "--scheduler-timeout")
    # 1 s for the answer; the rest is the command's start-up on a loaded machine.
    assert elapsed < 20
    assert not (tmp_path / "o").exists()


def test_scheduler_without_workers_is_refused(sweep_file, tune_file, tmp_path):
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None) as c:
        with pytest.raises(LaunchError, match="has no worker after 0.5 s"):
            open_launcher(LaunchSpec("dask", scheduler=c.scheduler_address, timeout=0.5))


def test_scheduler_file_missing_or_not_one(sweep_file, tune_file, tmp_path):
    missing = tmp_path / "scheduler.json"
    result = _command("sweep", sweep_file, tune_file, tmp_path / "o", "--executor", "dask",
                      "--scheduler-file", str(missing))  # fmt: skip
    _refused(result, str(missing), "--scheduler-file", "does not exist")
    missing.write_text('{"type": "Scheduler"}')
    result = _command("tune", sweep_file, tune_file, tmp_path / "o", "--executor", "dask",
                      "--scheduler-file", str(missing))  # fmt: skip
    _refused(result, "is not a Dask scheduler file")


@pytest.mark.parametrize(
    "options, fragment",
    [
        (["--executor", "slurm"], "'slurm' is not local or dask"),
        (["--executor", "dask"], "--scheduler ADDRESS or --scheduler-file PATH"),
        (["--scheduler", "tcp://127.0.0.1:8786"], "needs --executor dask"),
        (["--workers", "0"], "0 is not an integer from 1 to 512"),
        (["--executor", "dask", "--scheduler", "a:1", "--scheduler-timeout", "0"], "> 0"),
    ],
)
@pytest.mark.parametrize("kind", ["sweep", "tune"])
def test_executor_options_that_do_not_go_together(
    sweep_file, tune_file, tmp_path, kind, options, fragment
):
    _refused(_command(kind, sweep_file, tune_file, tmp_path / "o", *options), fragment)
    assert not (tmp_path / "o").exists()


# -- the same numbers wherever the chunks run ---------------------------------------------------


def _plan():
    spec = TuneSpec(name="kp", **{**TUNE_BLOCK, "budget": 40})
    return build_tune(spec, scenario_from_dict(TUNE_BASE))


def _assert_same_tuning(a, b) -> None:
    """Bit for bit: the history, best.yaml, the reported objectives and the member files."""
    pd.testing.assert_frame_equal(a.history, b.history, check_exact=True)
    for name in ("history.parquet", "best.yaml"):
        assert (a.folder / name).read_bytes() == (b.folder / name).read_bytes(), name
    for member in sorted((a.folder / "members").iterdir()):
        assert member.read_bytes() == (b.folder / "members" / member.name).read_bytes()
    # (as JSON text: the aggregates hold NaN, the overshoot of a hover, and NaN != NaN)
    assert json.dumps(a.best, sort_keys=True) == json.dumps(b.best, sort_keys=True)
    assert a.manifest["best"] == b.manifest["best"] or json.dumps(a.manifest["best"]) == (
        json.dumps(b.manifest["best"])
    )


@pytest.fixture(scope="module")
def local_tuning(tmp_path_factory):
    # Three chunks per generation (5 candidates x 2 members, at most 4 simulations each).
    return run_tune(_plan(), tmp_path_factory.mktemp("local"), max_sims=4, plot=False)


def test_tuning_on_a_process_pool_equals_local(local_tuning, tmp_path):
    pool = run_tune(_plan(), tmp_path, max_sims=4, plot=False, launch=LaunchSpec(workers=2))
    assert pool.manifest["executor"] == {"executor": "local", "workers": 2}
    _assert_same_tuning(pool, local_tuning)


@pytest.mark.parametrize("processes", [False, True], ids=["threads", "processes"])
def test_tuning_and_study_on_dask_equal_local(local_tuning, tmp_path, processes):
    """Two single-thread workers: each chunk of a generation may land on either."""
    spec = StudySpec.model_validate(
        {
            "name": "tiny",
            "tune": {k: v for k, v in TUNE_BLOCK.items() if k not in ("params", "controller")},
            "controllers": {"fbl_paper": {"kp.z": "log(30, 300)"}},
            "holdout": {"params": {"mass": [2.5, 3.5]}},
        }
    )
    base = scenario_from_dict(TUNE_BASE)
    study_local = run_study(spec, base, tmp_path / "study-local", max_sims=4)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=processes, dashboard_address=None
    ) as cluster:
        launch = LaunchSpec("dask", scheduler=cluster.scheduler_address)
        remote = run_tune(_plan(), tmp_path / "tune", max_sims=4, plot=False, launch=launch)
        study_remote = run_study(spec, base, tmp_path / "study-dask", max_sims=4, launch=launch)
    assert remote.manifest["executor"]["executor"] == "dask"
    assert remote.manifest["executor"]["workers"] == 2
    _assert_same_tuning(remote, local_tuning)
    pd.testing.assert_frame_equal(study_remote, study_local, check_exact=True)
    for name in ("comparison.parquet", "comparison.md"):
        local_bytes = (tmp_path / "study-local" / "tiny" / name).read_bytes()
        assert (tmp_path / "study-dask" / "tiny" / name).read_bytes() == local_bytes


def test_a_sweep_is_split_so_that_every_worker_has_chunks(tmp_path):
    """Sixteen points fit one chunk of the memory budget; on two workers they are split into
    CHUNKS_PER_SLOT chunks per worker (and the summary is the in-process one, to round-off)."""
    from quadsim.experiments.sweep import SweepSpec, expand
    from quadsim.experiments.sweep_run import CHUNKS_PER_SLOT, plan_line, run_sweep

    plan = expand(
        SweepSpec(name="split", params={"beta": "linspace(0.2,0.8,16)"}),
        scenario_from_dict({**SWEEP_BASE, "duration": 0.5, "disturbances": []}),
    )
    alone = run_sweep(plan, tmp_path / "alone")
    pooled = run_sweep(plan, tmp_path / "pool", launch=LaunchSpec(workers=2))
    assert alone.chunks_run == 1
    assert pooled.chunks_run == 2 * CHUNKS_PER_SLOT == 8
    assert "in 8 chunk(s)" in plan_line(plan, 2**30, None, "local", 2)
    numbers = alone.summary.select_dtypes("number").columns.drop("chunk")
    pd.testing.assert_frame_equal(
        pooled.summary[numbers], alone.summary[numbers], check_exact=False, rtol=1e-12
    )


def test_every_job_on_a_dask_cluster_gets_its_own_result():
    """Jobs of successive calls (the generations of a tuning run, a study's flights) must not
    be answered with an earlier job's result: each has a task key of its own."""
    import operator

    with distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None) as c:
        with open_launcher(LaunchSpec("dask", scheduler=c.scheduler_address)) as launcher:
            for i in range(30):
                jobs = {"a": (i,), "b": (100 + i,)}
                got = dict(launcher.results(operator.neg, jobs))
                assert got == {"a": -i, "b": -100 - i}, i
