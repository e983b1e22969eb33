"""Registry of the online fractional methods and a factory by method name."""

from __future__ import annotations

from functools import lru_cache
from typing import Any

from numpy.typing import ArrayLike

from quadsim.fractional.direct import DirectOperator
from quadsim.fractional.online import OnlineFractionalOperator
from quadsim.fractional.oustaloup import OustaloupOperator, RefinedOustaloupOperator
from quadsim.fractional.partitioned import PartitionedOperator
from quadsim.fractional.soe import SOEOperator
from quadsim.fractional.window import WindowOperator

__all__ = [
    "ONLINE_METHODS",
    "bytes_per_sample",
    "check_options",
    "make_online_operator",
    "memory_per_sample",
]

_METHOD_CLASSES: dict[str, type[OnlineFractionalOperator]] = {
    cls.method: cls
    for cls in (
        DirectOperator,
        PartitionedOperator,
        SOEOperator,
        WindowOperator,
        OustaloupOperator,
        RefinedOustaloupOperator,
    )
}

#: Names accepted by :func:`make_online_operator`.
ONLINE_METHODS: tuple[str, ...] = tuple(_METHOD_CLASSES)


def make_online_operator(
    method: str,
    order: ArrayLike,
    dt: float,
    shape: tuple[int, ...],
    n_steps: int,
    **options: Any,
) -> OnlineFractionalOperator:
    """Create an online Grünwald–Letnikov operator by method name.

    Parameters
    ----------
    method : str
        One of :data:`ONLINE_METHODS`.
    order, dt, shape, n_steps, **options
        Passed to the method's class; see :class:`OnlineFractionalOperator`.

    Returns
    -------
    OnlineFractionalOperator
    """
    try:
        cls = _METHOD_CLASSES[method]
    except KeyError:
        raise ValueError(
            f"unknown online fractional method {method!r}; choose one of {ONLINE_METHODS}"
        ) from None
    return cls(order, dt, shape, n_steps, **options)


def check_options(method: str, options: dict[str, Any], dt: float) -> None:
    """Raise ``ValueError`` if ``options`` are not valid for ``method`` at sample time ``dt``.

    Builds a one-lane operator of order 0.5 for two samples: every option check of the
    method's constructor runs (unknown names, ranges, a band below the Nyquist rate), and
    nothing that depends on the run's length or orders. ``TypeError`` for unknown options is
    reported as a ``ValueError``. The verdict depends on the arguments alone, so it is
    remembered: a sweep's thousands of points, which share them, build one operator.
    """
    try:
        key = (method, tuple(sorted(options.items())), float(dt))
        hash(key)
    except TypeError:  # an unhashable option value: check it afresh
        problem = _option_problem(method, tuple(options.items()), dt)
    else:
        problem = _remembered_problem(*key)
    if problem is not None:
        raise ValueError(problem)


def _option_problem(method: str, options: tuple, dt: float) -> str | None:
    """The message of :func:`check_options`'s error, or None if the options are valid."""
    try:
        make_online_operator(method, 0.5, dt, (1,), 2, **dict(options))
    except (TypeError, ValueError) as exc:
        return str(exc)
    return None


_remembered_problem = lru_cache(maxsize=1024)(_option_problem)


def memory_per_sample(
    method: str, n_samples: int, options: dict[str, Any] | None = None
) -> tuple[float, float]:
    """Memory of an operator per sample of a run of ``n_samples`` [bytes]: (per channel, per
    distinct order).

    Per channel, the buffers that grow with the run: history and far-field accumulator of
    ``partitioned`` (16), the history of ``direct`` (8). Per distinct order (channels of one
    order share it): the weight-segment spectra of ``partitioned`` (at most 2N complex
    numbers, 32 bytes per sample), the weights of ``direct`` (8). ``window``, ``soe`` and the
    band-limited filters hold a fixed number of doubles per channel (ring buffers, modes,
    filter states and, with one order per channel, their coefficients), expressed per sample
    here so that every estimate is ``samples x bytes``.
    """
    options = options or {}
    if method == "partitioned":
        return 16.0, 32.0
    if method == "direct":
        return 8.0, 8.0
    if method == "window":
        length = int(options.get("length") or n_samples)
        return 8.0 * 3 * min(length, n_samples) / n_samples, 0.0
    if method == "soe":
        fixed = 3 * int(options.get("n_exact", 16)) + 5 * 100  # ring buffers, <= ~100 modes
        return 8.0 * fixed / n_samples, 0.0
    if method in ("oustaloup", "refined_oustaloup"):
        n = int(options.get("n", 64))
        states = n if method == "oustaloup" else 2 * n + 3
        return 8.0 * 4 * states / n_samples, 0.0  # the state, plus A, B, C per channel
    return 48.0, 0.0  # unknown methods: assume more than the exact method's worst case


def bytes_per_sample(method: str, n_samples: int, options: dict[str, Any] | None = None) -> float:
    """Memory one channel of an operator holds, per sample of a run of ``n_samples`` [bytes],
    when every channel has its own order (the worst case of a beta sweep): the sum of
    :func:`memory_per_sample`."""
    per_channel, per_order = memory_per_sample(method, n_samples, options)
    return per_channel + per_order
