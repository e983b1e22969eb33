"""Chunks sent to a Dask cluster give the same summary table as local execution."""

from __future__ import annotations

import os

import pandas as pd
import pytest
from support import SWEEP_BASE as BASE

from quadsim.experiments.chunks import run_chunk
from quadsim.experiments.sweep import SweepSpec, expand
from quadsim.experiments.sweep_run import run_sweep
from quadsim.schema import scenario_from_dict
from quadsim.simulation import driver as kernels

distributed = pytest.importorskip("distributed")


def test_dask_and_local_summaries_are_identical(tmp_path):
    plan = expand(
        SweepSpec(name="d", params={"beta": "0.2,0.5,0.8", "mass": "3,4"}),
        scenario_from_dict(BASE),
    )
    local = run_sweep(plan, tmp_path / "local", max_points=2)
    pool = run_sweep(plan, tmp_path / "pool", max_points=2, workers=2)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        remote = run_sweep(
            plan,
            tmp_path / "dask",
            max_points=2,
            executor="dask",
            scheduler=cluster.scheduler_address,
        )
        # A task on a worker runs its kernels on one thread (the task's own): the worker's
        # threads already cover the cores.
        with distributed.Client(cluster) as client:
            payload = [plan.scenarios[0].resolved()]
            task = client.submit(lambda s: (run_chunk(s), kernels.threads())[1], payload)
            assert task.result() == 1
    assert kernels.threads() > 1 or len(os.sched_getaffinity(0)) == 1  # the driver keeps its own
    assert remote.chunks_run == 3
    pd.testing.assert_frame_equal(remote.summary, local.summary)
    pd.testing.assert_frame_equal(pool.summary, local.summary)
    # only the driver writes: every chunk file is in the driver's folder
    assert len(list((remote.folder / "chunks").glob("chunk-*.parquet"))) == 3
