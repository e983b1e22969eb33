"""Tables and inline values of the docs, each computed from results files only.

A *block* is a function of the loaded results (``{name: record}``, :func:`.sources.load_results`)
that returns Markdown. ``@block("NAME", "source", ...)`` registers it under the marker name
``NAME`` with the sources it reads; a block whose sources are all deterministic is re-checked
against fresh measurements by ``check``. Verdicts ("holds?") are computed from the numbers too,
so a drift that turns a claim around changes the text.

This module holds the registry and the formatting; the renderers are in :mod:`.run_tables`
(the paper square, scenario runs, sweeps), :mod:`.study_tables` (the studies) and
:mod:`.bench_tables` (benchmark timings).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["BLOCKS", "Block", "num"]

Results = dict[str, dict[str, Any]]


@dataclass(frozen=True)
class Block:
    """A generated block: its marker name, the results files it reads, and its renderer."""

    name: str
    sources: tuple[str, ...]
    render: Callable[[Results], str]
    inline: bool = False
    timing: bool = False


BLOCKS: dict[str, Block] = {}


def block(name: str, *sources: str, inline: bool = False, timing: bool = False):
    """Register a renderer of the block ``name`` that reads the results of ``sources``.

    ``timing`` blocks show wall-clock figures: they are labelled with the machine and date of
    their measurement and always rendered from the committed results files (a re-measurement
    on a loaded machine is not a change of the code).
    """

    def register(render: Callable[[Results], str]) -> Callable[[Results], str]:
        BLOCKS[name] = Block(name, tuple(sources), render, inline, timing)
        return render

    return register


# -- number formatting -------------------------------------------------------------------------


def num(value: float | None, sig: int = 3, missing: str = "–") -> str:
    """``value`` to ``sig`` significant digits: fixed point from 1e-3 to 1e4, else ``7.0e-5``.

    ``None`` (NaN in a results file: undefined, e.g. not settled) prints as ``missing``.
    """
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return missing
    if value == 0:
        return "0"
    magnitude = math.floor(math.log10(abs(value)))
    if -3 <= magnitude < 4:
        decimals = max(sig - 1 - magnitude, 0)
        return f"{value:.{decimals}f}"
    mantissa, exponent = f"{value:.{sig - 1}e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def pct(value: float | None, sig: int = 2) -> str:
    return num(value, sig)


def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def runs(results: Results, name: str) -> dict[str, dict[str, Any]]:
    return results[name]["figures"]["controllers"]


def sweep_rows(results: Results, name: str) -> list[dict[str, Any]]:
    return results[name]["figures"]["rows"]


def rows_of(rows: list[dict[str, Any]], **where: Any) -> list[dict[str, Any]]:
    out = []
    for row in rows:
        if all(_close(row.get(k), v) for k, v in where.items()):
            out.append(row)
    return out


def _close(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, int | float):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    return a == b


def one(rows: list[dict[str, Any]], **where: Any) -> dict[str, Any]:
    found = rows_of(rows, **where)
    if len(found) != 1:
        raise KeyError(f"{len(found)} rows match {where}")
    return found[0]


def measured_on(record: dict[str, Any]) -> str:
    """The label every timing carries: the machine, its load, the date and the commit."""
    m = record["machine"]
    load = " to ".join(f"{x:.1f}" for x in m["load_average"])
    return (
        f"*Measured {record['date']} on commit `{record['commit']}`: {m['cpu']}, {m['cores']} "
        f"cores, load average {load} (shared machine), Python {m['python']}, numpy "
        f"{m['numpy']}, numba {m['numba']}; `{record['command']}`.*"
    )


# The renderers register their blocks on import (after the helpers above exist).
from . import bench_tables, run_tables, study_tables  # noqa: E402, F401
