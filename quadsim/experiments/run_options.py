"""How a sweep or a tuning run is carried out, as against what it computes: where its chunks
run, in how many processes, in how much memory, and what is written beside the summary.

The allowed values of each option are defined here once (or, for the time-series decimation,
by the schema's ``output.decimation``); :func:`~quadsim.experiments.sweep_run.run_sweep` and
:func:`~quadsim.experiments.tuning.run_tune` check them before anything is written, and the
command line checks the same objects while it reads its options.
"""

from __future__ import annotations

import re
from typing import Any

from ..foundation.errors import FieldProblem
from ..foundation.ranges import Choices, Range
from .values import MAX_POINTS

__all__ = [
    "CHUNK_POINTS",
    "EXECUTORS",
    "MEMORY",
    "WORKERS",
    "chunk_budget",
    "decimation_range",
    "executor_problems",
    "parse_memory",
    "run_options_problems",
]

#: Where chunks may run: ``local`` (this process, or a process pool) or ``dask`` (a cluster).
EXECUTORS = Choices(("local", "dask"))

#: Local worker processes: at least one (1 runs the chunks in this process). The top is a
#: typo guard, above the core count of the largest single machines.
WORKERS = Range(int, 1, 512)

#: Points per chunk (``--chunk-points``): from one to the most a sweep may have.
CHUNK_POINTS = Range(int, 1, MAX_POINTS)

#: A memory budget [bytes]: at least one byte (a chunk always holds one point, whatever its
#: size), at most 1 PiB, a typo guard above any one machine's memory.
MEMORY = Range(int, 1, 2**50)

#: A size: a number, then optionally K, M, G or T (either case) and B or iB; all are powers of
#: 1024 (kB, MB, ... are read as KiB, MiB, ..., as memory is counted). A lone B is bytes; a
#: lower-case b (bits) is not read.
_MEMORY = re.compile(r"\s*(?P<number>\d+(?:\.\d+)?)\s*(?P<prefix>[kKmMgGtT]?)(?P<b>i?B)?\s*")
_MEMORY_ALLOWED = "a memory size from 1 byte to 1 PiB, e.g. 2GiB, 512MiB, 1.5G, 1000000"


def parse_memory(text: str | int) -> int:
    """``"2GiB"``, ``"512MB"``, ``"1.5G"`` or a whole number of bytes -> bytes.

    Raises
    ------
    ValueError
        For anything else: other units, signs, exponents, a fraction of a byte, zero and sizes
        beyond :data:`MEMORY`; the message says the value and what is allowed.
    """
    match = _MEMORY.fullmatch(text) if isinstance(text, str) else None
    if isinstance(text, int) and not isinstance(text, bool):
        size = text
    elif match is None or (match["b"] == "iB" and not match["prefix"]):
        raise ValueError(f"{text!r} is not {_MEMORY_ALLOWED}")
    else:
        scale = 1024 ** " KMGT".index(match["prefix"].upper() or " ")
        if scale == 1 and "." in match["number"]:
            raise ValueError(f"{text!r} is a fraction of a byte, not {_MEMORY_ALLOWED}")
        size = int(float(match["number"]) * scale)
    if MEMORY.problem(size) is not None:
        raise ValueError(f"{text!r} is not {_MEMORY_ALLOWED}")
    return size


def decimation_range() -> Range:
    """The range of a time-series decimation: the schema's ``output.decimation``."""
    from ..schema.scenario import OutputSpec

    return Range.of_field(OutputSpec, "decimation")


def executor_problems(kind: str, workers: int) -> list[FieldProblem]:
    """What is wrong with an ``--executor`` and ``--workers`` pair (empty if nothing)."""
    found = [
        EXECUTORS.field_problem("--executor", kind),
        WORKERS.field_problem("--workers", workers),
    ]
    return [p for p in found if p is not None]


def chunk_budget(max_memory: int, executor: str = "local", workers: int = 1) -> int:
    """Memory budget of one chunk [bytes]: ``max_memory`` shared by the local workers' chunks
    in flight (the workers of a Dask cluster have memory of their own)."""
    return max_memory // (workers if executor == "local" else 1)


def run_options_problems(
    *,
    max_memory: Any,
    max_points: int | None = None,
    executor: str = "local",
    workers: int = 1,
    timeseries: bool = False,
    decimation: int | None = None,
) -> list[FieldProblem]:
    """What is wrong with the options of running a sweep (empty if nothing).

    A ``decimation`` without ``timeseries`` would change nothing, and is refused rather than
    ignored.
    """
    found = [MEMORY.field_problem("--max-memory", max_memory)]
    if max_points is not None:
        found.append(CHUNK_POINTS.field_problem("--chunk-points", max_points))
    found += executor_problems(executor, workers)
    if decimation is not None:
        found.append(decimation_range().field_problem("--decimation", decimation))
        if not timeseries:
            found.append(
                FieldProblem(
                    "--decimation",
                    f"{decimation} has no effect without --timeseries",
                    "--timeseries with it, or no --decimation",
                )
            )
    return [p for p in found if p is not None]
