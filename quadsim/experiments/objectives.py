r"""Objectives and constraints of a tuning run: aggregates of metrics over a robustness set.

A candidate controller is flown on every member of a robustness set (plant masses, inertia
scales, wind seeds, ...). Each flight gives one summary row (the metric columns of
:func:`quadsim.simulation.batch.summarize`); an *aggregate* reduces one metric over the members to
one number, and objectives and constraints are arithmetic over aggregates. The grammar extends
that of :mod:`quadsim.gate.compare`'s relation rules (and, like it, is parsed here and never
evaluated by Python's ``eval``)::

    objective  := expression
    constraint := expression comparison expression
    comparison := "<" | "<=" | ">" | ">=" | "=="
    expression := term (("+" | "-") term)*
    term       := factor (("*" | "/") factor)*
    factor     := number | aggregate "(" metric ")" | "param(" parameter ")"
                | ("+" | "-") factor | "(" expression ")"
    aggregate  := mean | median | min | max | sum | std | count

for example ``mean(z_itae) + 0.05 * mean(u1_chattering)``, ``max(max_tilt_deg) <= 30`` and
``count(diverged) == 0``. ``param(kp.z)`` is the value of a tuned parameter itself, for a
penalty on the gains (``mean(z_ss_error_abs) + 1e-4 * param(kp.z)``). ``std`` is the
population standard deviation (``ddof = 0``); ``count`` is the number of members where the
metric is true (booleans) or non-zero and not NaN (numbers). Every other aggregate
propagates NaN: a member whose metric is undefined (a diverged flight has NaN metrics) makes
the aggregate NaN, and a candidate whose objective or any constraint is NaN is *infeasible*;
nothing is silently averaged away.

A constraint's *violation* is 0 where it holds, and otherwise how far it misses:
``max(0, left - right)`` for ``<=``/``<`` (the mirror for ``>=``/``>``), ``|left - right|``
for ``==`` (at least the smallest positive double, so a strict inequality missed at equality
still counts), and ``inf`` where a side is NaN. Differential evolution ranks infeasible
candidates by these violations (Lampinen's rules, :func:`scipy.optimize.differential_evolution`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NoReturn

import numpy as np

from ..foundation.errors import FieldProblem, InputError
from ..foundation.expressions import COMPARISONS, Expr, ExpressionParser, evaluate, leaves

__all__ = [
    "AGGREGATES",
    "Aggregate",
    "Constraint",
    "Param",
    "Objective",
    "ObjectiveError",
    "parse_constraint",
    "parse_objective",
]


class ObjectiveError(InputError):
    """A tuning objective or constraint that cannot be used."""

    heading = "invalid tuning objective"


def _count(values: np.ndarray) -> float:
    if values.dtype == bool:
        return float(np.count_nonzero(values))
    values = values.astype(float)
    return float(np.count_nonzero(~np.isnan(values) & (values != 0)))


#: Aggregates over the robustness set: name -> reduction of a 1-D array of member values.
AGGREGATES = {
    "mean": lambda v: float(np.mean(v.astype(float))),
    "median": lambda v: float(np.median(v.astype(float))),
    "min": lambda v: float(np.min(v.astype(float))),
    "max": lambda v: float(np.max(v.astype(float))),
    "sum": lambda v: float(np.sum(v.astype(float))),
    "std": lambda v: float(np.std(v.astype(float))),
    "count": _count,
}

_TOKEN = re.compile(
    r"""\s*(?:
        (?P<number>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)
      | (?P<name>[A-Za-z_][A-Za-z0-9_.]*)
      | (?P<cmp><=|>=|==|<|>)
      | (?P<op>[-+*/()])
    )""",
    re.VERBOSE,
)

_FORM = (
    "numbers, AGG(metric) with AGG one of "
    + ", ".join(AGGREGATES)
    + ", param(name), + - * / and parentheses"
)


@dataclass(frozen=True)
class Aggregate:
    """``func(metric)``: one metric reduced over the members of the robustness set."""

    func: str
    metric: str

    def text(self) -> str:
        return f"{self.func}({self.metric})"


@dataclass(frozen=True)
class Param:
    """``param(name)``: the value of a tuned parameter."""

    name: str

    def text(self) -> str:
        return f"param({self.name})"


# An expression tree (quadsim.foundation.expressions): a float, an Aggregate, a Param, ("neg", e) or
# (op, left, right).


def _value(expr: Expr, values: Mapping[Aggregate | Param, float]) -> float:
    return evaluate(expr, values.__getitem__)


@dataclass(frozen=True)
class Objective:
    """A parsed objective expression (to be minimised)."""

    text: str
    expr: Expr

    @property
    def aggregates(self) -> list[Aggregate]:
        """Every ``func(metric)`` the expression reads, in order of first appearance."""
        return leaves(self.expr, Aggregate)

    @property
    def params(self) -> list[Param]:
        """Every ``param(name)`` the expression reads."""
        return leaves(self.expr, Param)

    def value(self, values: Mapping[Aggregate | Param, float]) -> float:
        """The objective for aggregate ``values``."""
        return _value(self.expr, values)


@dataclass(frozen=True)
class Constraint:
    """A parsed constraint ``left comparison right``."""

    text: str
    left: Expr
    comparison: str
    right: Expr

    @property
    def aggregates(self) -> list[Aggregate]:
        return leaves(("+", self.left, self.right), Aggregate)

    @property
    def params(self) -> list[Param]:
        return leaves(("+", self.left, self.right), Param)

    def evaluate(self, values: Mapping[Aggregate | Param, float]) -> tuple[float, float, float]:
        """Both sides and the violation (0 where the constraint holds; see the module doc)."""
        left, right = _value(self.left, values), _value(self.right, values)
        if math.isnan(left) or math.isnan(right):
            return left, right, math.inf
        if COMPARISONS[self.comparison](left, right):
            return left, right, 0.0
        with np.errstate(all="ignore"):
            if self.comparison in ("<", "<="):
                miss = float(np.float64(left) - np.float64(right))
            elif self.comparison in (">", ">="):
                miss = float(np.float64(right) - np.float64(left))
            else:
                miss = abs(float(np.float64(left) - np.float64(right)))
        if math.isnan(miss):  # inf - inf: a side is infinite the wrong way
            miss = math.inf
        return left, right, max(miss, np.finfo(float).tiny)


def aggregate_values(
    aggregates: Sequence[Aggregate], metrics: Mapping[str, np.ndarray]
) -> dict[Aggregate | Param, float]:
    """Reduce the member values ``metrics[name]`` (1-D, one per member) for each aggregate.

    The values an objective reads: a caller adds the ``param(name)`` terms to them.
    """
    return {a: AGGREGATES[a.func](np.asarray(metrics[a.metric])) for a in aggregates}


class _Parser(ExpressionParser):
    """The objective/constraint grammar: leaves are ``AGG(metric)`` and ``param(name)``."""

    def __init__(self, text: str, source: str, what: str):
        self.source, self.what = source, what
        super().__init__(text, _TOKEN)

    def fail(self, problem: str) -> NoReturn:
        form = "EXPR" if self.what == "objective" else "EXPR (<|<=|>|>=|==) EXPR"
        raise ObjectiveError(
            self.source,
            [FieldProblem(f"{self.what} {self.text!r}", problem, f"{form} with EXPR of {_FORM}")],
        )

    def leaf(self, kind: str, value: str, col: int) -> Expr:
        if kind == "name" and value == "param":
            nxt = self.peek()
            if nxt is None or nxt[1] != "(":
                self.fail(f"param at column {col + 1} must be followed by '(' parameter ')'")
            self.i += 1
            kind2, name, col2 = self.take()
            if kind2 != "name":
                self.fail(f"param() takes a parameter name, got {name!r} at column {col2 + 1}")
            closing = self.take()
            if closing[1] != ")":
                self.fail(f"expected ')' after param({name} at column {closing[2] + 1}")
            return Param(name)
        if kind == "name":
            nxt = self.peek()
            if value not in AGGREGATES:
                if nxt is not None and nxt[1] == "(":
                    self.fail(f"unknown aggregate {value!r} at column {col + 1}")
                self.fail(
                    f"metric {value!r} at column {col + 1} needs an aggregate over the "
                    f"robustness set, e.g. mean({value}) or max({value})"
                )
            if nxt is None or nxt[1] != "(":
                self.fail(f"{value} at column {col + 1} must be followed by '(' metric ')'")
            self.i += 1
            kind2, metric, col2 = self.take()
            if kind2 != "name" or metric in AGGREGATES:
                self.fail(f"{value}() takes one metric name, got {metric!r} at column {col2 + 1}")
            closing = self.take()
            if closing[1] != ")":
                self.fail(f"expected ')' after {value}({metric} at column {closing[2] + 1}")
            return Aggregate(value, metric)
        self.fail(f"expected a number or AGG(metric) at column {col + 1}, got {value!r}")


def parse_objective(text: str, source: str = "tune") -> Objective:
    """Parse an objective (grammar in the module docstring).

    Raises
    ------
    ObjectiveError
        If the text does not follow the grammar or reads no metric.

    Examples
    --------
    >>> parse_objective("mean(z_itae) + 0.05 * mean(u1_chattering)").aggregates
    [Aggregate(func='mean', metric='z_itae'), Aggregate(func='mean', metric='u1_chattering')]
    """
    parser = _Parser(text, source, "objective")
    expr = parser.expression()
    if parser.peek() is not None:
        token = parser.peek()
        assert token is not None
        if token[0] == "cmp":
            parser.fail("an objective has no comparison (that is a constraint)")
        parser.fail(f"unexpected {token[1]!r} at column {token[2] + 1}")
    parser.check_depth(expr)
    objective = Objective(text.strip(), expr)
    if not objective.aggregates:
        parser.fail("reads no metric: it would be the same for every candidate")
    return objective


def parse_constraint(text: str, source: str = "tune") -> Constraint:
    """Parse a constraint ``EXPR comparison EXPR`` (grammar in the module docstring).

    Raises
    ------
    ObjectiveError
        If the text does not follow the grammar or reads no metric.
    """
    parser = _Parser(text, source, "constraint")
    left = parser.expression()
    token = parser.take() if parser.peek() is not None else None
    if token is None or token[0] != "cmp":
        parser.fail("needs one comparison (<, <=, >, >=, ==) between two expressions")
    assert token is not None
    right = parser.expression()
    if parser.peek() is not None:
        token2 = parser.peek()
        assert token2 is not None
        parser.fail(f"unexpected {token2[1]!r} after the right-hand side")
    parser.check_depth(left, right)
    constraint = Constraint(text.strip(), left, token[1], right)
    if not constraint.aggregates:
        parser.fail("reads no metric: it would hold for every candidate or for none")
    return constraint
