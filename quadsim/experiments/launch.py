"""Where chunks run: in this process, in a local process pool, or on a Dask cluster."""

from __future__ import annotations

import os
import signal
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Any

from ..foundation.errors import FieldProblem, ScenarioError
from ..foundation.extras import require_extra
from ..simulation.loop import set_threads
from ..simulation.loop import threads as kernel_threads
from .run_options import executor_problems
from .workers import tie_to_parent

__all__ = []


def _init_worker(threads: int, creator: int) -> None:
    """Initializer of a local pool worker: its kernel threads, and its end with the parent.

    Ctrl-C reaches every process of the terminal's process group; only the parent handles it
    (one line, exit 130, the pool shut down), so a worker ignores it instead of printing a
    KeyboardInterrupt traceback of its own. It still ends with the parent (tie_to_parent).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    tie_to_parent(creator)
    set_threads(threads)


def executor_for(
    kind: str, workers: int, scheduler: str | None, scheduler_file: str | None
) -> tuple[Executor, bool, Any]:
    problems = executor_problems(kind, workers)
    if problems:
        raise ScenarioError("sweep", problems)
    if kind == "local":
        # Each worker process gets its share of the cores for the compiled kernels' threads:
        # `workers` processes of all-core thread pools would oversubscribe the machine.
        share = max(1, kernel_threads() // max(1, workers))
        pool = ProcessPoolExecutor(
            max_workers=workers, initializer=_init_worker, initargs=(share, os.getpid())
        )
        return pool, True, None
    require_extra("distributed", "quadsim sweep --executor dask")
    from distributed import Client

    if scheduler_file:
        client = Client(scheduler_file=scheduler_file)
    elif scheduler:
        client = Client(scheduler)
    else:
        raise ScenarioError(
            "sweep",
            [FieldProblem("--executor dask", "give --scheduler ADDRESS or --scheduler-file PATH")],
        )
    return client.get_executor(), False, client
