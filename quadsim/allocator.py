"""Tuning of the C allocator for the simulation's mid-sized temporaries (glibc only).

The far-field FFT blocks of the fractional operators (:mod:`quadsim.fractional.partitioned`)
and the lane blocks of :func:`quadsim.simulation.summarize` make temporaries of about 1-4 MB,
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
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

__all__ = ["tune_allocator"]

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
