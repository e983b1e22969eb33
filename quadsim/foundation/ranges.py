"""Allowed values of a number or of a choice, read from the one place that defines them.

A :class:`Range` or :class:`Choices` is either a library table (e.g. the worker processes a
sweep may start) or read from a pydantic field (:meth:`Range.of_field`,
:meth:`Choices.of_field`: the field's ``ge``/``gt``/``le``/``lt`` bounds or its ``Literal``
values). The command line checks its options against them before any work, and the library
checks the same values with the same objects, so the two cannot drift apart.

This module imports nothing beyond the standard library and :mod:`.errors`.
"""

from __future__ import annotations

import math
import re
import typing
from dataclasses import dataclass
from typing import Any

from .errors import FieldProblem

__all__ = ["Choices", "Range"]

_INTEGER = re.compile(r"[+-]?\d+")


def _field(model: Any, name: str) -> Any:
    try:
        return model.model_fields[name]
    except KeyError:
        raise LookupError(f"{model.__name__} has no field {name!r}") from None


def _number_kind(annotation: Any) -> type[int] | type[float]:
    """``int`` or ``float`` from an annotation such as ``int``, ``float | None``."""
    kinds = {a for a in typing.get_args(annotation) or (annotation,) if a is not type(None)}
    if kinds == {int}:
        return int
    if kinds <= {int, float} and kinds:
        return float
    raise TypeError(f"not a number annotation: {annotation!r}")


@dataclass(frozen=True)
class Range:
    """The numbers a value may take: integers or finite floats, between optional bounds.

    Parameters
    ----------
    kind : {int, float}
        Integers only, or any finite number.
    low, high : float, optional
        Bounds; ``None`` leaves that side open-ended.
    low_open, high_open : bool
        Whether the bound itself is excluded (``gt``/``lt`` rather than ``ge``/``le``).
    """

    kind: type[int] | type[float]
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False

    @classmethod
    def of_field(cls, model: Any, name: str) -> Range:
        """The range of field ``name`` of pydantic model ``model``: its type and bounds."""
        info = _field(model, name)
        bounds: dict[str, Any] = {}
        for item in info.metadata:
            for key in ("ge", "gt", "le", "lt"):
                value = getattr(item, key, None)
                if value is not None:
                    bounds[key] = value
        return cls(
            _number_kind(info.annotation),
            low=bounds.get("gt", bounds.get("ge")),
            high=bounds.get("lt", bounds.get("le")),
            low_open="gt" in bounds,
            high_open="lt" in bounds,
        )

    def describe(self) -> str:
        """What is allowed, in words: ``an integer from 1 to 512``, ``a number >= 0``."""
        noun = "an integer" if self.kind is int else "a number"

        def shown(x: float) -> str:
            return str(int(x)) if float(x).is_integer() else repr(x)

        lo, hi = self.low, self.high
        if lo is not None and hi is not None and not self.low_open and not self.high_open:
            return f"{noun} from {shown(lo)} to {shown(hi)}"
        parts = []
        if lo is not None:
            parts.append(f"{'>' if self.low_open else '>='} {shown(lo)}")
        if hi is not None:
            parts.append(f"{'<' if self.high_open else '<='} {shown(hi)}")
        return f"{noun} {' and '.join(parts)}" if parts else noun

    def problem(self, value: Any) -> str | None:
        """Why ``value`` is not allowed, or None if it is."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"{value!r} is not {'an integer' if self.kind is int else 'a number'}"
        if self.kind is int and not isinstance(value, int):
            return f"{value!r} is not an integer"
        if not math.isfinite(value):
            return f"{value!r} is not a finite number"
        lo, hi = self.low, self.high
        below = lo is not None and (value <= lo if self.low_open else value < lo)
        above = hi is not None and (value >= hi if self.high_open else value > hi)
        if below or above:
            return f"{value!r} is out of range"
        return None

    def field_problem(self, location: str, value: Any) -> FieldProblem | None:
        """A :class:`FieldProblem` at ``location`` if ``value`` is not allowed, else None."""
        problem = self.problem(value)
        return None if problem is None else FieldProblem(location, problem, self.describe())

    def parse(self, text: str | int | float) -> int | float:
        """``text`` as a number of this range.

        Integers are read as written (``12``, ``-3``), not from ``1e3`` or ``1.5``; floats by
        :class:`float`, finite only.

        Raises
        ------
        ValueError
            Saying the value and what is allowed in one phrase, e.g. ``0 is not an integer from
            1 to 512`` (short enough for one line of a usage error).
        """
        value: Any = text
        shown = repr(text)
        if isinstance(text, str):
            stripped = text.strip()
            if self.kind is int:
                value = int(stripped) if _INTEGER.fullmatch(stripped) else text
            else:
                try:
                    value = float(stripped)
                except ValueError:
                    value = text
            if value is not text:  # a number: shown as written
                shown = stripped
        if self.problem(value) is not None:
            raise ValueError(f"{shown} is not {self.describe()}")
        return value


@dataclass(frozen=True)
class Choices:
    """The values a text option may take, e.g. ``grid`` or ``zip``."""

    values: tuple[str, ...]

    @classmethod
    def of_field(cls, model: Any, name: str) -> Choices:
        """The ``Literal`` values of field ``name`` of pydantic model ``model``."""
        annotation = _field(model, name).annotation
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        if typing.get_origin(annotation) is not typing.Literal:
            literals = [a for a in args if typing.get_origin(a) is typing.Literal]
            args = [v for a in literals for v in typing.get_args(a)]
        if not args or not all(isinstance(a, str) for a in args):
            raise TypeError(f"{model.__name__}.{name} is not a Literal of strings")
        return cls(tuple(args))

    def describe(self) -> str:
        """``grid or zip``, ``png, svg or pdf``."""
        if len(self.values) == 1:
            return self.values[0]
        return f"{', '.join(self.values[:-1])} or {self.values[-1]}"

    def problem(self, value: Any) -> str | None:
        """Why ``value`` is not allowed, or None if it is."""
        return None if value in self.values else f"{value!r} is not a choice"

    def field_problem(self, location: str, value: Any) -> FieldProblem | None:
        """A :class:`FieldProblem` at ``location`` if ``value`` is not allowed, else None."""
        problem = self.problem(value)
        return None if problem is None else FieldProblem(location, problem, self.describe())

    def parse(self, text: str) -> str:
        """``text`` if it is one of the values (exactly as written).

        Raises
        ------
        ValueError
            Saying the value and what is allowed, e.g. ``'spiral' is not grid or zip``.
        """
        if self.problem(text) is not None:
            raise ValueError(f"{text!r} is not {self.describe()}")
        return text
