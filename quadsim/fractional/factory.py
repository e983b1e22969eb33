"""Registry of the online Grünwald–Letnikov methods and a factory by method name."""

from __future__ import annotations

from typing import Any

from numpy.typing import ArrayLike

from quadsim.fractional.direct import DirectOperator
from quadsim.fractional.online import OnlineFractionalOperator
from quadsim.fractional.partitioned import PartitionedOperator
from quadsim.fractional.soe import SOEOperator
from quadsim.fractional.window import WindowOperator

__all__ = ["ONLINE_METHODS", "make_online_operator"]

_METHOD_CLASSES: dict[str, type[OnlineFractionalOperator]] = {
    cls.method: cls for cls in (DirectOperator, PartitionedOperator, SOEOperator, WindowOperator)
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
