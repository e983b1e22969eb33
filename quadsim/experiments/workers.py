"""Worker processes that end with the process that started them.

A :class:`concurrent.futures.ProcessPoolExecutor` worker blocks on a queue whose pipe the
other workers hold open too, so when the parent is killed (SIGKILL, or SIGTERM, whose default
action skips every clean-up) nothing ever tells the workers: they stay, each with a share of
the machine's cores and memory, finishing chunks nobody will write. :func:`tie_to_parent`,
called in the worker's initializer, ends the worker when its parent goes:

* on Linux, ``prctl(PR_SET_PDEATHSIG, SIGKILL)``: the kernel kills the worker the moment the
  parent exits, even inside a compiled loop;
* everywhere, a daemon thread that polls ``os.getppid()`` every :data:`POLL_S` seconds and
  exits when it changes (the worker was re-parented: its parent died). It needs the GIL, so it
  may wait for a compiled kernel that holds it; on Linux the kernel's signal comes first.

A worker writes no files (only the parent does), so ending it abruptly loses nothing.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time

__all__ = ["POLL_S", "tie_to_parent"]

#: Interval of the watchdog's look at the parent pid [s].
POLL_S = 0.5

#: From <linux/prctl.h>.
_PR_SET_PDEATHSIG = 1


def _parent_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, another user's (a reused pid): not our parent
        return False
    return True


def _set_pdeathsig() -> bool:
    """Ask the Linux kernel to SIGKILL this process when its parent exits; True if set."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch(parent: int) -> None:
    while True:
        time.sleep(POLL_S)
        if os.getppid() != parent:
            os._exit(1)  # no clean-up wanted: the worker holds nothing to flush


def tie_to_parent(creator: int) -> None:
    """End this (worker) process when its parent ends.

    Parameters
    ----------
    creator : int
        Pid of the process that created the pool. With the ``fork`` and ``spawn`` start
        methods it is the parent; with ``forkserver`` the parent is the fork server, which
        itself ends with the creator.
    """
    _set_pdeathsig()
    parent = os.getppid()
    # The parent may have died before the line above: then this process has been re-parented
    # already (to init or a subreaper) and no signal will come.
    if parent != creator and not _parent_alive(creator):
        os._exit(1)
    threading.Thread(
        target=_watch, args=(parent,), name="quadsim-parent-watch", daemon=True
    ).start()
