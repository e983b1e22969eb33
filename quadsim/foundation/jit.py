"""Compiled code: the ``@jit`` decorator every per-step function of quadsim is written with.

quadsim's time loop is compiled by numba. Each control law, the plant, the rotor and sensor
models and the fractional operators are written once, as plain scalar Python functions
decorated with :func:`jit`, and the loop calls them per lane and sample.

Why a decorator of quadsim's own rather than ``numba.njit``:

1. **Start-up.** Importing numba costs about 0.3 s. ``@jit`` does not import it: the decorated
   function stays a plain Python object (:class:`LazyFunction`) until the first compiled loop
   is built, so ``quadsim --version``, ``--help`` and ``validate`` never load numba.
2. **The disk cache lives outside the package.** numba caches compiled code next to the source
   by default, i.e. in ``site-packages/quadsim/__pycache__``: files that survive
   ``pip uninstall`` (and then shadow an editable install as a namespace package) and that an
   unwritable installation cannot hold ("cannot cache function ...: no locator available").
   :func:`cache_dir` picks a user cache folder instead (``$QUADSIM_CACHE_DIR``, else
   ``$XDG_CACHE_HOME/quadsim``, else ``~/.cache/quadsim``, else a folder in the temporary
   directory); where none is writable, quadsim compiles without a disk cache.

Plugin controllers use the same decorator (``from quadsim.jit import jit``).

Two services for the code around a compiled function: :func:`python_form` gives the plain
Python form of a ``@jit`` function and of everything it calls (the first-use check of a
control law runs it on numpy arrays, and an author can debug a law with it), and
:class:`GuardedDispatcher` announces a compilation on one line while it runs, hands a
compile error to a translator that says what failed and where, and lets one process at a time
compile a function into the shared disk cache (:func:`compile_lock`): the others wait and load
it, rather than each compiling it again.
"""

from __future__ import annotations

import hashlib
import os
import re
import sys
import tempfile
import threading
import time
import types
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

try:
    import fcntl
except ImportError:  # not POSIX: processes compile without waiting for each other
    fcntl = None  # type: ignore[assignment]

__all__ = [
    "GuardedDispatcher",
    "LazyFunction",
    "bind_dispatchers",
    "build_flags",
    "cache_dir",
    "compile_lock",
    "compiled",
    "jit",
    "module_digest",
    "numba_module",
    "python_form",
    "source_digest",
]

_pending: list[LazyFunction] = []
#: SHA-256 of each module that defines ``@jit`` functions, of its file as it was imported.
_module_digests: dict[str, str] = {}
_cache_dir: Path | None | bool = False  # False: not decided yet; None: no usable folder
_numba: Any = None


class LazyFunction:
    """A function to be compiled by numba on first use (see the module docstring).

    Calling it from Python compiles it and calls the compiled version; referencing it from
    another ``@jit`` function makes numba type it as the compiled dispatcher.

    Attributes
    ----------
    py_func : callable
        The plain Python function.
    options : dict
        Options passed to ``numba.njit`` besides ``cache`` (e.g. ``inline="always"``).
    """

    def __init__(self, py_func: Callable[..., Any], options: dict[str, Any]):
        self.py_func = py_func
        self.options = options
        self._dispatcher: Any = None
        self.__name__ = py_func.__name__
        self.__qualname__ = py_func.__qualname__
        self.__module__ = py_func.__module__
        self.__doc__ = py_func.__doc__
        self.__wrapped__ = py_func

    @property
    def dispatcher(self) -> Any:
        """The numba dispatcher (compiling lazily; imports numba on first access)."""
        if self._dispatcher is None:
            numba = numba_module()
            options = dict(self.options)
            # A function without a source file (``python -c``, ``exec``) cannot be cached.
            source = Path(self.py_func.__code__.co_filename)
            cache = options.pop("cache", True) and cache_dir() is not None and source.is_file()
            self._dispatcher = numba.njit(cache=cache, **options)(self.py_func)
        return self._dispatcher

    def __call__(self, *args: Any) -> Any:
        return self.dispatcher(*args)

    def __repr__(self) -> str:
        return f"<quadsim.foundation.jit function {self.__module__}.{self.__qualname__}>"


def jit(func: Callable[..., Any] | None = None, **options: Any) -> Any:
    """Decorate a scalar per-step function for the compiled loop.

    Parameters
    ----------
    func : callable
        A function numba's nopython mode can compile: scalars, numpy arrays, tuples, and
        calls to other ``@jit`` functions.
    **options
        Passed to ``numba.njit`` (``inline="always"`` for small helpers, ``nogil=True``).
        ``cache=False`` keeps the function out of the disk cache: numba checks a cached
        function against its own file only, so a function called from Python whose compiled
        code takes in helpers of other modules (a test driver of the loop's pieces) can
        otherwise run stale code after those modules change. The compiled loops have no such
        problem: :func:`quadsim.simulation.loop.compiled_loop` names them by a digest of the
        modules they take code from (:func:`source_digest`; a ``@jit`` helper of a third
        package is the one thing it does not cover, ``docs/controllers.md`` rule 6).

    Returns
    -------
    LazyFunction
    """
    if func is None:
        return lambda f: jit(f, **options)
    lazy = LazyFunction(func, options)
    _pending.append(lazy)
    _record_module(func.__module__)
    return lazy


def _record_module(name: str) -> None:
    """Record the digest of module ``name`` and, outside quadsim, of every module of its
    top-level package imported so far: a plugin's law may read constants of a module that
    defines no ``@jit`` function (its offsets, say), which are frozen into the loop."""
    top = name.split(".")[0]
    if top == "quadsim":
        _record_file(name)
        return
    for other in [m for m in list(sys.modules) if m == top or m.startswith(top + ".")]:
        _record_file(other)
    _record_file(name)


def _record_file(name: str) -> None:
    # Read while the module is being imported: the digest is of the code that runs, even if
    # the file is edited later in the life of the process.
    if name in _module_digests:
        return
    module = sys.modules.get(name)
    path = getattr(module, "__file__", None)
    try:
        data = Path(path).read_bytes() if path else name.encode()
    except OSError:
        data = name.encode()
    _module_digests[name] = hashlib.sha256(data).hexdigest()


def module_digest(name: str) -> str | None:
    """SHA-256 of module ``name``'s file as it was imported, if recorded: quadsim's modules
    with ``@jit`` functions, and every module of another package imported before one of its
    ``@jit`` functions was defined."""
    return _module_digests.get(name)


def source_digest(packages: tuple[str, ...], extra: str = "") -> str:
    """A digest of the recorded modules (:func:`module_digest`) of ``packages`` (top-level
    names), as they were imported, and of ``extra``.

    The compiled loops are cached under names that carry it: numba checks a cached function
    against its own file only, while a loop inlines code of many modules. Once numba is
    imported, the digest also covers :func:`build_flags`: numba's index of a cached function
    does not, so a loop built with bounds checks would otherwise load one built without.
    """
    digest = hashlib.sha256((extra + build_flags()).encode())
    for name in sorted(_module_digests):
        if name.split(".")[0] in packages:
            digest.update(f"{name}:{_module_digests[name]};".encode())
    return digest.hexdigest()


def build_flags() -> str:
    """numba's settings that change the machine code of a function but not numba's cache key:
    ``NUMBA_BOUNDSCHECK`` and ``NUMBA_OPT`` (empty before numba is imported)."""
    if _numba is None:
        return ""
    config = _numba.config
    return f";boundscheck={config.BOUNDSCHECK};opt={config.OPT}"


def bind_dispatchers(namespace: dict[str, Any] | None = None) -> None:
    """Replace the :class:`LazyFunction` globals of every module with ``@jit`` functions (and
    of ``namespace``) by their numba dispatchers.

    numba inlines a callee declared ``inline="always"`` only if the global it resolves is a
    numba dispatcher; any other callable, a :class:`LazyFunction` included, it types through
    ``typeof`` and calls as a separate function (measured: the plant, the RK stages, the
    fractional step and the cascade stayed calls, each passing every array as a struct).
    Once numba is imported, nothing is gained by staying lazy, so the compiled loop calls
    this before compiling. Calling a dispatcher from Python works as calling the
    ``LazyFunction`` did.
    """
    spaces = [vars(module) for name in list(_module_digests)
              if (module := sys.modules.get(name)) is not None]  # fmt: skip
    if namespace is not None:
        spaces.append(namespace)
    for space in spaces:
        for key, value in list(space.items()):
            if isinstance(value, LazyFunction):
                space[key] = value.dispatcher


def compiled(func: Any) -> Any:
    """The numba dispatcher of a ``@jit`` function (or ``func`` itself if already compiled)."""
    return func.dispatcher if isinstance(func, LazyFunction) else func


def numba_module() -> Any:
    """Import numba once, after pointing its disk cache at :func:`cache_dir`."""
    global _numba
    if _numba is None:
        folder = cache_dir()
        if folder is not None and "NUMBA_CACHE_DIR" not in os.environ:
            os.environ["NUMBA_CACHE_DIR"] = str(folder)
        import numba
        from numba.extending import typeof_impl

        if folder is not None:
            # Also when numba was imported before, or NUMBA_CACHE_DIR names an unwritable folder.
            numba.config.CACHE_DIR = str(folder)  # type: ignore[attr-defined]  # set at run time

        @typeof_impl.register(LazyFunction)
        def _typeof_lazy(value: LazyFunction, context: Any) -> Any:
            # A @jit function referenced from compiled code is its dispatcher.
            return numba.typeof(value.dispatcher)

        _numba = numba
    return _numba


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=folder, prefix=".probe-", delete=True)
        probe.close()
    except OSError:
        return False
    return True


def cache_dir() -> Path | None:
    """The folder of numba's disk cache, or None when no candidate is writable.

    Candidates, first writable wins: ``$NUMBA_CACHE_DIR`` (numba's own variable),
    ``$QUADSIM_CACHE_DIR``, ``$XDG_CACHE_HOME/quadsim/numba``, ``~/.cache/quadsim/numba``,
    ``<tempdir>/quadsim-<uid>/numba``. Set ``QUADSIM_CACHE_DIR=""`` (empty) to disable the
    disk cache.
    """
    global _cache_dir
    if _cache_dir is not False:
        return _cache_dir  # type: ignore[return-value]
    candidates: list[Path] = []
    if os.environ.get("NUMBA_CACHE_DIR"):
        candidates.append(Path(os.environ["NUMBA_CACHE_DIR"]))
    if "QUADSIM_CACHE_DIR" in os.environ:
        value = os.environ["QUADSIM_CACHE_DIR"]
        candidates += [Path(value)] if value else []
        if not value:
            _cache_dir = None
            return None
    if os.environ.get("XDG_CACHE_HOME"):
        candidates.append(Path(os.environ["XDG_CACHE_HOME"]) / "quadsim" / "numba")
    try:
        candidates.append(Path.home() / ".cache" / "quadsim" / "numba")
    except RuntimeError:  # no home directory can be determined
        pass
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    candidates.append(Path(tempfile.gettempdir()) / f"quadsim-{uid}" / "numba")
    _cache_dir = next((c for c in candidates if _writable(c)), None)
    if _cache_dir is None:
        print(
            "quadsim: no writable cache folder (tried "
            + ", ".join(map(str, candidates))
            + "); compiling without a disk cache",
            file=sys.stderr,
        )
    return _cache_dir


# -- the Python form of compiled code ---------------------------------------------------------


def _python_function(value: Any) -> Callable[..., Any] | None:
    """The plain function behind a ``@jit`` function or a numba dispatcher, else None."""
    if isinstance(value, LazyFunction):
        return value.py_func
    py_func = getattr(value, "py_func", None)
    if callable(py_func) and type(value).__module__.startswith("numba"):
        return py_func
    return None


def _global_names(code: types.CodeType) -> set[str]:
    """Names a code object and the code nested in it (comprehensions, inner functions) may
    look up as globals."""
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _global_names(const)
    return names


def python_form(
    func: Callable[..., Any], substitutes: Mapping[Any, Any] | None = None
) -> Callable[..., Any]:
    """The plain-Python form of a ``@jit`` function and of every ``@jit`` function it calls.

    The result runs the same code object in Python, with each global of its module that is a
    ``@jit`` function (a :class:`LazyFunction` or a numba dispatcher) replaced by that
    function's own Python form, recursively. Nothing is compiled, and every array index is
    numpy's: an index outside an array raises ``IndexError`` where compiled code would read or
    write whatever memory lies there.

    Parameters
    ----------
    func : LazyFunction, numba dispatcher or function
    substitutes : mapping, optional
        Objects to replace wherever a function reached refers to them as a global, keyed by
        the object itself (a module, e.g. ``math``) or by the ``@jit`` function (its
        :class:`LazyFunction`, dispatcher or plain function): the value is used as it is.

    Returns
    -------
    callable
        A function of the same arguments. Globals are copied when it is made; module
        constants read later are those of that moment.
    """
    by_id = {}
    for key, value in (substitutes or {}).items():
        by_id[id(key)] = value
        inner = _python_function(key)
        if inner is not None:
            by_id[id(inner)] = value
    made: dict[int, Callable[..., Any]] = {}

    def convert(function: Callable[..., Any]) -> Callable[..., Any]:
        if id(function) in by_id:
            return by_id[id(function)]
        if id(function) in made:
            return made[id(function)]
        namespace = dict(function.__globals__)
        clone = types.FunctionType(
            function.__code__, namespace, function.__name__, function.__defaults__,
            function.__closure__,
        )  # fmt: skip
        clone.__kwdefaults__ = function.__kwdefaults__
        clone.__qualname__ = function.__qualname__
        clone.__doc__ = function.__doc__
        clone.__module__ = function.__module__
        made[id(function)] = clone
        for name in _global_names(function.__code__):
            if name not in namespace:
                continue
            value = namespace[name]
            if id(value) in by_id:
                namespace[name] = by_id[id(value)]
                continue
            inner = _python_function(value)
            if inner is not None:
                namespace[name] = convert(inner)
        return clone

    base = _python_function(func) or func
    return convert(base)


# -- one process compiles, the others load ---------------------------------------------------------

#: In-process locks by compile-lock name: the threads of one process take this first, so that
#: only one of them holds the file lock, and the others wait here without a notice.
_thread_locks: dict[str, threading.Lock] = {}
_thread_locks_guard = threading.Lock()


@contextmanager
def compile_lock(name: str, description: str) -> Iterator[None]:
    """Hold the disk cache's lock of the compiled function ``name`` while it compiles.

    numba writes each compiled function to the disk cache (:func:`cache_dir`) when its
    compilation ends and loads it from there on first use, but two processes that start
    using the same new function at once (the workers of a parallel test run, a sweep's
    executors, two terminals) would each compile it. Under this lock, the first compiles and
    writes it; the others wait, then find it cached and load it. A process that waits longer
    than :data:`NOTICE_AFTER` (a load from the cache takes less) says so on stderr
    (``quadsim: waiting for <description>, which another process is compiling``), since the
    compile notice is printed by the one that compiles.

    The lock is an advisory lock (``flock``) on ``<cache_dir>/locks/<name>.lock``: the kernel
    releases it when its holder ends, however it ends, so a killed compilation leaves nothing
    to clean up; a holder that is stopped or stuck is waited for :data:`WAIT_AT_MOST` seconds,
    then the waiting process compiles the function itself. Without a disk cache, on a system
    without ``fcntl``, where the lock file cannot be made or the file system has no locks,
    nothing is locked.

    Parameters
    ----------
    name : str
        The compiled function's name, unique per version of its code (a loop's carries the
        digest of its sources).
    description : str
        What compiles, for the waiting notice (``"the fosmc loop"``).
    """
    folder = cache_dir()
    if folder is None or fcntl is None:
        yield
        return
    with _thread_locks_guard:
        thread_lock = _thread_locks.setdefault(name, threading.Lock())
    with thread_lock:
        safe = re.sub(r"[^\w.-]", "_", name)[:100]
        digest = hashlib.sha256(name.encode()).hexdigest()[:12]
        path = folder / "locks" / f"{safe}-{digest}.lock"
        try:
            path.parent.mkdir(exist_ok=True)
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError:
            yield
            return
        try:
            _lock_file(fd, description)
            yield
        finally:
            os.close(fd)  # releases the lock


#: Seconds a process waits for another's compile lock before it says so. The lock's holder
#: may only be loading the function from the disk cache (a compiled loop: tenths of a second,
#: about a second on a loaded machine), which is no news; a compilation takes 10 to 70 s.
NOTICE_AFTER = 5.0
#: Seconds after which a process stops waiting and compiles the function itself: the holder
#: may be stopped (Ctrl-Z) or stuck, and no compilation of quadsim's takes this long.
WAIT_AT_MOST = 300.0


def _lock_file(fd: int, description: str) -> None:
    """Take the exclusive lock of ``fd``, saying so if another process holds it longer than
    :data:`NOTICE_AFTER`, and going on without it after :data:`WAIT_AT_MOST`; a file system
    without locks (some network mounts) leaves it untaken."""
    started = time.monotonic()
    noticed = False
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except BlockingIOError:
            waited = time.monotonic() - started
        except OSError:
            return
        if waited >= WAIT_AT_MOST:
            message = (f"quadsim: {description} is still locked by another process after "
                       f"{WAIT_AT_MOST:.0f} s; compiling it here")  # fmt: skip
            print(message, file=sys.stderr, flush=True)
            return
        if waited >= NOTICE_AFTER and not noticed:
            print(f"quadsim: waiting for {description}, which another process is compiling",
                  file=sys.stderr, flush=True)  # fmt: skip
            noticed = True
        time.sleep(0.02 if waited < NOTICE_AFTER else 0.1)


# -- announcing compilations and explaining their errors -----------------------------------------

_announced: dict[int, str] = {}  # id(dispatcher) -> what it is, until its compilation starts
_listener_installed = False
_announce_lock = threading.Lock()


def _install_listener() -> None:
    """Register, once, a numba listener that prints one line when a guarded dispatcher starts
    compiling (numba loads a cached function before it raises this event, so a cache hit
    prints nothing)."""
    global _listener_installed
    if _listener_installed:
        return
    event = numba_module().core.event
    listener: Any = event.Listener

    class _Announce(listener):
        def on_start(self, ev: Any) -> None:
            dispatcher = (ev.data or {}).get("dispatcher")
            with _announce_lock:
                what = _announced.pop(id(dispatcher), None)
            if what is not None:
                print(f"quadsim: compiling {what}", file=sys.stderr, flush=True)

        def on_end(self, ev: Any) -> None:
            pass

    event.register("numba:compile", _Announce())
    _listener_installed = True


class GuardedDispatcher:
    """A numba dispatcher that says when it compiles and explains why it could not.

    Calls go to the dispatcher. The start of a compilation prints ``quadsim: compiling
    <description> (first use only)`` on stderr (a disk-cache hit prints nothing). Until the
    function has compiled or loaded in this process, a call that caches on disk compiles it
    for its arguments under its :func:`compile_lock` first, so that processes starting at once
    compile it once. An exception
    raised while nothing is compiled yet (numba's typing and lowering errors) is passed to
    ``translate``, whose result is raised instead, with numba's traceback left out; one raised
    by the compiled code (with ``NUMBA_BOUNDSCHECK=1``, an index outside an array) is passed
    to ``translate_run``, if given. ``OSError`` and ``MemoryError`` (a full disk while the
    loop is cached, memory exhausted) pass unchanged: they are the machine's, for the caller's
    storage errors to report. Other attributes are the dispatcher's (``signatures``, ...).

    Parameters
    ----------
    dispatcher : numba dispatcher
    description : str
        What compiles, e.g. ``"the fosmc loop"``.
    translate : callable
        ``translate(error) -> Exception`` for an error raised by the compilation.
    cached : bool
        Whether the dispatcher caches on disk (the notice then says "first use only").
    translate_run : callable, optional
        ``translate_run(error) -> Exception`` for an error raised by the compiled code.
    """

    def __init__(
        self,
        dispatcher: Any,
        description: str,
        translate: Callable[[BaseException], Exception],
        cached: bool = True,
        translate_run: Callable[[BaseException], Exception] | None = None,
    ):
        self._dispatcher = dispatcher
        self._translate = translate
        self._translate_run = translate_run
        self._description = description
        _install_listener()
        on_disk = cached and cache_dir() is not None
        where = "first use only" if on_disk else "once per process"
        with _announce_lock:
            _announced[id(dispatcher)] = f"{description} ({where})"
        py_func = getattr(dispatcher, "py_func", None)
        #: The name of its :func:`compile_lock` (None: not cached on disk, nothing to share).
        self.lock_name = (
            f"{py_func.__module__}.{py_func.__qualname__}" if on_disk and py_func else None
        )
        #: The lock the next call compiles under first; None once a call has compiled or
        #: loaded the function (the loop calls it once per chunk and thread after that).
        self._lock_first: str | None = self.lock_name

    def __call__(self, *args: Any) -> Any:
        try:
            if self._lock_first is not None:
                # Compile (or load) for these arguments' types under the lock, then run
                # outside it: a loop's first call may run a whole simulation.
                with compile_lock(self._lock_first, self._description):
                    if not self._dispatcher.signatures:
                        dispatcher = self._dispatcher
                        dispatcher.compile(tuple(map(dispatcher.typeof_pyval, args)))
                self._lock_first = None
            return self._dispatcher(*args)
        except (OSError, MemoryError):
            raise  # the machine's (a full disk while caching the loop), not the code's
        except Exception as error:
            if not self._dispatcher.signatures:  # nothing compiled: the compilation failed
                raise self._translate(error) from None
            if self._translate_run is None:
                raise
            raise self._translate_run(error) from error

    def __getattr__(self, name: str) -> Any:
        return getattr(self._dispatcher, name)
