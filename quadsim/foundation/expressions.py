"""Arithmetic over named leaves, parsed without ``eval``: the grammar that ``compare``'s rules and
``tune``'s objectives share.

::

    EXPR   := TERM (('+' | '-') TERM)*
    TERM   := FACTOR (('*' | '/') FACTOR)*
    FACTOR := NUMBER | LEAF | ('+' | '-') FACTOR | '(' EXPR ')'

A tree is a float, a leaf object, ``("neg", e)`` or ``(op, left, right)``. What a leaf is
(``controller.metric``, ``mean(metric)``, ``param(name)``) is the caller's: a subclass of
:class:`ExpressionParser` implements :meth:`~ExpressionParser.leaf`. Nesting is bounded
(:data:`MAX_DEPTH`) in the parser and for long operator chains, so an adversarial text gets a
message, never a RecursionError. Evaluation follows IEEE semantics: x/0 is +-inf, 0/0 and
inf - inf are NaN.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any, NoReturn

import numpy as np

__all__ = [
    "COMPARISONS",
    "MAX_DEPTH",
    "Expr",
    "ExpressionParser",
    "depth",
    "evaluate",
    "leaves",
]

#: Deepest nesting of parentheses and signs, and longest operator chain, accepted.
MAX_DEPTH = 100

# A tree: a float, a leaf, ("neg", e) or (op, left, right).
Expr = Any

#: The comparisons of rules and constraints, by their token.
COMPARISONS: dict[str, Callable[[float, float], bool]] = {
    "<": lambda a, b: a < b,
    "<=": lambda a, b: a <= b,
    ">": lambda a, b: a > b,
    ">=": lambda a, b: a >= b,
    "==": lambda a, b: a == b,
}


class ExpressionParser:
    """Recursive descent over the tokens of one text (see the module docstring).

    Parameters
    ----------
    text : str
        What to parse.
    token : re.Pattern
        Token pattern with named groups; the group ``op`` must match ``+ - * / ( )``.
    """

    def __init__(self, text: str, token: re.Pattern[str]):
        self.text = text
        self.tokens: list[tuple[str, str, int]] = []
        pos = 0
        while pos < len(text):
            if text[pos:].strip() == "":
                break
            match = token.match(text, pos)
            if match is None or match.end() == pos:
                self.fail(f"unexpected character {text[pos:].strip()[0]!r} at column {pos + 1}")
            kind = match.lastgroup
            assert kind is not None
            self.tokens.append((kind, match.group(kind), match.start(kind)))
            pos = match.end()
        self.i = 0
        self.depth = 0  # nesting of factor() calls: parentheses and signs

    def fail(self, problem: str) -> NoReturn:
        """Raise the caller's input error for ``problem`` (override)."""
        raise ValueError(problem)

    def leaf(self, kind: str, value: str, column: int) -> Expr:
        """The tree of a token that is not a number or an operator (override)."""
        self.fail(f"unexpected {value!r} at column {column + 1}")

    def peek(self) -> tuple[str, str, int] | None:
        return self.tokens[self.i] if self.i < len(self.tokens) else None

    def take(self) -> tuple[str, str, int]:
        token = self.peek()
        if token is None:
            self.fail("ends too early")
        self.i += 1
        return token

    def expression(self) -> Expr:
        node = self.term()
        while (t := self.peek()) is not None and t[0] == "op" and t[1] in "+-":
            self.i += 1
            node = (t[1], node, self.term())
        return node

    def term(self) -> Expr:
        node = self.factor()
        while (t := self.peek()) is not None and t[0] == "op" and t[1] in "*/":
            self.i += 1
            node = (t[1], node, self.factor())
        return node

    def factor(self) -> Expr:
        self.depth += 1
        if self.depth > MAX_DEPTH:
            self.fail(f"nests deeper than {MAX_DEPTH} levels; simplify it")
        try:
            kind, value, column = self.take()
            if kind == "number":
                return float(value)
            if kind == "op" and value in "+-":
                inner = self.factor()
                return ("neg", inner) if value == "-" else inner
            if kind == "op" and value == "(":
                node = self.expression()
                closing = self.take()
                if closing[1] != ")":
                    self.fail(f"expected ')' at column {closing[2] + 1}")
                return node
            return self.leaf(kind, value, column)
        finally:
            self.depth -= 1

    def check_depth(self, *trees: Expr) -> None:
        """Refuse long operator chains (``a + b + c + ...``), which nest without parentheses."""
        if max(depth(t) for t in trees) > MAX_DEPTH:
            self.fail(f"nests deeper than {MAX_DEPTH} levels (chained operators); simplify it")


def depth(expr: Expr) -> int:
    """Levels of a tree, counted without recursion (the tree may be deep)."""
    deepest, stack = 0, [(expr, 1)]
    while stack:
        node, level = stack.pop()
        deepest = max(deepest, level)
        if isinstance(node, tuple):
            stack.extend((sub, level + 1) for sub in node[1:])
    return deepest


def leaves(expr: Expr, kind: type | tuple[type, ...]) -> list:
    """The distinct leaves of ``kind`` in a tree, in reading order."""
    found: list = []
    stack = [expr]
    while stack:
        node = stack.pop()
        if isinstance(node, kind):
            if node not in found:
                found.append(node)
        elif isinstance(node, tuple):
            stack.extend(reversed(node[1:]))
    return found


def evaluate(expr: Expr, value_of: Callable[[Any], float]) -> float:
    """The value of a tree, ``value_of(leaf)`` giving each leaf's (IEEE arithmetic)."""
    if isinstance(expr, float):
        return expr
    if not isinstance(expr, tuple):
        return float(value_of(expr))
    if expr[0] == "neg":
        return -evaluate(expr[1], value_of)
    a = np.float64(evaluate(expr[1], value_of))
    b = np.float64(evaluate(expr[2], value_of))
    with np.errstate(all="ignore"):
        if expr[0] == "+":
            return float(a + b)
        if expr[0] == "-":
            return float(a - b)
        if expr[0] == "*":
            return float(a * b)
        return float(a / b)
