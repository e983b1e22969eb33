"""The driver of the compiled loops: a batch's controller groups run chunk by chunk on threads.

Disjoint lane ranges run a chunk (the compiled loop of :mod:`quadsim.simulation.loop`, then
their own far-field rows of the fractional operators) in concurrent Python threads; the loop
and the far-field blocks release the GIL. Plain threads rather than numba's ``prange``: with
numba's default (OpenMP) threading layer a process that forks after a parallel region aborts,
and sweeps fork process pools. :func:`set_threads` (or ``QUADSIM_NUM_THREADS``) sets the
number. A batch with too few lanes to split runs its controller groups side by side instead,
each on its own thread through every chunk.
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Callable, Collection
from concurrent.futures import Future, ThreadPoolExecutor, wait
from typing import Any, NamedTuple

from .loop import Group, Hardware, make_scratch

__all__ = [
    "MIN_LANES_PER_THREAD",
    "GroupRun",
    "lane_ranges",
    "map_on_threads",
    "run_chunks",
    "set_threads",
    "threads",
]


#: Fewest lanes worth a thread of their own: below this the hand-off costs more than it saves
#: (fewer lanes in all, with several controller groups, run a group per thread instead). With
#: 512-sample chunks, FOSMC on two threads against one: 1.43-1.47x at 8 lanes (4000 and 20 000
#: steps), 1.35x at 12 lanes x 2000 steps, 1.41x at 4 lanes x 20 000 steps but 0.84x at 4 lanes
#: x 4000 steps, no gain at 2 lanes.
MIN_LANES_PER_THREAD = 4
_threads: int | None = None  # set_threads(); None: QUADSIM_NUM_THREADS or the usable cores
_pool: ThreadPoolExecutor | None = None
_pool_owner = (0, 0)  # (pid, workers) of _pool


def set_threads(n: int | None) -> None:
    """Set how many threads the compiled loop may use (None: the default).

    Parameters
    ----------
    n : int or None
        At least 1; 1 runs everything in the calling thread. The default is the environment
        variable ``QUADSIM_NUM_THREADS`` if set, else 1 inside a Dask worker, else the number
        of usable cores. Process-pool sweep workers get their share of the cores
        (``quadsim.experiments.sweep``).
    """
    global _threads
    if n is not None and n < 1:
        raise ValueError(f"need at least one thread, got {n}")
    _threads = n


def threads() -> int:
    """The number of threads the compiled loop may use (see :func:`set_threads`)."""
    if _threads is not None:
        return _threads
    env = os.environ.get("QUADSIM_NUM_THREADS")
    if env:
        return max(1, int(env))
    if _on_dask_worker():
        # Dask runs a task on each of its worker threads (workers x threads = cores); kernel
        # threads of a task's own would oversubscribe the cores (a 1000-point sweep on two
        # workers: 46.4 s with them, 27.0 s without).
        return 1
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _on_dask_worker() -> bool:
    """Whether this runs inside a Dask worker (never imports dask itself)."""
    distributed = sys.modules.get("distributed")
    if distributed is None:
        return False
    try:
        distributed.get_worker()
    except ValueError:  # "No worker found"
        return False
    return True


def executor(workers: int) -> ThreadPoolExecutor:
    """A thread pool of this process. A forked child inherits the pool object without its
    threads, so the pool is remembered with the pid that made it and remade in a child."""
    global _pool, _pool_owner
    if _pool is None or _pool_owner != (os.getpid(), workers):
        _pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="quadsim-kernel")
        _pool_owner = (os.getpid(), workers)
    return _pool


def map_on_threads(fn: Callable[[Any], Any], items: list) -> list:
    """``[fn(item) for item in items]``, on the loop's threads when there are several of both
    (for work whose numpy calls release the GIL); results in the order of ``items``."""
    if threads() > 1 and len(items) > 1:
        return list(executor(threads()).map(fn, items))
    return [fn(item) for item in items]


def lane_ranges(n: int, parts: int) -> list[tuple[int, int]]:
    """``parts`` contiguous, nearly equal ranges covering 0 <= j < n."""
    edges = [n * p // parts for p in range(parts + 1)]
    return list(zip(edges[:-1], edges[1:], strict=True))


class GroupRun(NamedTuple):
    """One controller group as the driver runs it: its compiled loop, arrays and operators."""

    loop: Any
    group: Group
    operators: tuple
    banks: tuple
    n_diag: int


def run_chunks(
    groups: list[GroupRun],
    n_samples: int,
    chunk: int,
    shared: tuple,
    before_chunk: Callable[[int, int], Hardware] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> None:
    """Run every group over samples 0 <= k < n_samples, a chunk at a time.

    Parameters
    ----------
    groups : list of GroupRun
    n_samples : int
        N + 1.
    chunk : int
        Samples per chunk; must be a multiple-compatible length for every operator's
        ``chunk_length``.
    shared : tuple
        ``(grid, refs, plant, exo, hardware, series, metrics, status)``.
    before_chunk : callable, optional
        ``before_chunk(k0, k1) -> hardware``: per-chunk inputs drawn in Python (sensor noise).
    progress : callable, optional
        ``progress(step, n_steps)``, about 200 times per run.
    """
    grid, refs, plant, exo, hardware, series, metrics, status = shared
    n_steps = n_samples - 1
    n_lanes = status.state.shape[0]
    n_threads = max(1, min(threads(), n_lanes // MIN_LANES_PER_THREAD))
    if n_threads == 1 and threads() > 1 and len(groups) > 1:
        _run_groups_concurrently(groups, n_samples, chunk, shared, before_chunk, progress)
        return
    ranges = [lane_ranges(g.group.lanes.shape[0], n_threads) for g in groups]
    report_every = max(1, n_steps // 200)
    scratch = [[make_scratch(chunk, g.n_diag) for _ in range(n_threads)] for g in groups]

    def advance(part: int, k0: int, k1: int, hw: Hardware) -> None:
        due = []
        for g, lane_range, own in zip(groups, ranges, scratch, strict=True):
            j0, j1 = lane_range[part]
            if j0 == j1:
                continue
            g.loop(k0, k1, grid, refs, plant, exo, hw, g.group, g.banks, series, metrics,
                   status, j0, j1, own[part])  # fmt: skip
            due += [(op, (4 * j0, 4 * j1)) for op in g.operators]
        # The far-field work of every group's operators (their own rows of this lane range).
        for op, rows in due:
            op.after_chunk(k1, rows)

    pool = executor(n_threads) if n_threads > 1 else None
    k0 = 0
    while k0 < n_samples:
        k1 = min(n_samples, k0 + chunk)
        hw = before_chunk(k0, k1) if before_chunk is not None else hardware
        if pool is None:
            advance(0, k0, k1, hw)
        else:
            futures = [pool.submit(advance, p, k0, k1, hw) for p in range(n_threads)]
            wait(futures)  # all of them, even if one failed, before raising its error
            for future in futures:
                future.result()
        for g in groups:
            for op in g.operators:
                op.advance_to(k1)
        if progress is not None and (k0 // report_every != (k1 - 1) // report_every or k0 == 0):
            progress(min(k1 - 1, n_steps), n_steps)
        k0 = k1
    if progress is not None:
        progress(n_steps, n_steps)


def _group_cost(run: GroupRun) -> int:
    """Rough relative cost of a group: its lanes times (loop + operators' near and far fields);
    an operator measured about twice a lane's plant, cascade and law (paper square)."""
    return run.group.lanes.shape[0] * (1 + 2 * len(run.operators))


class _ChunkInputs:
    """``before_chunk``'s result per chunk, drawn once, in chunk order, whichever group asks
    first (the sensor noise is one stream per run: its draws must not depend on the threads)."""

    def __init__(
        self,
        before_chunk: Callable[[int, int], Hardware] | None,
        hardware: Hardware,
        bounds: list[tuple[int, int]],
    ):
        self._before_chunk = before_chunk
        self._hardware = hardware
        self._bounds = bounds  # (k0, k1) of each chunk
        self._drawn: list[Hardware] = []
        self._lock = threading.Lock()

    def get(self, index: int) -> Hardware:
        if self._before_chunk is None:
            return self._hardware
        with self._lock:
            while len(self._drawn) <= index:
                self._drawn.append(self._before_chunk(*self._bounds[len(self._drawn)]))
            return self._drawn[index]


def _run_groups_concurrently(
    groups: list[GroupRun],
    n_samples: int,
    chunk: int,
    shared: tuple,
    before_chunk: Callable[[int, int], Hardware] | None,
    progress: Callable[[int, int], None] | None,
) -> None:
    """:func:`run_chunks` for batches with too few lanes to split: each thread takes whole
    controller groups through every chunk, the costliest groups first.

    Groups share nothing but disjoint lanes of the series, metrics and status, so no thread
    waits for another between chunks (a barrier per chunk, with one lane per group, measured
    slower than one thread: each chunk handed the GIL back and forth). Each group's values are
    bitwise those of the serial loop: the same calls in the same order on its own lanes.
    """
    grid, refs, plant, exo, hardware, series, metrics, status = shared
    n_steps = n_samples - 1
    bounds = [(k0, min(n_samples, k0 + chunk)) for k0 in range(0, n_samples, chunk)]
    inputs = _ChunkInputs(before_chunk, hardware, bounds)
    done = [0] * len(groups)  # samples each group has finished
    stop = threading.Event()  # set when the driver gives up (an error, Ctrl-C)

    def drive(index: int) -> None:
        g = groups[index]
        scratch = make_scratch(chunk, g.n_diag)
        n_group = g.group.lanes.shape[0]
        for c, (k0, k1) in enumerate(bounds):
            if stop.is_set():
                return
            g.loop(k0, k1, grid, refs, plant, exo, inputs.get(c), g.group, g.banks, series,
                   metrics, status, 0, n_group, scratch)  # fmt: skip
            for op in g.operators:  # all of an operator's rows are this group's lanes
                op.after_chunk(k1)
                op.advance_to(k1)
            done[index] = k1

    order = sorted(range(len(groups)), key=lambda i: -_group_cost(groups[i]))
    pool = executor(threads())
    futures = [pool.submit(drive, i) for i in order]
    report_every = max(1, n_steps // 200)
    reported = -1
    try:
        pending: Collection[Future[None]] = futures
        while pending:
            _, pending = wait(pending, timeout=0.02)
            step = min(min(done), n_samples) - 1
            if progress is not None and step // report_every != reported // report_every:
                progress(max(step, 0), n_steps)
                reported = step
    finally:
        stop.set()
        wait(futures)
    for future in futures:
        future.result()
    if progress is not None:
        progress(n_steps, n_steps)
