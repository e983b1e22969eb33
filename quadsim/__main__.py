"""The ``quadsim`` command (and ``python -m quadsim``): the typer app, with signals handled.

Ctrl-C (SIGINT) and SIGTERM end every command the same way, wherever they land: in the first
second, while numpy, pandas and numba are imported (hence the imports happen inside
:func:`main`, and nothing heavy is imported by this module or by ``quadsim``), or later, in a
command, where typer would otherwise exit 130 without a word and SIGTERM's default action
would end the process with no clean-up at all. The signal raises :class:`KeyboardInterrupt` in
the main thread, so every ``finally`` runs: temporary files and ``.partial`` folders of this
process are removed (:mod:`quadsim.foundation.storage`), a resumable job's lock is released and
its pool workers are ended; what is complete stays (chunks, tuning batches), and re-running
the same command resumes. Then one line goes to stderr and the exit status is the shell's for
that signal: 130 after SIGINT, 143 after SIGTERM.

A closed pipe is quiet: ``quadsim run ... | head -1`` ends with exit status 141 (128 + SIGPIPE,
what a shell reports for a command killed by SIGPIPE, as ``cat`` would be), no traceback and no
"Exception ignored" line. Output that nobody reads is not an error of the command, but it did
not finish writing it either, so the status is not 0 (``set -o pipefail`` sees it). The
results a command writes to files are complete by then (they are written before anything is
printed), or, for a pipe that closes mid-sweep, cleaned up and resumable as after SIGTERM.
"""

from __future__ import annotations

import gc
import os
import signal
import sys
from collections.abc import Sequence

#: Exit status after Ctrl-C: 128 + SIGINT, what a shell reports for an interrupted command.
EXIT_INTERRUPTED = 130
#: Exit status after SIGTERM: 128 + SIGTERM.
EXIT_TERMINATED = 128 + signal.SIGTERM
#: Exit status after writing to a closed pipe: 128 + SIGPIPE.
EXIT_BROKEN_PIPE = 141

#: What a stopped resumable command keeps, by command.
_KEPT = {
    "sweep": "completed chunks are kept, re-run the same command to resume the sweep",
    "tune": "evaluated batches are kept, re-run the same command to resume the tuning",
}


def interrupted_message(argv: Sequence[str], signum: int = signal.SIGINT) -> str:
    """The one line printed after Ctrl-C or SIGTERM; for sweep and tune it says how to resume."""
    # The only option before the command is --version (no value): the command is the first
    # argument that is not an option.
    command = next((a for a in argv if not a.startswith("-")), "")
    how = "terminated" if signum == signal.SIGTERM else "interrupted"
    kept = f"; {_KEPT[command]}" if command in _KEPT else ""
    return f"quadsim{' ' + command if command else ''}: {how}{kept}"


def skip_final_collections() -> None:
    """Let the interpreter's exit skip the cyclic garbage collector (:func:`gc.freeze`).

    Called once the command has finished: every file it wrote is closed (and renamed into
    place), and what is left would be torn down by the process's end anyway. At exit the
    collector walks every object numba, pydantic and the rest made: measured 0.1-0.2 s of a
    1.2 s ``quadsim run``. Objects are still released by reference counting, and atexit
    handlers and thread joins still run; only garbage in reference cycles is left to the end
    of the process.
    """
    gc.freeze()


def _file_identity(file: int | str) -> tuple[int, int, int] | None:
    """What an open file descriptor or a path refers to (device, inode, special device)."""
    try:
        info = os.fstat(file) if isinstance(file, int) else os.stat(file)
    except OSError:
        return None
    return info.st_dev, info.st_ino, info.st_rdev


def _pipe_was_closed(stdout_before: tuple[int, int, int] | None) -> bool:
    """Whether a library met a closed pipe and exited 1 on its own: click then swaps the
    standard streams for wrappers that swallow the flush error; rich (typer's help and error
    panels) points stdout at /dev/null."""
    click_utils = sys.modules.get("click.utils")
    wrapper = getattr(click_utils, "PacifyFlushWrapper", None)
    if wrapper is not None and isinstance(sys.stdout, wrapper):
        return True
    now = _file_identity(1)
    return now != stdout_before and now == _file_identity(os.devnull)


def _flush_output() -> bool:
    """Flush stdout and stderr now; False if a reader closed one of them."""
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except BrokenPipeError:
        return False
    return True


def _exit_quietly_on_closed_pipe() -> None:
    """End with :data:`EXIT_BROKEN_PIPE`, nothing more written."""
    _silence_standard_streams()
    sys.exit(EXIT_BROKEN_PIPE)


def _silence_standard_streams() -> None:
    """Point stdout and stderr at /dev/null (the recipe of the ``signal`` docs), so that the
    interpreter's own flush at exit finds no closed pipe to complain about."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    for stream in (sys.__stdout__, sys.__stderr__):
        if stream is not None:
            try:
                os.dup2(devnull, stream.fileno())
            except (OSError, ValueError):
                pass
    os.close(devnull)


def main(argv: Sequence[str] | None = None) -> None:
    """Run the command line on ``argv`` (default ``sys.argv[1:]``) and exit."""
    args = list(sys.argv[1:] if argv is None else argv)
    stopped: int | None = None  # the signal that stopped the command
    stdout_before = _file_identity(1)

    def on_signal(signum: int, frame: object) -> None:
        nonlocal stopped
        stopped = signum
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        from .cli import app

        app(args=args)  # standalone mode: always ends in SystemExit
    except KeyboardInterrupt:
        pass
    except BrokenPipeError:
        _exit_quietly_on_closed_pipe()
    except SystemExit as exc:
        # typer turns a KeyboardInterrupt in a command into a silent exit 130. Any other exit
        # stands, even after a signal: the command finished its own way (an interrupt that
        # some library swallowed did not stop it).
        if not (stopped is not None and exc.code == EXIT_INTERRUPTED):
            if _pipe_was_closed(stdout_before) or not _flush_output():
                _exit_quietly_on_closed_pipe()
            skip_final_collections()
            raise
    except Exception:
        # After a signal, an error of the stopping itself (a worker pool that broke as its
        # workers were ended) is the signal's doing: one line, as for any stop.
        if stopped is None:
            raise
    # A second signal must not turn the message into a traceback.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    status = EXIT_TERMINATED if stopped == signal.SIGTERM else EXIT_INTERRUPTED
    try:
        print(interrupted_message(args, stopped or signal.SIGINT), file=sys.stderr, flush=True)
    except BrokenPipeError:  # nobody reads stderr any more: the status says it all
        _silence_standard_streams()
    sys.exit(status)


if __name__ == "__main__":  # pragma: no cover
    main()
