"""Where jobs run: in this process, in a local process pool, or on a Dask cluster.

*Which* jobs a sweep, a tuning run or a study runs is theirs to decide (chunks of points, chunks
of a generation, flights of the comparison); *where* they run is a :class:`Launcher`, one
interface for all of them (the split of Hydra's sweeper and launcher plugins):

- :class:`InProcess` runs each job in this process, in order, and passes it a progress
  callback (the only launcher that can report progress inside a job);
- :class:`ProcessPool` runs them in ``workers`` local processes, each with its share of the
  cores for the compiled loop's threads, each ending with this process however it ends
  (:mod:`.workers`);
- :class:`DaskCluster` submits them to a Dask distributed scheduler (``--scheduler ADDRESS`` or
  ``--scheduler-file PATH``), where each task runs its compiled loop on one thread (the
  workers' threads already cover the cores; :func:`quadsim.simulation.driver.threads`).

A job is a module-level function and plain arguments, so it can be pickled; its result comes
back to this process, which alone writes files. :meth:`Launcher.results` yields ``(key,
result)`` as each job completes, so the caller stores a finished chunk while the others still
run, and a kill loses only the chunks in flight. A job's result does not depend on where it
ran: the same function on the same arguments computes the same numbers in any process (the
compiled loop is bitwise the same on one thread or several), which is what lets ``quadsim
tune`` and studies run on any launcher with histories equal to a local run's.

Connecting to a scheduler that is not there is an input error (exit 2) after at most
:data:`DEFAULT_CONNECT_TIMEOUT` seconds (``--scheduler-timeout``), not a traceback after
Dask's own 30 s. Importing this module is cheap (the command line reads its options before any
simulation code is loaded).
"""

from __future__ import annotations

import os
import signal
import socket
import time
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, TypeVar

from ..foundation.errors import FieldProblem, ScenarioError
from ..foundation.extras import require_extra
from ..foundation.files import load_json_file
from .run_options import SCHEDULER_TIMEOUT, executor_problems
from .workers import tie_to_parent

if TYPE_CHECKING:
    from dask.typing import Key

__all__ = [
    "DEFAULT_CONNECT_TIMEOUT",
    "DaskCluster",
    "InProcess",
    "LaunchError",
    "LaunchSpec",
    "Launcher",
    "ProcessPool",
    "open_launcher",
]

K = TypeVar("K")

#: Progress of one job: ``progress(done, total)``.
JobProgress = Callable[[int, int], None]

#: Seconds to wait for a Dask scheduler (and for its first worker) before giving up.
DEFAULT_CONNECT_TIMEOUT = 5.0


class LaunchError(ScenarioError):
    """An executor that cannot be used: a bad option, or a scheduler that does not answer."""

    heading = "cannot start the executor"


@dataclass(frozen=True)
class LaunchSpec:
    """Where to run jobs, as the command line gives it.

    Attributes
    ----------
    executor : {"local", "dask"}
        ``local``: this process (``workers = 1``) or a process pool of ``workers``; ``dask``: a
        Dask cluster at ``scheduler`` or ``scheduler_file``.
    workers : int
        Local worker processes (``local`` only; a Dask cluster has its own).
    scheduler : str, optional
        Dask scheduler address, e.g. ``tcp://127.0.0.1:8786``.
    scheduler_file : str, optional
        A scheduler file (``dask scheduler --scheduler-file PATH`` writes it).
    timeout : float
        Seconds to wait for the scheduler to answer and to have a worker [s].
    """

    executor: Literal["local", "dask"] = "local"
    workers: int = 1
    scheduler: str | None = None
    scheduler_file: str | None = None
    timeout: float = DEFAULT_CONNECT_TIMEOUT

    def problems(self) -> list[FieldProblem]:
        """What is wrong with these options (nothing is connected to find out)."""
        found = executor_problems(self.executor, self.workers)
        timeout = SCHEDULER_TIMEOUT.field_problem("--scheduler-timeout", self.timeout)
        if timeout is not None:
            found.append(timeout)
        if self.executor == "dask":
            if self.scheduler and self.scheduler_file:
                found.append(
                    FieldProblem(
                        "--scheduler", "given with --scheduler-file", "one of the two, not both"
                    )
                )
            elif not (self.scheduler or self.scheduler_file):
                found.append(
                    FieldProblem(
                        "--executor dask",
                        "no scheduler to send the jobs to",
                        "--scheduler ADDRESS or --scheduler-file PATH",
                    )
                )
        elif self.scheduler or self.scheduler_file:
            option = "--scheduler" if self.scheduler else "--scheduler-file"
            found.append(FieldProblem(option, "needs --executor dask", "--executor dask"))
        return found


class Launcher:
    """Runs jobs ``fn(*args)`` somewhere and hands back their results as they complete.

    Attributes
    ----------
    slots : int
        How many jobs run at once (a planner makes at least this many chunks to fill them).
    in_process : bool
        Jobs run in this process: they may take Python objects and report progress.
    shares_memory : bool
        Every slot runs on this machine, so a memory budget is shared among them.
    """

    slots: int = 1
    in_process: bool = False
    shares_memory: bool = True

    def results(
        self,
        fn: Callable[..., Any],
        jobs: Mapping[K, tuple],
        progress: Callable[[K], JobProgress | None] | None = None,
    ) -> Iterator[tuple[K, Any]]:
        """Run ``fn(*args)`` for every ``key, args`` of ``jobs``; yield ``(key, result)`` as
        each completes (in completion order). A job's exception is raised here; jobs not yet
        done are cancelled when the iteration stops early, however it stops.

        ``progress(key)`` gives the ``progress=`` callback of job ``key``; only
        :class:`InProcess` passes it (the others report a job when it is done).
        """
        raise NotImplementedError

    @property
    def description(self) -> dict[str, Any]:
        """Where the jobs run, as a manifest records it."""
        return {"executor": "local", "workers": self.slots}

    def close(self) -> None:
        """Release the workers (or the connection)."""

    def __enter__(self) -> Launcher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class InProcess(Launcher):
    """Every job in this process, one after the other, in the order given."""

    in_process = True

    def results(
        self,
        fn: Callable[..., Any],
        jobs: Mapping[K, tuple],
        progress: Callable[[K], JobProgress | None] | None = None,
    ) -> Iterator[tuple[K, Any]]:
        for key, args in jobs.items():
            report = progress(key) if progress is not None else None
            yield key, fn(*args, progress=report) if report is not None else fn(*args)


def _init_worker(threads: int, creator: int) -> None:
    """Initializer of a local pool worker: its kernel threads, and its end with the parent.

    SIGINT (Ctrl-C reaches every process of the terminal's process group) and SIGTERM (sent to
    the group by a service manager or ``timeout``) are the parent's to handle: it prints one
    line, keeps what is done and ends the workers, so a worker ignores both instead of printing
    a traceback of its own. It still ends with the parent (:func:`.workers.tie_to_parent`).
    """
    from ..simulation.driver import set_threads

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    tie_to_parent(creator)
    set_threads(threads)


class ProcessPool(Launcher):
    """Jobs in ``workers`` local processes, each with ``cores // workers`` kernel threads."""

    def __init__(self, workers: int):
        from ..simulation.driver import threads as kernel_threads

        self.slots = workers
        # `workers` processes of all-core thread pools would oversubscribe the machine.
        share = max(1, kernel_threads() // max(1, workers))
        self._pool = ProcessPoolExecutor(
            max_workers=workers, initializer=_init_worker, initargs=(share, os.getpid())
        )
        self._broken = False

    def results(
        self,
        fn: Callable[..., Any],
        jobs: Mapping[K, tuple],
        progress: Callable[[K], JobProgress | None] | None = None,
    ) -> Iterator[tuple[K, Any]]:
        pending: dict[Future, Any] = {self._pool.submit(fn, *args): k for k, args in jobs.items()}
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    key = pending.pop(future)
                    yield key, future.result()
        finally:
            if pending:
                self._broken = True
                for future in pending:
                    future.cancel()

    def close(self) -> None:
        if not self._broken:
            self._pool.shutdown(wait=True)
            return
        # Stopped early (an error, Ctrl-C, SIGTERM): the chunks still running would be
        # computed for nobody. The workers ignore SIGTERM, so they are killed; they hold no
        # files (only this process writes).
        processes = list((getattr(self._pool, "_processes", None) or {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            if process.is_alive():
                process.kill()
        for process in processes:
            process.join(timeout=5)


def _scheduler_address(spec: LaunchSpec) -> str:
    """The address of ``spec``'s scheduler (read from its scheduler file if given)."""
    if spec.scheduler:
        return spec.scheduler
    path = str(spec.scheduler_file)
    if not os.path.exists(path):
        raise LaunchError(
            path,
            [
                FieldProblem(
                    "--scheduler-file",
                    "does not exist",
                    "the file `dask scheduler --scheduler-file PATH` writes (start it first)",
                )
            ],
        )
    data = load_json_file(path, LaunchError)  # unreadable, not JSON: the reader's message
    address = data.get("address") if isinstance(data, dict) else None
    if not isinstance(address, str):
        raise LaunchError(
            path,
            [
                FieldProblem(
                    "--scheduler-file",
                    "is not a Dask scheduler file (no address in it)",
                    "the file `dask scheduler --scheduler-file PATH` writes",
                )
            ],
        )
    return address


def _unreachable(spec: LaunchSpec, address: str, why: str) -> LaunchError:
    option = "--scheduler" if spec.scheduler else "--scheduler-file"
    return LaunchError(
        address,
        [
            FieldProblem(
                option,
                f"no Dask scheduler answered at {address} ({why})",
                "the address of a running `dask scheduler` (check it is started and "
                "reachable), or a longer --scheduler-timeout",
            )
        ],
    )


def _probe(spec: LaunchSpec, address: str) -> None:
    """Ask the scheduler who it is, within ``spec.timeout``.

    Dask's own client waits for a peer that accepts the connection but never answers (a
    stopped process, another service on the port) with no time limit, and for a refused one
    until its 30 s connect timeout; so this asks first, with a deadline: a TCP connection
    (refused at once if nothing listens), then the scheduler's ``identity``.
    """
    import asyncio

    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.core import rpc

    try:
        scheme, location = parse_address(address)
        host, port = parse_host_port(location) if scheme == "tcp" else (None, None)
    except ValueError as exc:
        raise LaunchError(
            address,
            [FieldProblem("--scheduler", str(exc), "an address like tcp://HOST:8786")],
        ) from None
    if host is not None:
        try:
            socket.create_connection((host, port), timeout=spec.timeout).close()
        except OSError as exc:
            why = exc.strerror or f"no connection within {spec.timeout:g} s"
            raise _unreachable(spec, address, why.lower()) from None

    async def identity() -> dict[str, Any]:
        peer = rpc(address)
        try:
            return await peer.identity()
        finally:
            await peer.close_rpc()

    try:
        found = asyncio.run(asyncio.wait_for(identity(), spec.timeout))
    except (TimeoutError, OSError):
        raise _unreachable(spec, address, f"no answer within {spec.timeout:g} s") from None
    except Exception as exc:  # something answered, but not as a scheduler does
        raise _unreachable(spec, address, f"not a Dask scheduler: {exc}") from None
    if not isinstance(found, dict) or found.get("type") != "Scheduler":
        raise _unreachable(spec, address, "the peer is not a Dask scheduler")


class DaskCluster(Launcher):
    """Jobs as tasks of a Dask distributed cluster (only this process writes files)."""

    shares_memory = False  # each worker holds its own chunk, in its own memory

    def __init__(self, spec: LaunchSpec):
        require_extra("distributed", "--executor dask")
        from distributed import Client

        address = _scheduler_address(spec)
        _probe(spec, address)
        try:
            self._client = Client(address, timeout=spec.timeout, set_as_default=False)
        except (OSError, TimeoutError) as exc:  # it answered the probe, then went away
            raise _unreachable(spec, address, str(exc)) from None
        try:
            self._client.wait_for_workers(1, timeout=spec.timeout)
        except (OSError, TimeoutError):
            self._client.close()
            raise LaunchError(
                address,
                [
                    FieldProblem(
                        "--scheduler",
                        f"the scheduler at {address} has no worker after {spec.timeout:g} s",
                        "start workers (dask worker ADDRESS), or a longer --scheduler-timeout",
                    )
                ],
            ) from None
        self.slots = max(1, sum(self._client.nthreads().values()))
        self._address = address
        self._token = f"quadsim-{os.getpid()}-{time.monotonic_ns()}"
        self._submitted = 0

    @property
    def description(self) -> dict[str, Any]:
        return {"executor": "dask", "scheduler": self._address, "workers": self.slots}

    def results(
        self,
        fn: Callable[..., Any],
        jobs: Mapping[K, tuple],
        progress: Callable[[K], JobProgress | None] | None = None,
    ) -> Iterator[tuple[K, Any]]:
        from distributed import as_completed

        keys: dict[Key, K] = {}  # task key -> job key
        futures = []
        for key, args in jobs.items():
            # A task key names one result on the scheduler: every job gets a key of its own
            # for the life of the connection (a key used again could be answered with the
            # result of the job that had it before).
            self._submitted += 1
            future = self._client.submit(fn, *args, key=f"{self._token}-{self._submitted}")
            keys[future.key] = key
            futures.append(future)
        remaining = set(futures)
        try:
            for future in as_completed(futures, loop=self._client.loop):
                remaining.discard(future)
                result = future.result()
                future.release()
                yield keys[future.key], result
        finally:
            if remaining:
                self._client.cancel(list(remaining))

    def close(self) -> None:
        self._client.close()


def open_launcher(spec: LaunchSpec) -> Launcher:
    """The launcher of ``spec``, connected (a scheduler is reached, or refused, here).

    Raises
    ------
    LaunchError
        For options that do not go together, a scheduler file that is missing or not one, a
        scheduler that does not answer within ``spec.timeout`` or has no worker, and Dask not
        installed.
    """
    problems = spec.problems()
    if problems:
        raise LaunchError("executor", problems)
    if spec.executor == "dask":
        return DaskCluster(spec)
    if spec.workers > 1:
        return ProcessPool(spec.workers)
    return InProcess()
