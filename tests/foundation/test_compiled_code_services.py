"""The services of quadsim.foundation.jit around compiled code: the Python form of a @jit
function, the build flags in the loops' cache names, the one-line compile notice and the
translation of compile errors; errors that pickle intact (sweep workers raise them)."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from quadsim.foundation import jit
from quadsim.foundation.errors import ControllerError, FieldProblem, ScenarioError


@jit.jit(inline="always")
def _inner(a, i):
    return a[i]


@jit.jit
def _outer(a, i):
    return 2.0 * _inner(a, i)


def test_python_form_replaces_every_jit_callee_by_its_python_form():
    form = jit.python_form(_outer)
    assert form(np.arange(3.0), 2) == 4.0
    inner = form.__globals__["_inner"]
    assert inner is not _inner and not isinstance(inner, jit.LazyFunction)
    assert inner.__code__ is _inner.py_func.__code__  # the same code, run by Python
    with pytest.raises(IndexError):  # numpy's index checks, where compiled code has none
        form(np.arange(3.0), 3)
    # A substitute replaces a callee by identity, wherever it is reached.
    stand_in = jit.python_form(_outer, {_inner: lambda a, i: -1.0})
    assert stand_in(np.arange(3.0), 0) == -2.0


def test_loop_cache_names_carry_the_bounds_check_setting(monkeypatch):
    numba = jit.numba_module()
    monkeypatch.setattr(numba.config, "BOUNDSCHECK", 0)
    off = jit.source_digest(("quadsim",))
    monkeypatch.setattr(numba.config, "BOUNDSCHECK", 1)
    on = jit.source_digest(("quadsim",))
    # numba's own cache index does not depend on NUMBA_BOUNDSCHECK: without this a bounds-
    # checked run would load the unchecked loop from the cache.
    assert off != on


def test_the_compile_notice_is_one_line_and_silent_on_a_cache_hit(tmp_path):
    module = tmp_path / "noticed.py"
    module.write_text(
        textwrap.dedent("""
        import numpy as np
        from quadsim.foundation.jit import GuardedDispatcher, numba_module

        def twice(a):
            a[0] = 2.0 * a[0]

        numba = numba_module()
        guarded = GuardedDispatcher(numba.njit(cache=True)(twice), "the twice function",
                                    lambda error: RuntimeError("unreachable"))
        guarded(np.ones(1))
        guarded(np.ones(1))
    """)
    )
    env = {**os.environ, "QUADSIM_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(tmp_path)}
    env.pop("NUMBA_CACHE_DIR", None)
    command = [sys.executable, "-c", "import noticed"]
    runs = [subprocess.run(command, capture_output=True, text=True, env=env, timeout=300,
                           check=True) for _ in range(2)]  # fmt: skip
    assert runs[0].stderr == "quadsim: compiling the twice function (first use only)\n"
    assert runs[1].stderr == ""  # loaded from the disk cache: no compilation, no notice


_SHARED_FUNCTION = """
import numpy as np
import quadsim.foundation.jit as jit

jit.NOTICE_AFTER, jit.WAIT_AT_MOST = {notice_after}, {wait_at_most}

def twice(a):
    a[0] = 2.0 * a[0]

numba = jit.numba_module()
guarded = jit.GuardedDispatcher(numba.njit(cache=True)(twice), "the twice function",
                                lambda error: RuntimeError("unreachable"))
"""

# Takes the function's compile lock, compiles it into the disk cache without the guard, and
# holds the lock until its stdin is closed.
_HOLDER = """
import sys
import numpy as np
from quadsim.foundation.jit import compile_lock
from shared_fn import guarded

with compile_lock(guarded.lock_name, "the twice function"):
    guarded._dispatcher(np.ones(1))
    print("held", flush=True)
    sys.stdin.read()
"""

_USER = """
import numpy as np
from shared_fn import guarded

a = np.full(1, 3.0)
guarded(a)
print(a[0])
"""


def _while_another_holds_the_lock(
    tmp_path, notice_after: float, wait_at_most: float, release: bool
) -> tuple[list[str], subprocess.CompletedProcess]:
    """Run _USER while _HOLDER holds the compile lock: the user's first stderr line (read
    while the lock is held) and how the user ended (after the lock's release if
    ``release``)."""
    module = _SHARED_FUNCTION.format(notice_after=notice_after, wait_at_most=wait_at_most)
    (tmp_path / "shared_fn.py").write_text(module)
    env = {**os.environ, "QUADSIM_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(tmp_path)}
    env.pop("NUMBA_CACHE_DIR", None)
    pipes = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE, "text": True, "env": env}
    holder = subprocess.Popen([sys.executable, "-c", _HOLDER], stdin=subprocess.PIPE, **pipes)
    user = None
    try:
        assert holder.stdout.readline() == "held\n", holder.stderr.read()
        user = subprocess.Popen([sys.executable, "-c", _USER], **pipes)
        first = [user.stderr.readline()]
        if release:
            assert user.poll() is None  # still waiting while the lock is held
            holder.stdin.close()
        out, err = user.communicate(timeout=300)
    finally:
        for proc in (holder, user):
            if proc is not None and proc.poll() is None:
                proc.kill()
    return first, subprocess.CompletedProcess(_USER, user.returncode, out, err)


WAITING = "quadsim: waiting for the twice function, which another process is compiling\n"


def test_a_process_waits_for_the_compilation_of_another_and_loads_its_result(tmp_path):
    # One compilation for both (the workers of a parallel test run, a sweep's executors): the
    # second says it waits, then loads what the first compiled.
    first, user = _while_another_holds_the_lock(tmp_path, 0.5, 300.0, release=True)
    assert first == [WAITING]
    assert user.returncode == 0 and user.stdout == "6.0\n"
    assert user.stderr == ""  # loaded what the holder compiled: no compile notice of its own


def test_a_process_compiles_itself_when_the_lock_stays_held(tmp_path):
    # A holder that never lets go (stopped with Ctrl-Z, stuck) is waited for WAIT_AT_MOST.
    first, user = _while_another_holds_the_lock(tmp_path, 0.5, 2.0, release=False)
    assert first == [WAITING]
    assert user.returncode == 0 and user.stdout == "6.0\n"
    assert user.stderr.splitlines() == [
        "quadsim: the twice function is still locked by another process after 2 s; compiling"
        " it here",
    ]  # loaded from the cache the holder wrote: numba finds it there when it compiles


def test_a_compile_error_is_translated_and_numba_s_traceback_left_out():
    numba = jit.numba_module()

    def allocates(a):
        a[0] = np.zeros(3)[0]

    seen = []

    def translate(error):
        seen.append(error)
        return ValueError("explained")

    guarded = jit.GuardedDispatcher(numba.njit(_nrt=False)(allocates), "x", translate)
    with pytest.raises(ValueError, match="explained") as caught:
        guarded(np.ones(1))
    assert caught.value.__cause__ is None and caught.value.__suppress_context__
    assert type(seen[0]).__name__ == "TypingError"


class _Compiled:
    """A stand-in dispatcher that has compiled (it has a signature) and raises ``error``."""

    signatures = ["(float64[::1],)"]

    def __init__(self, error: BaseException):
        self.error = error

    def __call__(self, *args):
        raise self.error


def test_a_machine_error_passes_untranslated_and_a_run_error_is_translated():
    def translate_run(error):
        return ValueError(f"law: {error}")

    for error in (OSError(27, "File too large"), MemoryError()):
        guarded = jit.GuardedDispatcher(_Compiled(error), "y", RuntimeError, False, translate_run)
        with pytest.raises(type(error)) as caught:
            guarded(np.ones(1))
        assert caught.value is error  # for the storage errors to report a full disk as such
    guarded = jit.GuardedDispatcher(_Compiled(IndexError("index 9")), "y", RuntimeError, False,
                                    translate_run)  # fmt: skip
    with pytest.raises(ValueError, match="law: index 9"):
        guarded(np.ones(1))


def test_input_errors_pickle_with_their_fields():
    problems = [FieldProblem("law at x.py:3", "writes state[2]")]
    for error in (ScenarioError("a.yaml", problems), ControllerError("type 'x'", problems, "more")):
        copy = pickle.loads(pickle.dumps(error))
        assert type(copy) is type(error) and copy.format() == error.format()
        assert copy.problems == problems
