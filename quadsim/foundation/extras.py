"""Optional extras: which feature needs which, and one message with the pip command if missing.

The extras are those of ``pyproject.toml`` (``[project.optional-dependencies]``):

========================  ===============  =================================
feature                   extra            modules
========================  ===============  =================================
``plot``, ``report``      ``plot``         matplotlib
``sweep --executor dask`` ``distributed``  dask, distributed
``tune`` with ``cma``     ``cma``          cma
========================  ===============  =================================

A feature checks its extra with :func:`require_extra` before any work, so a missing module is
one :class:`MissingExtraError` (the command line exits 2 on it), never a
``ModuleNotFoundError`` traceback after minutes of simulation.
"""

from __future__ import annotations

import importlib

from .errors import FieldProblem, InputError

__all__ = ["EXTRAS", "MissingExtraError", "install_command", "require_extra"]


#: The modules of each extra that quadsim imports (the extra's name -> module names).
EXTRAS: dict[str, tuple[str, ...]] = {
    "plot": ("matplotlib",),
    "distributed": ("dask", "distributed"),
    "cma": ("cma",),
}


class MissingExtraError(InputError):
    """A feature whose optional extra is not installed."""

    heading = "needs an optional extra that is not installed"


def install_command(extra: str) -> str:
    """The command that installs ``extra`` (quoted: ``[`` is a pattern in zsh and others)."""
    return f"pip install 'quadsim[{extra}]'"


def require_extra(extra: str, feature: str) -> None:
    """Import the modules of ``extra``, or raise :class:`MissingExtraError` for ``feature``.

    Parameters
    ----------
    extra : str
        A key of :data:`EXTRAS`.
    feature : str
        What needs it, as the user asked for it (e.g. ``"quadsim plot"``).

    Raises
    ------
    MissingExtraError
        Naming the feature, the missing module and the install command.
    """
    for module in EXTRAS[extra]:
        try:
            importlib.import_module(module)
        except ImportError as exc:
            reason = "is not installed" if exc.name == module else f"cannot be imported ({exc})"
            problem = FieldProblem(
                module, f"{reason}; it comes with the '{extra}' extra", install_command(extra)
            )
            raise MissingExtraError(feature, [problem]) from None
