"""Compile errors of a law read for its author: the type, the file and line, and a reading of
the common cases first, numba's own text after it.

Each case compiles a small function with numba as the loop does (no memory manager) and reads
the real error; the end-to-end path, a plugin's law in ``quadsim run``, is in
``tests/cli/test_broken_plugins.py``.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest

from quadsim.controllers.compile_errors import compile_error, explain
from quadsim.foundation.jit import numba_module

TABLE = {"a": 1.0}


def _helper(x):
    return x


def _allocates(a):
    scratch = np.zeros(4)
    a[0] = scratch[0]


def _makes_a_list(a):
    values = [0.0] * 4
    a[0] = values[0]


def _unsupported_numpy(a):
    a[0] = np.gradient(a)[0]


def _two_types(a):
    x = 0.0
    if a[0] > 0:
        x = (1, 2)
    a[0] = x


def _wrong_argument(a):
    a[0] = math.sqrt(a)


def _plain_python_helper(a):
    a[0] = _helper(a[0])


def _dict_global(a):
    a[0] = TABLE["a"]


CASES = [
    (_allocates, "scratch = np.zeros(4)", "allocates an array (np.zeros): the compiled loop runs "
     "without numba's memory manager"),
    (_makes_a_list, "values = [0.0] * 4", "allocates an array (a list or a new array)"),
    (_unsupported_numpy, "np.gradient(a)", "calls numpy's numpy.gradient, which numba does not "
     "compile"),
    (_two_types, "a[0] = x", "gives x"),
    (_wrong_argument, "math.sqrt(a)", "calls sqrt(array(float64, 1d, C)): numba has no version "
     "of it for arguments of these types"),
    (_plain_python_helper, "_helper(a[0])", "calls _helper, a plain Python function: decorate "
     "it with quadsim.jit.jit"),
    (_dict_global, 'TABLE["a"]', "uses the global TABLE, a dict, which numba cannot freeze as a "
     "compile-time constant"),
]  # fmt: skip


def _numba_error(function) -> Exception:
    numba = numba_module()
    try:
        numba.njit(_nrt=False)(function)(np.zeros(4))
    except Exception as error:
        return error
    raise AssertionError(f"{function.__name__} compiled")


class _Declaration:
    """Stands for a Controller class: compile_error reads ``type`` and ``law``."""

    def __init__(self, law):
        self.type = "toy_compile"
        self.law = law


@pytest.mark.parametrize(("law", "code", "reading"), CASES)
def test_the_first_line_names_type_file_line_and_a_reading(law, code, reading):
    error = compile_error(_Declaration(law), _numba_error(law))
    first = str(error).splitlines()[0]
    lines, start = inspect.getsourcelines(law)
    line = start + next(i for i, text in enumerate(lines) if code in text)
    assert first.startswith(
        f"controller type 'toy_compile': its loop does not compile: {__file__}:{line} ("
    )
    assert code in first and reading in first
    # numba's own report follows, after a blank line
    assert "\n\nnumba's report (" in str(error)


def test_the_cannot_unify_reading_names_both_types():
    text = str(_numba_error(_two_types))
    assert explain(text, {}).startswith("gives x")
    assert "float64" in explain(text, {}) and "on different paths: give it one type" in explain(
        text, {}
    )


def test_an_unknown_error_is_quoted_not_guessed():
    assert explain("Some new numba failure\nwith details", {}) == (
        "does not compile in numba's nopython mode (Some new numba failure)"
    )
