"""Compile errors of a controller's loop, read for the law's author: what failed, and where.

numba reports a law that does not compile in nopython mode with its typing or lowering
trace, often a hundred lines in which the law's own line is hard to find. :func:`compile_error`
turns such an error into a :class:`~quadsim.foundation.errors.ControllerError` whose first
line names the controller type, the file and line of the law that failed and a plain-language
reading of the common cases, with numba's own text after it:

====================================  ========================================================
numba says                            the reading
====================================  ========================================================
``zeros``, ``empty``, ... not found   the law allocates an array; take a view of ``work``
for a signature; "Only accept
returning of array passed into the
function"; "NRT required"
``NameError: name 'X' is not          ``X`` is a global numba cannot freeze as a constant
defined``; "Untyped global name"      (a Python object such as a ``ParamLayout``), or a plain
                                      Python function without ``@jit``
"Use of unsupported NumPy function";  a numpy function numba does not compile
"Unknown attribute ... Module(numpy"
"No implementation of function ...    a call with arguments of types it does not take
found for signature"; "Invalid use
of"
"Cannot unify"                        a variable of two types on two paths
====================================  ========================================================
"""

from __future__ import annotations

import inspect
import linecache
import os
import re
from pathlib import Path
from typing import Any

from ..foundation.errors import ControllerError, FieldProblem
from .base import Controller
from .dry_run import type_label

__all__ = ["compile_error", "explain", "run_error"]

_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_LOCATIONS = (
    re.compile(r'File "([^"]+)", line (\d+)'),
    re.compile(r"at (\S+\.py) \((\d+)\)"),
)
_ALLOCATING = ("zeros", "empty", "ones", "full", "array", "arange", "linspace", "zeros_like",
               "empty_like", "ones_like", "full_like", "copy", "concatenate", "stack")  # fmt: skip
_QUADSIM = Path(__file__).resolve().parents[1]


def _law_function(cls: type[Controller]) -> Any:
    return getattr(cls.law, "py_func", cls.law)


def _locations(text: str) -> list[tuple[str, int]]:
    """Every ``(file, line)`` numba's text names, in order, files made absolute."""
    found: list[tuple[int, str, int]] = []
    for pattern in _LOCATIONS:
        for match in pattern.finditer(text):
            found.append((match.start(), match.group(1), int(match.group(2))))
    out = []
    for _, name, line in sorted(found):
        path = Path(name)
        if not path.is_absolute():
            path = Path(os.getcwd()) / path
        out.append((str(path.resolve()), line))
    return out


def _where(cls: type[Controller], text: str) -> tuple[str, int | None]:
    """The place to blame: a line of the law's own file, else of another file outside numba
    and quadsim (a helper of the plugin), else quadsim's, else the law's file."""
    law_file = str(Path(_law_function(cls).__code__.co_filename).resolve())
    locations = _locations(text)
    for path, line in locations:
        if path == law_file:
            return path, line
    import numba  # loaded: a compile error is numba's

    numba_dir = str(Path(numba.__file__).resolve().parent)
    for path, line in locations:
        if not path.startswith(numba_dir) and not path.startswith(str(_QUADSIM)):
            return path, line
    for path, line in locations:
        if not path.startswith(numba_dir):
            return path, line
    return law_file, None


def _line_of(function: Any, name: str) -> int | None:
    """The first line of ``function``'s source that uses ``name``."""
    try:
        lines, first = inspect.getsourcelines(function)
    except (OSError, TypeError):
        return None
    for offset, text in enumerate(lines):
        if re.search(rf"\b{re.escape(name)}\b", text.split("#")[0]) and offset > 0:
            return first + offset
    return None


def explain(text: str, law_globals: dict[str, Any]) -> str:
    """The plain-language reading of numba's ``text`` (see the module docstring)."""
    name_error = re.search(r"NameError: name '(\w+)' is not defined", text) or re.search(
        r"Untyped global name '(\w+)'", text
    )
    if name_error:
        name = name_error.group(1)
        if name in law_globals:
            value = law_globals[name]
            if callable(value) and not hasattr(value, "py_func"):
                return (f"calls {name}, a plain Python function: decorate it with "
                        "quadsim.jit.jit")  # fmt: skip
            return (
                f"uses the global {name}, a {type(value).__name__}, which numba cannot freeze "
                f"as a compile-time constant: only numbers, tuples of numbers and @jit "
                f"functions can be globals of a law (read a ParamLayout's offsets into "
                f"module-level ints, LAM = LAYOUT.lam, and use those)"
            )
        return f"uses the name {name}, which is not defined in the law's module"
    called = re.search(r"Function\(<(?:built-in )?function (\w+)", text)
    allocating = "Only accept returning of array" in text or "NRT required" in text
    if (called and called.group(1) in _ALLOCATING) or allocating:
        what = f"np.{called.group(1)}" if called else "a list or a new array"
        return (
            f"allocates an array ({what}): the compiled loop runs without numba's memory "
            "manager and a law runs once per lane and sample, so it allocates nothing; take a "
            "view of the scratch instead, e.g. x = work[0:4] (N_WORK floats)"
        )
    unsupported = re.search(r"Use of unsupported NumPy function '([\w.]+)'", text) or re.search(
        r"Unknown attribute '(\w+)' of type Module\(<module 'numpy'", text
    )
    if unsupported:
        return (
            f"calls numpy's {unsupported.group(1)}, which numba does not compile: write it with "
            "math, loops and indexing (or an @jit helper)"
        )
    unify = re.search(r"Cannot unify (.+?) and (.+?) for '(\w+)[.\w]*'", text)
    if unify:
        return (
            f"gives {unify.group(3)} values of two types ({unify.group(1)} and {unify.group(2)}) "
            "on different paths: give it one type (e.g. 0.0, not 0)"
        )
    signature = re.search(r">>> (\S+\(.*\))", text)
    if "No implementation of function" in text or "Invalid use of" in text:
        call = signature.group(1) if signature else "a function"
        return f"calls {call}: numba has no version of it for arguments of these types"
    first = next((line.strip() for line in text.splitlines() if line.strip()), "")
    return f"does not compile in numba's nopython mode ({first})"


def compile_error(cls: type[Controller], error: BaseException) -> ControllerError:
    """The :class:`ControllerError` for a compile error of the loop of ``cls``."""
    text = _ANSI.sub("", str(error))
    path, line = _where(cls, text)
    name_error = re.search(r"NameError: name '(\w+)' is not defined", text)
    if line is None and name_error:  # numba names no line for a global it cannot freeze
        line = _line_of(_law_function(cls), name_error.group(1))
    reading = explain(text, getattr(_law_function(cls), "__globals__", {}))
    where = f"{path}:{line}" if line is not None else path
    code = linecache.getline(path, line).strip() if line is not None else ""
    quoted = f" ({code})" if code else ""
    detail = f"numba's report ({type(error).__name__}):\n{text.strip()}"
    return ControllerError(
        f"{type_label(cls)}: its loop does not compile",
        [FieldProblem(f"{where}{quoted}", reading)],
        detail,
    )


def run_error(cls: type[Controller], error: BaseException) -> ControllerError:
    """The :class:`ControllerError` for an exception raised by the compiled loop of ``cls``
    while it runs: with ``NUMBA_BOUNDSCHECK=1``, numba's ``IndexError`` for an index outside
    an array, which names neither the array nor the line; the law's Python form does."""
    hint = (
        "run the law's Python form on arrays of its declared sizes to see which array and "
        "line (quadsim.testing.law_arguments and law_python_form, docs/controllers.md rule 6)"
    )
    return ControllerError(
        f"{type_label(cls)}: its loop raised {type(error).__name__}: {error}",
        [FieldProblem(f"law in {_law_function(cls).__code__.co_filename}", hint)],
    )
