"""Online Grünwald–Letnikov operators: the common interface and its bookkeeping.

An online operator receives one sample per control step for a whole array of lanes (e.g. shape
``(B, 4)``: batch x channels) and returns, after each sample, the GL sum including it. The base
class validates orders, shapes and step counts and keeps the step counter; every method
implements a single step (``_step_impl``), in the manner of :class:`scipy.integrate.OdeSolver`.
"""

from __future__ import annotations

import abc
import operator
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadsim.foundation.allocator import owner

__all__ = ["OnlineFractionalOperator"]


class OnlineFractionalOperator(abc.ABC):
    """Online Grünwald–Letnikov operator: one new sample per step for a whole array of lanes.

    After the samples :math:`x_0, \\dots, x_n` have been pushed, :meth:`step` returns

    .. math::

        D^a x(t_n) = \\Delta t^{-a} \\sum_{j=0}^{n} w_j^{(a)} x_{n-j}, \\qquad t_n = n\\,\\Delta t,

    with :math:`w^{(a)}` from :func:`~quadsim.fractional.gl_weights` and zero samples before
    :math:`t = 0`. Subclasses differ in how they evaluate the sum (exactly or approximately) and
    document their cost and memory; ``L`` below is the number of lanes, ``N = n_steps``. The
    band-limited methods (:mod:`quadsim.fractional.oustaloup`) return instead the output of a
    rational filter that matches :math:`(j\\omega)^a` inside a band, the realisation that
    flight controllers use; ``docs/fractional.md`` compares them with the GL sum.

    Parameters
    ----------
    order : float or array_like
        Order :math:`a \\in [-1, 1]` (dimensionless), broadcastable to `shape`; every lane may
        have its own. Lanes with equal orders share one set of weights.
    dt : float
        Sampling step :math:`\\Delta t > 0` [s].
    shape : tuple of int
        Shape of one sample (the lanes).
    n_steps : int
        Maximum number of samples that will be pushed, :math:`N \\ge 1`.
    **options
        Method-specific options; see the subclass.

    Attributes
    ----------
    method : str
        Name of the method (class attribute), as accepted by
        :func:`~quadsim.fractional.make_online_operator`.
    n : int
        Number of samples consumed so far.
    order : ndarray of shape `shape`
        Order of every lane (read-only).
    dt, shape, n_steps
        As given.
    """

    method: ClassVar[str]

    def __init__(
        self, order: ArrayLike, dt: float, shape: tuple[int, ...], n_steps: int, **options: Any
    ) -> None:
        if options:
            raise TypeError(
                f"{type(self).__name__} got unexpected option(s): {', '.join(sorted(options))}"
            )
        self.shape = tuple(operator.index(size) for size in shape)
        if any(size < 0 for size in self.shape):
            raise ValueError(f"shape must have non-negative sizes, got {self.shape}")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be positive and finite, got {dt!r}")
        self.dt = float(dt)
        self.n_steps = operator.index(n_steps)
        if self.n_steps < 1:
            raise ValueError(f"n_steps must be at least 1, got {self.n_steps}")
        order = np.asarray(order, dtype=np.float64)
        try:
            lane_orders = np.broadcast_to(order, self.shape)
        except ValueError:
            raise ValueError(
                f"order of shape {order.shape} does not broadcast to the operator shape "
                f"{self.shape}"
            ) from None
        if not np.all(np.isfinite(lane_orders) & (np.abs(lane_orders) <= 1.0)):
            raise ValueError("every fractional order must lie in [-1, 1]")
        self.order = lane_orders.copy()
        self.order.flags.writeable = False
        self.n = 0
        # True while nothing has been pushed since construction or reset(), so that reset()
        # need not clear the buffers again: filling a fresh operator's history is the first
        # touch of its pages, serial, before a loop that would touch them anyway. (A fresh
        # partitioned or direct history may hold a reused buffer's old values: those methods
        # never read a sample before it is pushed.)
        self._pristine = True

        # Lanes are handled as a flat vector; distinct orders are grouped so that equal orders
        # share their weights (a batch with one order stores one weight vector, not B copies).
        self._n_lanes = int(np.prod(self.shape, dtype=np.int64))
        self._group_orders, lane_group = np.unique(self.order.ravel(), return_inverse=True)
        self._lane_group = lane_group.reshape(-1).astype(np.intp)
        self._lane_scale = self.dt ** -self.order.ravel()

    @property
    def n_groups(self) -> int:
        """Number of distinct orders among the lanes."""
        return len(self._group_orders)

    @property
    def nbytes(self) -> int:
        """Memory held by the operator's numpy buffers [bytes]."""
        total = 0
        for value in vars(self).values():
            arrays = value if isinstance(value, list | tuple) else (value,)
            total += sum(array.nbytes for array in arrays if isinstance(array, np.ndarray))
        return total

    def step(self, x: ArrayLike) -> NDArray[np.float64]:
        """Push the sample at :math:`t_n = n\\,\\Delta t` and return the operator value there.

        Parameters
        ----------
        x : array_like of shape `shape`
            Sample :math:`x_n` [u].

        Returns
        -------
        ndarray of shape `shape`
            :math:`D^a x(t_n)` [u s^-a], a new array (safe to keep).

        Raises
        ------
        ValueError
            If `x` has the wrong shape or `n_steps` samples have already been pushed.
        """
        x = np.asarray(x, dtype=np.float64)
        if x.shape != self.shape:
            raise ValueError(f"sample has shape {x.shape}, operator expects {self.shape}")
        if self.n >= self.n_steps:
            raise ValueError(
                f"all n_steps = {self.n_steps} samples have been pushed; call reset() or create "
                "the operator with a larger n_steps"
            )
        self._pristine = False
        weighted_sum = self._step_impl(x.reshape(self._n_lanes))
        self.n += 1
        return (weighted_sum * self._lane_scale).reshape(self.shape)

    def reset(self) -> None:
        """Forget all samples: the next sample pushed is :math:`x_0` again."""
        self.n = 0
        if not self._pristine:
            self._reset_impl()
            self._pristine = True

    # -- the compiled loop's view (quadsim.fractional.compiled) ---------------------------------

    #: Samples the compiled loop may advance before :meth:`after_chunk` must run (None: any).
    chunk_length: int | None = None

    def compiled_bank(self):
        """The operator's buffers as a :class:`~quadsim.fractional.compiled.Bank`.

        The compiled loop then owns the stepping: call :meth:`reset` before using
        :meth:`step` again. Methods without a compiled step raise ``NotImplementedError``
        naming the method.
        """
        bank = self._compiled_bank()
        self._pristine = False  # whoever holds the bank may write to the buffers
        return bank

    def _compiled_bank(self):
        """The method's :class:`~quadsim.fractional.compiled.Bank` (see :meth:`compiled_bank`)."""
        raise NotImplementedError(f"the {self.method!r} method has no compiled step")

    def after_chunk(  # noqa: B027  (optional hook: most methods have nothing to do)
        self, samples_done: int, rows: tuple[int, int] | None = None
    ) -> None:
        """Work due once the compiled loop has pushed samples ``< samples_done``, for the flat
        rows ``start <= row < stop`` (all rows by default). Disjoint row ranges may run
        concurrently. Default: nothing."""

    def advance_to(self, samples_done: int) -> None:
        """Set the step counter after the compiled loop pushed samples ``< samples_done``."""
        self.n = samples_done

    def release_buffers(self) -> list[np.ndarray]:
        """Detach the operator's large buffers and return them (for
        :data:`quadsim.foundation.allocator.POOL`).

        The operator cannot be used afterwards. Each returned array owns its memory (the
        base of a view from the pool), so that the pool can tell whether anything else still
        refers to it.
        """
        out = []
        for name in self._large_buffers():
            array = getattr(self, name)
            setattr(self, name, None)
            out.append(owner(array))
        return out

    def _large_buffers(self) -> list[str]:
        """Names of the attributes holding buffers worth reusing (default: none)."""
        return []

    @abc.abstractmethod
    def _step_impl(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Store the flat sample ``x`` (shape ``(L,)``) as :math:`x_n`, ``n = self.n``, and
        return :math:`\\sum_{j \\le n} w_j x_{n-j}` per lane, without the factor
        :math:`\\Delta t^{-a}`."""

    @abc.abstractmethod
    def _reset_impl(self) -> None:
        """Clear the method's state."""

    def __repr__(self) -> str:
        orders = f"{self._group_orders[0]:g}" if self.n_groups == 1 else f"<{self.n_groups} orders>"
        return (
            f"{type(self).__name__}(order={orders}, dt={self.dt:g}, shape={self.shape}, "
            f"n_steps={self.n_steps}, n={self.n})"
        )
