"""Relation rules between controllers of one case, e.g.
``fosmc.z_ss_error_pct <= 0.2 * fbl.z_ss_error_pct``.

The grammar (parsed here, never evaluated by Python's ``eval``)::

    rule       := [scope ":"] expression comparison expression
    scope      := scenario name (the rule applies to that scenario only)
    comparison := "<" | "<=" | ">" | ">=" | "=="
    expression := term (("+" | "-") term)*
    term       := factor (("*" | "/") factor)*
    factor     := number | controller "." metric | ("+" | "-") factor | "(" expression ")"

A rule without scope applies to every case that has all controllers it names. A comparison
involving NaN is false: an undefined metric never satisfies a rule. ``==`` is exact
floating-point equality.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NoReturn

from ..foundation.errors import FieldProblem
from ..foundation.expressions import (
    COMPARISONS,
    MAX_DEPTH,
    Expr,
    ExpressionParser,
    evaluate,
    leaves,
)
from ..foundation.files import check_text
from .cases import CompareError

__all__ = ["MAX_RULE_DEPTH", "Ref", "Rule", "parse_rule"]


#: Deepest nesting of parentheses, signs and chained operators in a relation rule. The parser
#: and the evaluation recurse once per level; real rules nest a few levels, and a limit gives
#: a message where 5000 parentheses would exhaust Python's stack.
MAX_RULE_DEPTH = MAX_DEPTH


_TOKEN = re.compile(
    r"""\s*(?:
        (?P<number>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)
      | (?P<ref>[A-Za-z][A-Za-z0-9_\-]*\.[A-Za-z_][A-Za-z0-9_]*)
      | (?P<cmp><=|>=|==|<|>)
      | (?P<op>[-+*/()])
    )""",
    re.VERBOSE,
)


_SCOPE = re.compile(r"^\s*([A-Za-z0-9][A-Za-z0-9_.\-]*)\s*:(?!=)")


@dataclass(frozen=True)
class Ref:
    """``controller.metric``: a metric of one controller in the case being checked."""

    controller: str
    metric: str

    def text(self) -> str:
        return f"{self.controller}.{self.metric}"


@dataclass(frozen=True)
class Rule:
    """A parsed relation rule ``[scope:] left comparison right``."""

    text: str
    left: Expr
    comparison: str
    right: Expr
    scope: str | None = None

    @property
    def refs(self) -> list[Ref]:
        """Every ``controller.metric`` the rule reads, in order of appearance."""
        return leaves(("+", self.left, self.right), Ref)

    def evaluate(self, rows: Mapping[str, Mapping[str, Any]]) -> tuple[float, float, bool]:
        """Values of both sides for ``rows`` (controller -> metrics) and whether it holds."""

        def value_of(ref: Ref) -> float:
            return float(rows[ref.controller][ref.metric])

        left, right = evaluate(self.left, value_of), evaluate(self.right, value_of)
        holds = not (math.isnan(left) or math.isnan(right)) and COMPARISONS[self.comparison](
            left, right
        )
        return left, right, bool(holds)


class _Parser(ExpressionParser):
    """The rule grammar: leaves are ``controller.metric`` references."""

    def __init__(self, text: str, source: str):
        self.source = source
        super().__init__(text, _TOKEN)

    def fail(self, problem: str) -> NoReturn:
        raise CompareError(
            self.source,
            [
                FieldProblem(
                    f"rule {self.text!r}",
                    problem,
                    "[scenario:] EXPR (<|<=|>|>=|==) EXPR with EXPR made of numbers, "
                    "controller.metric, + - * / and parentheses",
                )
            ],
        )

    def leaf(self, kind: str, value: str, column: int) -> Expr:
        if kind == "ref":
            controller, metric = value.split(".", 1)
            return Ref(controller, metric)
        self.fail(f"expected a number or controller.metric at column {column + 1}, got {value!r}")


def parse_rule(text: str, source: str = "rule") -> Rule:
    """Parse a relation rule (grammar in the module docstring).

    Raises
    ------
    CompareError
        If the text does not follow the grammar.
    """
    check_text(text, source, CompareError, "rule")  # e.g. a non-UTF-8 byte in an argument
    scope = None
    body = text
    match = _SCOPE.match(text)
    if match is not None:
        scope, body = match.group(1), text[match.end() :]
    parser = _Parser(body, source)
    parser.text = text
    left = parser.expression()
    token = parser.take() if parser.peek() is not None else None
    if token is None or token[0] != "cmp":
        parser.fail("needs one comparison (<, <=, >, >=, ==) between two expressions")
    right = parser.expression()
    extra = parser.peek()
    if extra is not None:
        parser.fail(f"unexpected {extra[1]!r} after the right-hand side")
    parser.check_depth(left, right)
    rule = Rule(text=text.strip(), left=left, comparison=token[1], right=right, scope=scope)
    if not rule.refs:
        parser.fail("names no controller.metric: it would not test any result")
    return rule
