"""The ``quadsim`` command (and ``python -m quadsim``): the typer app, with Ctrl-C handled.

Ctrl-C ends every command with exit status 130 and one line on stderr, wherever it lands:
in the first second, while numpy, pandas and numba are imported (hence the imports happen
inside :func:`main`, and nothing heavy is imported by this module or by ``quadsim``), or
later, in a command, where typer would otherwise exit 130 without a word.
"""

from __future__ import annotations

import gc
import signal
import sys
from collections.abc import Sequence

#: Exit status after Ctrl-C: 128 + SIGINT, what a shell reports for an interrupted command.
EXIT_INTERRUPTED = 130


def interrupted_message(argv: Sequence[str]) -> str:
    """The one line printed after Ctrl-C; for ``sweep`` it says how to resume."""
    # The only option before the command is --version (no value): the command is the first
    # argument that is not an option.
    command = next((a for a in argv if not a.startswith("-")), "")
    if command == "sweep":
        return (
            "quadsim sweep: interrupted; completed chunks are kept, re-run the same command "
            "to resume the sweep"
        )
    return f"quadsim{' ' + command if command else ''}: interrupted"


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


def main(argv: Sequence[str] | None = None) -> None:
    """Run the command line on ``argv`` (default ``sys.argv[1:]``) and exit."""
    args = list(sys.argv[1:] if argv is None else argv)
    interrupted = False

    def on_sigint(signum: int, frame: object) -> None:
        nonlocal interrupted
        interrupted = True
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, on_sigint)
    try:
        from .cli import app

        app(args=args)  # standalone mode: always ends in SystemExit
    except KeyboardInterrupt:
        pass
    except SystemExit as exc:
        # typer turns a KeyboardInterrupt in a command into a silent exit 130. Any other exit
        # stands, even after a Ctrl-C: the command finished its own way (an interrupt that
        # some library swallowed did not stop it).
        if not (interrupted and exc.code == EXIT_INTERRUPTED):
            skip_final_collections()
            raise
    # A second Ctrl-C must not turn the message into a traceback.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    print(interrupted_message(args), file=sys.stderr, flush=True)
    sys.exit(EXIT_INTERRUPTED)


if __name__ == "__main__":  # pragma: no cover
    main()
