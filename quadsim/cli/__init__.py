"""The ``quadsim`` command line: wiring of the library's commands, no decisions of its own.

One module per command group (:mod:`.run`, :mod:`.results`, :mod:`.sweep`, :mod:`.tune`), each
registering its commands on the one typer app of :mod:`.app`; :mod:`.render` prints tables.
Every module imports only what the command line needs to start; a command imports the library
it drives when it runs, so ``quadsim --version`` loads neither numba nor pandas.
"""

from . import results, run, sweep, tune  # noqa: F401  (each registers its commands)
from .app import app

__all__ = ["app"]
