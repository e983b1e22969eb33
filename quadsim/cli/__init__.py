"""The ``quadsim`` command line: wiring of the library's commands, no decisions of its own."""

from .app import app

__all__ = ["app"]
