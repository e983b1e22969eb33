"""Memory for the simulation: glibc tuning for mid-sized temporaries, a pool for large arrays.

The far-field FFT blocks of the fractional operators (:mod:`quadsim.fractional.partitioned`)
and the lane blocks of :func:`quadsim.simulation.batch.summarize` make temporaries of about 1-4 MB,
thousands of times per run. glibc serves allocations above its mmap threshold (128 KiB at
start, raised on the fly up to 32 MiB) with fresh ``mmap`` pages and returns freed heap
memory above its trim threshold to the system, so most of those temporaries arrive as fresh
pages that the kernel must fault in and clear: at 4096 lanes x 2000 steps of FOSMC about 470 000
page faults in the time loop and 350 000 in ``summarize``, a second of system time per run on
the 2-core machine of ``docs/benchmarks.md``. Fixing the thresholds at their largest dynamic
values (mmap above 32 MiB, trim above 512 MiB of free heap) serves them from memory the process
already has: the faults drop to a few thousand, the loop from about 6.0 s to 5.5 s and
``summarize`` from 1.85 s to 1.4 s (measured with the lane-major records of that commit).

The cost is that up to 512 MiB of freed heap memory stays with the process for reuse instead of
going back to the system; arrays above 32 MiB (the records, the operator histories) are still
mapped and unmapped as before. Set ``QUADSIM_MALLOC_TUNING=0`` to leave the allocator alone.

Large arrays: :data:`POOL`
--------------------------
Arrays above glibc's 32 MiB mmap threshold (the records, the operators' histories and far-field
accumulators: about 600 MB at 4096 lanes x 500 steps of FOSMC) are mapped fresh by every batch
and unmapped after it, and each fresh page costs a fault and the kernel's clearing of it. On
the machine of ``docs/benchmarks.md`` that was 0.1-1.7 s of system time per 4096 x 500 batch,
varying from run to run with the state of the kernel's huge pages: the largest share, and
the noisiest, of the time loop. :func:`quadsim.simulation.batch.simulate` therefore takes these
arrays from :data:`POOL` and gives them back when it is done with them, so that the batches of a
sweep (which have one shape) reuse the same memory. The pool keeps at most :data:`POOL_SHARE` of the
physical memory idle; it takes back only an array nothing else refers to (checked by reference
count), and it is emptied whenever a batch needs the memory (``_check_memory``). Set
``QUADSIM_ARRAY_POOL=0`` to allocate every batch afresh.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import gc
import os
import sys
import threading
from collections import OrderedDict
from collections.abc import Iterator

import numpy as np

__all__ = ["POOL", "ArrayPool", "owner", "paused_collector", "tune_allocator"]


@contextlib.contextmanager
def paused_collector(kept: bool = False) -> Iterator[None]:
    """Python's cyclic garbage collector paused for the block (left as it was after).

    For code that makes many small container objects and keeps them (thousands of scenarios,
    the per-run lists of a batch): each collection the allocations trigger scans every
    object alive, a heap that grows as they are made (a full collection of a process holding
    4096 scenarios takes tens of milliseconds). What the block frees, reference counting frees
    as usual; only reference cycles wait for the next collection.

    With ``kept=True`` (for a block whose objects outlive it: the scenarios it returns), every
    object the collector tracks is moved to its oldest generation on the way out
    (``gc.freeze()`` then ``gc.unfreeze()``, two list splices). The objects made in the block
    are otherwise all in the youngest generation, and the first allocation after the block
    makes the collector scan them all and then scan them again in the middle generation:
    about 50 objects per scenario, a third of the time building thousands of scenarios takes
    (``benchmarks/bench_closed_loop.py --targets`` times it). In the oldest generation they
    are scanned by full collections only, as every long-lived object is; a reference cycle
    among them, or among the other young objects moved with them, is freed by the next full
    collection. A process that froze objects itself (``gc.freeze()`` before a fork) keeps them
    frozen: the block then moves nothing.
    """
    paused = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if kept and not gc.get_freeze_count():
            gc.freeze()
            gc.unfreeze()
        if paused:
            gc.enable()


#: mallopt parameters of glibc's malloc.h.
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
#: Allocations above this are mapped (glibc's largest dynamic mmap threshold on 64-bit) [bytes].
MMAP_THRESHOLD = 32 * 2**20
#: Free heap memory above this at the top of the heap is returned to the system [bytes].
TRIM_THRESHOLD = 512 * 2**20

_tuned: bool | None = None  # None: not tried yet in this process


def tune_allocator() -> bool:
    """Set glibc's mmap and trim thresholds for this process, once (see the module notes).

    Returns
    -------
    bool
        True if the thresholds are set (now or earlier); False on a C library without
        ``mallopt`` (macOS, Windows, musl) or when ``QUADSIM_MALLOC_TUNING=0``.
    """
    global _tuned
    if _tuned is None:
        _tuned = False
        if os.environ.get("QUADSIM_MALLOC_TUNING", "1") != "0":
            name = ctypes.util.find_library("c")
            try:
                mallopt = ctypes.CDLL(name).mallopt if name else None
            except (OSError, AttributeError):
                mallopt = None
            if mallopt is not None:
                mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
                mallopt.restype = ctypes.c_int
                # mallopt returns 1 on success.
                _tuned = bool(
                    mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)
                    and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)
                )
    return _tuned


#: Largest share of the physical memory the pool keeps idle.
POOL_SHARE = 0.125
#: Smaller arrays are left to malloc, which reuses them anyway (the mmap threshold).
POOL_MIN_BYTES = MMAP_THRESHOLD


def _physical_memory() -> int:
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 0


def owner(array: np.ndarray) -> np.ndarray:
    """The array that owns the memory of ``array`` (itself, or the base of a view)."""
    return array if array.base is None else array.base


class ArrayPool:
    """Idle large arrays, kept for the next batch that asks for the same size.

    Parameters
    ----------
    max_bytes : int, optional
        Most idle memory kept [bytes] (default :data:`POOL_SHARE` of the physical memory).
    min_bytes : int, optional
        Smallest array kept [bytes] (default :data:`POOL_MIN_BYTES`).

    Notes
    -----
    :meth:`empty` returns an array whose contents are undefined, as ``numpy.empty``; it is
    owned by the caller until :meth:`give` hands it back. An array is matched by byte size
    and reshaped, so it is only ever C-contiguous float64 or the dtype asked for.
    """

    def __init__(self, max_bytes: int | None = None, min_bytes: int = POOL_MIN_BYTES) -> None:
        self.max_bytes = int(POOL_SHARE * _physical_memory()) if max_bytes is None else max_bytes
        self.min_bytes = min_bytes
        self.reused = 0  # arrays served from idle memory so far
        # simulate() may run in several threads of one process (Dask worker threads): one
        # array must never be handed to two callers.
        self._lock = threading.Lock()
        self._idle: OrderedDict[int, list[np.ndarray]] = OrderedDict()
        self.enabled = os.environ.get("QUADSIM_ARRAY_POOL", "1") != "0"

    @property
    def idle_bytes(self) -> int:
        """Bytes held by idle arrays."""
        return sum(size * len(arrays) for size, arrays in self._idle.items())

    def empty(self, shape: tuple[int, ...], dtype: type = np.float64) -> np.ndarray:
        """An array of ``shape``: an idle one of the same byte size if any, else a new one."""
        reused = self._take(shape, dtype)
        return np.empty(shape, dtype=dtype) if reused is None else reused

    def zeros(self, shape: tuple[int, ...], dtype: type = np.float64) -> np.ndarray:
        """As :meth:`empty`, filled with zeros."""
        reused = self._take(shape, dtype)
        if reused is None:
            # Fresh memory: calloc's pages are zero already and are faulted in where they are
            # first written (the loop's threads), not here, serially.
            return np.zeros(shape, dtype=dtype)
        reused.fill(0)
        return reused

    def _take(self, shape: tuple[int, ...], dtype: type) -> np.ndarray | None:
        """An idle array of the byte size of ``shape`` x ``dtype``, viewed as such, or None."""
        kind = np.dtype(dtype)
        size = int(np.prod(shape, dtype=np.int64)) * kind.itemsize
        with self._lock:
            arrays = self._idle.get(size)
            if not arrays:
                return None
            held = arrays.pop()
            if not arrays:
                del self._idle[size]
            self.reused += 1
        # A view: the owner lives as long as it (and any view of it) does.
        return held.reshape(-1).view(kind).reshape(shape)

    def full(self, shape: tuple[int, ...], value: float) -> np.ndarray:
        """As :meth:`empty` (float64), filled with ``value``."""
        out = self.empty(shape)
        out.fill(value)
        return out

    def give(self, arrays: list[np.ndarray]) -> int:
        """Take back the arrays of ``arrays`` (emptying the list) that nothing else refers to.

        Pass the arrays that own their memory (``a.base is None``; for an array from
        :meth:`empty`, its ``base``), after dropping every view of them: views count as
        references to their base. An array still referred to elsewhere, or too small to be
        worth keeping, is simply dropped. Returns the number of arrays kept.
        """
        kept = 0
        while arrays:
            array = arrays.pop()
            # References now: ``array`` here and getrefcount's argument. Any other holder
            # (a view, a DataFrame, the caller) means someone may still read or write it.
            if (
                not self.enabled
                or sys.getrefcount(array) > 2
                or array.base is not None
                or not array.flags.c_contiguous
                or array.nbytes < self.min_bytes
            ):
                continue
            with self._lock:
                self._idle.setdefault(array.nbytes, []).append(array)
                self._idle.move_to_end(array.nbytes)
                kept += 1
                while self.idle_bytes > self.max_bytes and self._idle:
                    size, oldest = next(iter(self._idle.items()))
                    oldest.pop(0)
                    if not oldest:
                        del self._idle[size]
                    kept -= 1
            del array
        return max(kept, 0)

    def clear(self) -> None:
        """Let every idle array go (back to the system)."""
        with self._lock:
            self._idle.clear()


#: The pool :func:`quadsim.simulation.batch.simulate` allocates its large arrays from.
POOL = ArrayPool()
