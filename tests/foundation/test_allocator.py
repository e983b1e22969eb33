"""The allocator tuning: applied once per process, and left alone when asked to."""

from __future__ import annotations

import subprocess
import sys

import pytest

_PROBE = "from quadsim.foundation.allocator import tune_allocator as t; print(t(), t())"


def _probe(env_value: str | None) -> str:
    import os

    env = {k: v for k, v in os.environ.items() if k != "QUADSIM_MALLOC_TUNING"}
    if env_value is not None:
        env["QUADSIM_MALLOC_TUNING"] = env_value
    done = subprocess.run(
        [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, check=True
    )
    return done.stdout.strip()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_tuning_applies_once_on_glibc():
    import platform

    if platform.libc_ver()[0] != "glibc":
        pytest.skip("not glibc")
    assert _probe(None) == "True True"


def test_tuning_can_be_switched_off():
    assert _probe("0") == "False False"


# -- the array pool ----------------------------------------------------------------------------

import numpy as np  # noqa: E402
from support import make_scenario  # noqa: E402

from quadsim.foundation.allocator import POOL, ArrayPool, owner  # noqa: E402


def test_pool_reuses_an_unreferenced_array_of_the_same_size():
    pool = ArrayPool(max_bytes=10**6, min_bytes=0)
    first = pool.empty((10, 20))
    address = first.__array_interface__["data"][0]
    owners = [owner(first)]
    del first
    assert pool.give(owners) == 1 and owners == []
    # Same byte size, other shape and dtype: the same memory, reshaped.
    again = pool.empty((25, 8), dtype=np.int64)
    assert again.__array_interface__["data"][0] == address
    assert again.shape == (25, 8) and again.dtype == np.int64
    assert pool.idle_bytes == 0


def test_pool_refuses_an_array_that_is_still_referred_to():
    pool = ArrayPool(max_bytes=10**6, min_bytes=0)
    array = np.zeros((10, 20))
    view = array[2:]  # a live view: someone may still read or write the memory
    assert pool.give([array]) == 0
    assert pool.idle_bytes == 0
    del view


def test_pool_keeps_no_more_than_its_limit_and_drops_small_arrays():
    pool = ArrayPool(max_bytes=2 * 800, min_bytes=100)
    assert pool.give([np.empty(100), np.empty(100), np.empty(100)]) == 2
    assert pool.idle_bytes == 1600
    assert pool.give([np.empty(10)]) == 0  # 80 bytes: left to malloc
    pool.clear()
    assert pool.idle_bytes == 0


def test_pool_never_hands_one_array_to_two_threads():
    """Threads taking and giving back arrays of one size concurrently (simulate() in Dask
    worker threads): each writes its own mark and finds it intact before giving back."""
    import threading

    pool = ArrayPool(max_bytes=10**8, min_bytes=0)
    clashes = []

    def work(mark: int) -> None:
        for _ in range(300):
            array = pool.empty((64,))
            array.fill(mark)
            for _ in range(3):  # let other threads run while this one holds the array
                pass
            if not (array == mark).all():
                clashes.append(mark)
            owners = [owner(array)]
            del array
            pool.give(owners)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert clashes == []
    assert pool.reused > 0  # the arrays really went round


def test_reused_memory_does_not_leak_into_results(monkeypatch):
    """A run on memory another run has dirtied equals the same run on fresh memory.

    The pool hands out arrays with stale contents (series) or refilled (operator
    histories and far fields, zeroed): any slot the loop read before writing would show up.
    """
    monkeypatch.setattr(POOL, "min_bytes", 0)
    monkeypatch.setattr(POOL, "enabled", True)
    POOL.clear()
    from quadsim.simulation.batch import simulate

    plain = make_scenario(name="a", plant={"mass": 3.0})
    other = make_scenario(
        name="b", plant={"mass": 1.5}, wind={"constant": [3.0, -2.0, 0.0]},
        controllers=["fbl_paper", {"preset": "fosmc_paper", "beta": 0.3}, "smc_classical"],
    )  # fmt: skip
    monkeypatch.setattr(POOL, "enabled", False)
    fresh = simulate(plain)
    monkeypatch.setattr(POOL, "enabled", True)
    simulate(other)
    assert POOL.idle_bytes > 0  # the series and operator buffers of run b came back
    before = POOL.reused
    reused = simulate(plain)
    # the time series' states, inputs, diagnostics and input extremes (2), and FOSMC's two
    # operators' history and far field
    assert POOL.reused - before == 5 + 2 * 2
    np.testing.assert_array_equal(
        reused.summary.select_dtypes("number").to_numpy(),
        fresh.summary.select_dtypes("number").to_numpy(),
    )
    assert reused.timeseries.equals(fresh.timeseries)
    POOL.clear()


# -- the paused collector ------------------------------------------------------------------


def test_kept_objects_go_to_the_oldest_generation_and_cycles_are_still_freed():
    import gc
    import weakref

    from quadsim.foundation.allocator import paused_collector

    class Node:
        pass

    with paused_collector(kept=True):
        assert not gc.isenabled()
        kept = [[i] for i in range(1000)]
        cycle = Node()
        cycle.self = cycle  # garbage only a collection frees
        dead = weakref.ref(cycle)
        del cycle
    assert gc.isenabled()
    oldest = {id(o) for o in gc.get_objects(generation=2)}
    assert all(id(item) in oldest for item in kept)
    assert dead() is not None  # moved, not collected
    gc.collect()
    assert dead() is None  # a full collection frees it


def test_a_frozen_process_stays_frozen():
    import gc

    from quadsim.foundation.allocator import paused_collector

    gc.freeze()
    try:
        frozen = gc.get_freeze_count()
        with paused_collector(kept=True):
            [[i] for i in range(100)]
        assert gc.get_freeze_count() == frozen
    finally:
        gc.unfreeze()
