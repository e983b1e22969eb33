r"""The value grammar of sweep parameters: lists, grids and distributions, parsed without eval.

A parameter's values are written as one of

``a, b, c``
    An explicit list. Items are numbers (``2``, ``-1.5e-3``) or bare words (``sign``,
    ``tanh``), so categorical options can be swept too.
``linspace(a, b, n)``
    ``n >= 1`` evenly spaced values from ``a`` to ``b`` inclusive (:func:`numpy.linspace`).
``logspace(a, b, n)``
    ``n`` values from :math:`10^a` to :math:`10^b`, evenly spaced in decades
    (:func:`numpy.logspace`; ``a`` and ``b`` are exponents, as in numpy).
``range(a, b, step)``
    ``a, a + step, ...`` while short of ``b`` (half-open, as :func:`numpy.arange`); ``step``
    defaults to 1 and may be negative. Integer arguments give integers.
``uniform(a, b)``, ``normal(mu, sigma)``, ``loguniform(a, b)``
    Distributions for Monte Carlo or Latin-hypercube draws (``--samples``); a distribution is
    not a list of values and needs a sample count.

The grammar is a tokenizer plus a recursive-descent parser over this fixed set of calls:
nothing in the text is ever evaluated as Python. Every malformed input raises
:class:`GrammarError` with a message saying what was expected.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.special import ndtri

__all__ = [
    "MAX_POINTS",
    "Distribution",
    "GrammarError",
    "Scalar",
    "count_points",
    "parse_values",
]

Scalar = float | int | str | bool

#: Largest number of values one grid expression may produce (a typo guard, e.g. range(0,1e9)).
MAX_VALUES = 1_000_000

#: Largest number of points one sweep may have. A sweep is expanded into validated scenarios
#: (several kB each) before any chunk runs, and a dry run prints from that expansion too, so
#: ten million points would end in MemoryError rather than in a table: split a larger study
#: into several sweeps (e.g. one per value of the outermost parameter).
MAX_POINTS = 1_000_000

_TOKEN = re.compile(
    r"\s*(?:(?P<number>[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)"
    r"|(?P<word>[A-Za-z_][A-Za-z0-9_.\-]*)|(?P<punct>[(),]))"
)


class GrammarError(ValueError):
    """A parameter value expression that does not follow the grammar."""


@dataclass(frozen=True)
class Distribution:
    r"""A one-dimensional distribution sampled by inverse transform of uniform numbers.

    ``uniform(a, b)``: :math:`a + (b - a) u`; ``loguniform(a, b)``: :math:`a (b/a)^u`
    (uniform in :math:`\log x`, ``0 < a < b``); ``normal(mu, sigma)``:
    :math:`\mu + \sigma \Phi^{-1}(u)`. Transforming given :math:`u \in [0, 1)` (rather than
    drawing directly) lets Monte Carlo and Latin-hypercube sampling share one code path.
    """

    kind: Literal["uniform", "normal", "loguniform"]
    a: float
    b: float

    def transform(self, u: np.ndarray) -> np.ndarray:
        """Map uniform numbers ``u`` in [0, 1) to draws of this distribution."""
        u = np.asarray(u, dtype=float)
        if self.kind == "uniform":
            return self.a + (self.b - self.a) * u
        if self.kind == "loguniform":
            return np.exp(math.log(self.a) + (math.log(self.b) - math.log(self.a)) * u)
        # u = 0 would map to -inf; LHS and default_rng.random never give exactly 0 in practice,
        # but clip to the smallest positive double so a draw can never be infinite.
        return self.a + self.b * ndtri(np.clip(u, np.finfo(float).tiny, 1.0))

    def __str__(self) -> str:
        return f"{self.kind}({self.a:g},{self.b:g})"


def count_points(
    values: dict[str, list[Scalar] | Distribution],
    mode: Literal["grid", "zip"] = "grid",
    samples: int | None = None,
    replicates: int | None = None,
) -> int:
    """The number of points of a sweep, from its parameters' values, without building any.

    Parameters
    ----------
    values : dict
        Parameter name -> its values or distribution (as from :func:`parse_values`).
    mode : {"grid", "zip"}
        ``grid``: the product of the list lengths, times ``samples`` if there are
        distributions (draws are crossed with the lists); ``zip``: the lists' common length
        (draw i goes with value i), or ``samples`` if every parameter is a distribution.
    samples : int, optional
        Draws of the distributions.
    replicates : int, optional
        Seeds per point: every point above runs once per seed.

    Raises
    ------
    GrammarError
        If the count exceeds :data:`MAX_POINTS`; the message shows how it arises.
    """
    lists = {n: len(v) for n, v in values.items() if not isinstance(v, Distribution)}
    draws = samples if samples is not None and len(lists) < len(values) else 1
    if mode == "zip" and lists:  # unequal lengths are refused later; the longest bounds it
        count = max(lists.values())
        parts = [f"{count} zipped values"]
    elif mode == "zip":
        count, parts = draws, [f"{draws} samples"]
    else:
        count = math.prod(lists.values()) * draws
        parts = [f"{n}: {k} values" for n, k in lists.items()]
        parts += [f"{draws} samples"] if draws > 1 else []
    if replicates is not None and replicates > 1:
        count *= replicates
        parts.append(f"{replicates} replicates")
    if count > MAX_POINTS:
        raise GrammarError(
            f"the sweep has {count:,} points ({' x '.join(parts)}); the limit is {MAX_POINTS:,}:"
            " use fewer values or samples, or split it into several sweeps"
        )
    return count


def _tokens(text: str) -> list[tuple[str, str]]:
    out, pos = [], 0
    text = text.rstrip()
    while pos < len(text):
        match = _TOKEN.match(text, pos)
        if match is None or match.end() == pos:
            raise GrammarError(f"unexpected character {text[pos:].strip()[:1]!r} in {text!r}")
        kind = match.lastgroup
        assert kind is not None
        out.append((kind, match.group(kind)))
        pos = match.end()
    return out


def _number(token: str) -> float | int:
    value = float(token)
    if re.fullmatch(r"[+-]?\d+", token):
        return int(token)
    return value


_GRIDS = {"linspace": (3, 3), "logspace": (3, 3), "range": (2, 3)}
_DISTRIBUTIONS = {"uniform", "normal", "loguniform"}


def parse_values(text: str | Scalar | list) -> list[Scalar] | Distribution:
    """Parse a parameter's values.

    Parameters
    ----------
    text : str, number, bool or list
        An expression of the grammar (see the module docstring); a YAML scalar or list is
        taken as its values directly.

    Returns
    -------
    list or Distribution
        The values in order, or the distribution to draw from.

    Raises
    ------
    GrammarError
        For malformed input, empty ranges and invalid arguments.

    Examples
    --------
    >>> parse_values("linspace(0.1, 0.9, 3)")
    [0.1, 0.5, 0.9]
    >>> parse_values("2,3.5,sign")
    [2, 3.5, 'sign']
    """
    if isinstance(text, bool | int | float):
        return [_finite(text)]
    if isinstance(text, list):
        if not text:
            raise GrammarError("empty list of values")
        return [_literal(item) for item in text]
    tokens = _tokens(str(text))
    if not tokens:
        raise GrammarError("no values given")
    kind, value = tokens[0]
    if kind == "word" and len(tokens) > 1 and tokens[1] == ("punct", "("):
        return _call(value, tokens[2:], str(text))
    return _list(tokens, str(text))


def _literal(item: object) -> Scalar:
    if isinstance(item, bool | int | float):
        return _finite(item)
    if isinstance(item, str):
        values = parse_values(item)
        if isinstance(values, Distribution) or len(values) != 1:
            raise GrammarError(f"list item {item!r} must be a single value")
        return values[0]
    raise GrammarError(f"list item {item!r} must be a number or a word")


def _finite(value: Scalar) -> Scalar:
    if isinstance(value, float) and not math.isfinite(value):
        raise GrammarError(f"value {value!r} is not finite")
    return value


def _list(tokens: list[tuple[str, str]], text: str) -> list[Scalar]:
    values: list[Scalar] = []
    expect_item = True
    for kind, token in tokens:
        if expect_item:
            if kind == "number":
                values.append(_number(token))
            elif kind == "word":
                if token in _GRIDS or token in _DISTRIBUTIONS:
                    raise GrammarError(f"{token} must be followed by '(' arguments ')' in {text!r}")
                values.append({"true": True, "false": False}.get(token.lower(), token))
            else:
                raise GrammarError(f"expected a value, got {token!r} in {text!r}")
        elif (kind, token) != ("punct", ","):
            raise GrammarError(f"expected ',' between values, got {token!r} in {text!r}")
        expect_item = not expect_item
    if expect_item:
        raise GrammarError(f"trailing ',' in {text!r}")
    return values


def _call(name: str, tokens: list[tuple[str, str]], text: str) -> list[Scalar] | Distribution:
    if name not in _GRIDS and name not in _DISTRIBUTIONS:
        known = ", ".join(sorted([*_GRIDS, *_DISTRIBUTIONS]))
        raise GrammarError(f"unknown function {name!r} in {text!r}; known: {known}")
    if not tokens or tokens[-1] != ("punct", ")"):
        raise GrammarError(f"{name}(...) is missing its closing ')' in {text!r}")
    args: list[float | int] = []
    expect_arg = True
    for kind, token in tokens[:-1]:
        if expect_arg:
            if kind != "number":
                raise GrammarError(f"{name}() takes numbers, got {token!r} in {text!r}")
            args.append(_number(token))
        elif (kind, token) != ("punct", ","):
            raise GrammarError(f"expected ',' or ')' in {name}(...), got {token!r} in {text!r}")
        expect_arg = not expect_arg
    if expect_arg and args:
        raise GrammarError(f"trailing ',' in {text!r}")
    if name in _DISTRIBUTIONS:
        return _distribution(name, args, text)
    low, high = _GRIDS[name]
    if not low <= len(args) <= high:
        count = f"{low}" if low == high else f"{low} or {high}"
        raise GrammarError(f"{name}() takes {count} arguments, got {len(args)} in {text!r}")
    return _grid(name, args, text)


def _grid(name: str, args: list[float | int], text: str) -> list[Scalar]:
    if name in ("linspace", "logspace"):
        a, b, n = args
        if not isinstance(n, int) or n < 1:
            raise GrammarError(f"{name}(a, b, n): n must be a whole number >= 1 in {text!r}")
        if n > MAX_VALUES:
            raise GrammarError(f"{name}() asks for {n} values; the limit is {MAX_VALUES}")
        values = np.linspace(a, b, n) if name == "linspace" else np.logspace(a, b, n)
        if not np.all(np.isfinite(values)):
            raise GrammarError(f"{name}() gives non-finite values in {text!r}")
        return [float(v) for v in values]
    a, b = args[0], args[1]
    step = args[2] if len(args) == 3 else 1
    if step == 0:
        raise GrammarError(f"range(a, b, step): step must not be 0 in {text!r}")
    count = math.ceil((b - a) / step)
    if count <= 0:
        raise GrammarError(f"range() is empty in {text!r}: no value from {a} towards {b}")
    if count > MAX_VALUES:
        raise GrammarError(f"range() gives {count} values; the limit is {MAX_VALUES}")
    if all(isinstance(v, int) for v in (a, b, step)):
        return [int(a + i * step) for i in range(count)]
    # a + i*step (not repeated addition) keeps each value within one rounding of exact.
    return [float(a + i * step) for i in range(count)]


def _distribution(name: str, args: list[float | int], text: str) -> Distribution:
    if len(args) != 2:
        raise GrammarError(f"{name}() takes 2 arguments, got {len(args)} in {text!r}")
    a, b = float(args[0]), float(args[1])
    if name == "uniform" and not a < b:
        raise GrammarError(f"uniform(a, b) needs a < b in {text!r}")
    if name == "loguniform" and not 0 < a < b:
        raise GrammarError(f"loguniform(a, b) needs 0 < a < b in {text!r}")
    if name == "normal" and not b > 0:
        raise GrammarError(f"normal(mu, sigma) needs sigma > 0 in {text!r}")
    return Distribution(name, a, b)  # type: ignore[arg-type]
