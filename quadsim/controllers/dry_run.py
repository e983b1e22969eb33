r"""The first-use check of a control law: its Python form, on arrays of exactly the declared sizes.

The compiled loop hands a law one lane's rows of larger arrays (the group's parameter and
state rows, the loop's scratch) and, like any numba code built without bounds checks, does
not check an index: a law that writes four floats into a state of ``state_size = 2`` writes
into the next lane's state, and one that writes into a state of size 0, or past ``diag``,
writes into memory that is not an array at all and may crash the process. So before a
controller type's loop first runs in a process, :func:`ensure_checked` runs the law's Python
form (:func:`quadsim.foundation.jit.python_form`) over :data:`SAMPLES` random samples of a few
of the batch's own lanes, with every argument an :class:`ArgumentArray` of exactly its declared
size, which raises naming itself when indexed outside. It raises a
:class:`~quadsim.foundation.errors.ControllerError` naming the type, the array, the index, the
declared size and the law's line; the built-ins pay a few milliseconds per process and nothing
in the loop.

What the check covers, and what it does not:

1. Every integer index of ``params``, ``state``, ``signals``, ``u``, ``diag``, ``work`` and
   ``ops``, read or written, in the code the samples reach (a write in a branch the random
   samples never take goes unseen; :data:`SAMPLES` samples of signals of both signs reach the
   branches on signs and switching codes). An index of a view (``work[0:4][5]``) is checked
   against the view.
2. ``u`` and ``diag`` are written in full every sample (the loop keeps the previous sample's
   values in its scratch otherwise).
3. :func:`~quadsim.fractional.compiled.step4` is called exactly once per sample on each
   operator, with the lane's own index and four-float ``x`` and ``out``. In the check an
   operator returns its input (order 0); the values of the operators are tested elsewhere.

The Python form runs with numpy's error handling silenced and with ``math`` functions that
return NaN instead of raising on a domain error, as compiled code does; an exception other
than an index outside an argument ends the check of that lane without a verdict (numba's
semantics and Python's differ there, and the compilation reports what does not compile).
"""

from __future__ import annotations

import math
import threading
import traceback
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..foundation.errors import ControllerError, FieldProblem
from ..foundation.jit import python_form
from ..fractional.compiled import step4
from ..plant.model import VehicleParams
from .base import (
    ACC_D,
    COS_PHI,
    COS_THETA,
    COS_TILT,
    DRAG,
    DT,
    E_DOT,
    ETA_DOT,
    GRAVITY,
    INERTIA,
    MASS,
    N_SIGNALS,
    N_WORK,
    ROT_DRAG,
    SIN_PHI,
    SIN_THETA,
    TIME,
    Controller,
    E,
    Y,
)

__all__ = [
    "SAMPLES",
    "ArgumentArray",
    "check_law",
    "ensure_checked",
    "lane_arguments",
    "law_python_form",
    "random_signals",
    "type_label",
]

#: Random samples the check runs per lane.
SAMPLES = 24
#: Lanes of the batch the check runs (the first and the last, and two between).
LANES = 4

_DIR = Path(__file__).resolve().parent


# -- arguments that name themselves -------------------------------------------------------------


class LawIndexError(IndexError):
    """An integer index outside an :class:`ArgumentArray` (or the ``ops`` tuple)."""

    def __init__(self, label: str, index: int, size: int, action: str, declared: str):
        self.label, self.index, self.size = label, index, size
        self.action, self.declared = action, declared
        super().__init__(f"{action} {label}[{index}] of {size} floats")


class ArgumentArray(np.ndarray):
    """A one-dimensional float array, one argument of a law, that checks its integer indices.

    ``a[i]`` and ``a[i] = v`` with ``i`` outside ``-len(a) <= i < len(a)`` raise
    :class:`LawIndexError` naming the array (``label``) and what its size is declared by;
    slices give views that do the same. Writes are recorded in :attr:`written` (of the
    argument a view belongs to), by index of that argument.
    """

    label: str
    declared: str
    written: set[int]
    _positions: range  # the indices of the root argument this view covers
    _root: ArgumentArray | None

    @classmethod
    def of(cls, values: np.ndarray, label: str, declared: str) -> ArgumentArray:
        out = np.array(values, dtype=float).reshape(-1).view(cls)
        out.label, out.declared, out.written = label, declared, set()
        out._positions, out._root = range(out.shape[0]), None
        return out

    def __array_finalize__(self, obj: Any) -> None:
        self.label = getattr(obj, "label", "array")
        self.declared = getattr(obj, "declared", "")
        self.written = getattr(obj, "written", set())
        self._positions = range(self.shape[0] if self.ndim else 0)
        self._root = None

    def __array_wrap__(self, array: Any, context: Any = None, return_scalar: bool = False) -> Any:
        # Arithmetic on an argument gives plain arrays and scalars, as in the compiled law.
        plain = np.asarray(array).view(np.ndarray)
        return plain[()] if return_scalar else plain

    def _index(self, index: Any, action: str) -> Any:
        if isinstance(index, int | np.integer) and not isinstance(index, bool):
            size = self.shape[0]
            if not -size <= index < size:
                raise LawIndexError(self.label, int(index), size, action, self.declared)
        return index

    def _record(self, index: Any) -> None:
        root = self._root if self._root is not None else self
        if isinstance(index, int | np.integer):
            root.written.add(self._positions[int(index)])
        elif isinstance(index, slice):
            root.written.update(self._positions[index])

    def __getitem__(self, index: Any) -> Any:
        out = super().__getitem__(self._index(index, "reads"))
        if isinstance(index, slice) and isinstance(out, ArgumentArray):
            start, stop, step = index.indices(self.shape[0])
            out.label = f"{self.label}[{start}:{stop}{'' if step == 1 else f':{step}'}]"
            out.declared = f"a view of {out.shape[0]} floats of {self.label}"
            out._positions = self._positions[index]
            out._root = self._root if self._root is not None else self
            return out
        return out.item() if isinstance(out, np.ndarray) and out.ndim == 0 else out

    def __setitem__(self, index: Any, value: Any) -> None:
        super().__setitem__(self._index(index, "writes"), value)
        self._record(index)


class _Operators(tuple):
    """The ``ops`` argument: one probe per declared operator, checked like the arrays."""

    def __getitem__(self, index: Any) -> Any:
        if isinstance(index, int) and not -len(self) <= index < len(self):
            raise LawIndexError("ops", index, len(self), "uses", f"n_fractional = {len(self)}")
        return super().__getitem__(index)


class _OperatorProbe:
    """Stands for fractional operator ``index`` in the check of lane ``lane`` at sample ``k``:
    counts the law's steps of it and notes a wrong call."""

    def __init__(self, index: int, lane: int, k: int):
        self.index, self.lane, self.k = index, lane, k
        self.calls = 0
        self.problems: list[str] = []


def _probe_step4(bank: Any, lane: int, n: int, x: Any, out: Any) -> None:
    """The check's :func:`~quadsim.fractional.compiled.step4`: checks the call, returns x."""
    if not isinstance(bank, _OperatorProbe):
        raise TypeError("step4's first argument must be one of the law's ops")
    bank.calls += 1
    expected = bank.lane, bank.k
    if (lane, n) != expected:
        bank.problems.append(
            f"calls step4(ops[{bank.index}], lane={lane}, k={n}) for lane {expected[0]} at "
            f"sample {expected[1]}: pass the law's own lane and k"
        )
    for name, array in (("x", x), ("out", out)):
        if len(array) < 4:
            bank.problems.append(
                f"passes step4 an {name} of {len(array)} floats; it reads or writes 4"
            )
            return
    for c in range(4):
        out[c] = x[c]


def _tolerant(function: Callable[..., float]) -> Callable[..., Any]:
    """A ``math`` function that returns NaN (or infinity) where Python's raises."""

    def call(*args: Any) -> Any:
        try:
            return np.float64(function(*args))
        except ValueError:
            return np.float64(np.nan)
        except OverflowError:
            return np.float64(np.inf)
        except ZeroDivisionError:
            return np.float64(np.nan)

    return call


_MATH = types.SimpleNamespace(
    **{name: getattr(math, name) for name in dir(math) if not name.startswith("_")}
)
for _name in dir(math):
    _value = getattr(math, _name)
    if callable(_value) and not _name.startswith("_"):
        setattr(_MATH, _name, _tolerant(_value))


def law_python_form(cls: type[Controller]) -> Callable[..., None]:
    """The law of ``cls`` as plain Python: its ``@jit`` helpers in Python too, ``math``
    functions that return NaN on a domain error, and ``step4`` replaced by the check's
    stand-in (an operator of order 0 that checks its call).

    For debugging a law: call it with numpy arrays (or :class:`ArgumentArray`) and use a
    debugger or ``print`` inside the law; the ``ops`` it takes are the check's probes
    (``law_arguments`` of :mod:`quadsim.testing` makes a full set).
    """
    substitutes: dict[Any, Any] = {math: _MATH, step4: _probe_step4}
    for name in dir(math):
        value = getattr(math, name)
        if callable(value) and not name.startswith("_"):
            substitutes[value] = getattr(_MATH, name)
    return python_form(cls.law, substitutes)


# -- plausible samples ----------------------------------------------------------------------------


def random_signals(
    design: VehicleParams, dt: float, n_samples: int, rng: np.random.Generator
) -> np.ndarray:
    r"""Signals of ``n_samples`` random samples near hover, shape (n_samples, L, N_SIGNALS).

    Each sample draws, per lane, a measured state (position within metres, |phi|, |theta| up
    to 0.6 rad, yaw anywhere, rates of a few tenths of rad/s), channel errors and rates of both
    signs (z: 0.3 m, 0.5 m/s; angles 0.05 rad, 0.3 rad/s; yaw error 0.3 rad), and the
    reference's second derivatives; the derived signals follow from the state as in the
    cascade: the Euler angle rates :math:`\dot\eta = W(\phi, \theta)\,\omega`, cos tilt
    floored at cos 85 deg, the sines and cosines. The design fields are those of ``design``
    (one row per lane), ``DT`` is ``dt`` and ``TIME`` is ``k dt``.
    """
    n_lanes = design.batch_size
    shape = (n_samples, n_lanes)
    sig = np.zeros((*shape, N_SIGNALS))
    y = np.zeros((*shape, 12))
    y[..., 0:3] = rng.normal(0.0, 1.0, (*shape, 3)) + [0.0, 0.0, 2.0]
    y[..., 3:6] = rng.normal(0.0, 0.5, (*shape, 3))
    y[..., 6:8] = np.clip(rng.normal(0.0, 0.2, (*shape, 2)), -0.6, 0.6)
    y[..., 8] = rng.uniform(-np.pi, np.pi, shape)
    y[..., 9:12] = rng.normal(0.0, 0.4, (*shape, 3))
    scale_e = np.array([0.3, 0.05, 0.05, 0.3])
    scale_rate = np.array([0.5, 0.3, 0.3, 0.3])
    scale_acc = np.array([1.0, 2.0, 2.0, 1.0])
    sig[..., E : E + 4] = rng.normal(0.0, 1.0, (*shape, 4)) * scale_e
    sig[..., E_DOT : E_DOT + 4] = rng.normal(0.0, 1.0, (*shape, 4)) * scale_rate
    sig[..., ACC_D : ACC_D + 4] = rng.normal(0.0, 1.0, (*shape, 4)) * scale_acc
    phi, theta = y[..., 6], y[..., 7]
    p, q, r = y[..., 9], y[..., 10], y[..., 11]
    s_phi, c_phi, s_theta, c_theta = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    qs_rc = q * s_phi + r * c_phi
    sig[..., ETA_DOT] = p + qs_rc * np.tan(theta)
    sig[..., ETA_DOT + 1] = q * c_phi - r * s_phi
    sig[..., ETA_DOT + 2] = qs_rc / c_theta
    sig[..., COS_TILT] = np.maximum(c_phi * c_theta, math.cos(math.radians(85.0)))
    sig[..., Y : Y + 12] = y
    sig[..., MASS] = design.mass
    sig[..., GRAVITY] = design.gravity
    sig[..., INERTIA : INERTIA + 3] = design.inertia
    sig[..., DRAG : DRAG + 3] = design.drag
    sig[..., ROT_DRAG : ROT_DRAG + 3] = design.rot_drag
    sig[..., DT] = dt
    sig[..., TIME] = (np.arange(n_samples) * dt)[:, None]
    sig[..., SIN_PHI], sig[..., COS_PHI] = s_phi, c_phi
    sig[..., SIN_THETA], sig[..., COS_THETA] = s_theta, c_theta
    return sig


# -- the check ------------------------------------------------------------------------------------


def type_label(cls: type[Controller]) -> str:
    """``controller type 'x'`` for messages."""
    name = cls.type if isinstance(getattr(cls, "type", None), str) else cls.__name__
    return f"controller type {name!r}"


def _law_file(cls: type[Controller]) -> str:
    law = getattr(cls.law, "py_func", cls.law)
    return getattr(getattr(law, "__code__", None), "co_filename", "<unknown file>")


def _where(error: BaseException) -> str:
    """``file:line`` of the innermost frame of the law's code (not this module's)."""
    frames = [f for f in traceback.extract_tb(error.__traceback__)
              if Path(f.filename).resolve().parent != _DIR]  # fmt: skip
    if not frames:
        return "<unknown line>"
    return f"{frames[-1].filename}:{frames[-1].lineno}"


def _fail(cls: type[Controller], where: str, problem: str) -> ControllerError:
    return ControllerError(type_label(cls), [FieldProblem(where, problem)])


def _floats(n: int) -> str:
    return f"{n} float{'' if n == 1 else 's'}"


def _argument_rows(
    cls: type[Controller], params_row: np.ndarray, state_row: np.ndarray
) -> tuple[ArgumentArray, ArgumentArray]:
    width = np.shape(params_row)[0]
    return (
        ArgumentArray.of(params_row, "params", f"the {width} floats of a params() row"),
        ArgumentArray.of(state_row, "state", f"state_size = {cls.state_size}"),
    )


def lane_arguments(
    cls: type[Controller],
    params_row: np.ndarray,
    state_row: np.ndarray,
    signals_row: np.ndarray,
    lane: int,
    k: int,
) -> tuple:
    """The nine arguments of one call of the law, each of exactly its declared size.

    ``(params, state, signals, ops, lane, k, u, diag, work)``: the arrays are
    :class:`ArgumentArray` (the rows given, copied unless they are ArgumentArrays already;
    ``u``, ``diag`` and ``work`` filled with NaN), ``ops`` one probe per declared fractional
    operator (order 0, for :func:`law_python_form`).
    """
    if not isinstance(params_row, ArgumentArray) or not isinstance(state_row, ArgumentArray):
        params_row, state_row = _argument_rows(cls, params_row, state_row)
    n_diag = len(cls.diagnostics)
    return (
        params_row,
        state_row,
        ArgumentArray.of(signals_row, "signals", f"N_SIGNALS = {N_SIGNALS}"),
        _Operators(_OperatorProbe(i, lane, k) for i in range(cls.n_fractional)),
        lane,
        k,
        ArgumentArray.of(np.full(4, np.nan), "u", "4: the thrust and three torques"),
        ArgumentArray.of(np.full(n_diag, np.nan), "diag", f"its {n_diag} diagnostics"),
        ArgumentArray.of(np.full(N_WORK, np.nan), "work", f"N_WORK = {N_WORK}"),
    )


def _declared_rows(cls: type[Controller], params: np.ndarray) -> np.ndarray:
    """``init(params)`` as rows of ``state_size``, or the ControllerError that says why not."""
    state = np.asarray(cls.init(params), dtype=float)
    expected = (params.shape[0], cls.state_size)
    if state.shape != expected:
        raise _fail(
            cls, f"{cls.__qualname__}.init",
            f"returns state of shape {state.shape}, but state_size = {cls.state_size} makes "
            f"{expected}",
        )  # fmt: skip
    return state


def check_law(
    cls: type[Controller],
    params: np.ndarray,
    design: VehicleParams,
    dt: float,
    *,
    samples: int = SAMPLES,
    seed: int = 0,
) -> None:
    """Run the law's Python form on a few lanes and raise if it breaks the contract.

    Parameters
    ----------
    cls : type of Controller
    params : ndarray, shape (L, P)
        The parameter rows of a batch's lanes of this type (``cls.params(...)``).
    design : VehicleParams
        Their design models (one row per lane).
    dt : float
        Sample time [s].
    samples : int
        Random samples per lane.
    seed : int
        Seed of the random signals.

    Raises
    ------
    ControllerError
        An index outside an argument (naming the array, index, declared size and line), an
        output left unwritten, a fractional operator stepped other than once per sample, or a
        state of another shape than ``state_size``.
    """
    params = np.asarray(params, dtype=float)
    if params.ndim != 2 or params.shape[0] != design.batch_size:
        raise _fail(
            cls, f"{cls.__qualname__}.params",
            f"returns an array of shape {params.shape}; it must be one row per lane, "
            f"({design.batch_size}, P)",
        )  # fmt: skip
    state = _declared_rows(cls, params)
    law = law_python_form(cls)
    n_lanes = params.shape[0]
    lanes = sorted({round(i * (n_lanes - 1) / max(1, LANES - 1)) for i in range(LANES)})
    signals = random_signals(design.take(np.array(lanes)), dt, samples,
                             np.random.default_rng(seed))  # fmt: skip
    for column, j in enumerate(lanes):
        p, s = _argument_rows(cls, params[j], state[j])
        for k in range(samples):
            args = lane_arguments(cls, p, s, signals[k, column], j, k)
            _, _, _, ops, _, _, u, diag, _ = args
            try:
                with np.errstate(all="ignore"):
                    law(*args)
            except LawIndexError as error:
                raise _fail(
                    cls, f"law at {_where(error)}",
                    f"{error.action} {error.label}[{error.index}], outside {error.label}, which "
                    f"has {_floats(error.size)} ({error.declared})",
                ) from None  # fmt: skip
            except Exception:  # not a verdict on the contract (see the module docstring)
                break
            where = f"law in {_law_file(cls)}"
            for name, out in (("u", u), ("diag", diag)):
                missing = [i for i in range(out.shape[0])
                           if i not in out.written and np.isnan(out[i])]  # fmt: skip
                if missing:
                    labels = [cls.diagnostics[i] for i in missing] if name == "diag" else []
                    names = f" ({', '.join(labels)})" if labels else ""
                    raise _fail(
                        cls, where,
                        f"leaves {name}[{', '.join(map(str, missing))}]{names} unwritten at a "
                        f"sample; every sample writes all of {name}",
                    )  # fmt: skip
            for op in ops:
                if op.problems:
                    raise _fail(cls, where, op.problems[0])
                if op.calls != 1:
                    raise _fail(
                        cls, where,
                        f"steps ops[{op.index}] {op.calls} times in one sample; each operator "
                        "takes exactly one step4 per sample",
                    )  # fmt: skip


_checked: set[type] = set()
_lock = threading.Lock()


def ensure_checked(
    cls: type[Controller], params: np.ndarray, design: VehicleParams, dt: float
) -> None:
    """:func:`check_law` once per controller class and process (the first batch's lanes)."""
    with _lock:
        if cls in _checked:
            return
        check_law(cls, params, design, dt)
        _checked.add(cls)
