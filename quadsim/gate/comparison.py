"""Regression gate: compare result metrics with a committed baseline and relation rules.

Two kinds of check, both over ``summary.parquet`` tables (one row per run and controller):
tolerance checks of every baseline value (:mod:`.baseline`) and relation rules between
controllers of one case (:mod:`.rules`). Problems with the input (a malformed file or rule, an
unknown controller or metric) raise :class:`~quadsim.gate.cases.CompareError`; a check that
fails is a result, not an exception.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ..foundation.errors import FieldProblem
from ..simulation.columns import metric_columns
from .baseline import Baseline, _json_value
from .cases import CompareError, _index
from .rules import Rule, parse_rule

__all__ = ["Comparison", "compare"]


@dataclass
class Comparison:
    """Outcome of :func:`compare`: every tolerance and rule check, and whether all passed."""

    tolerance_checks: list[dict[str, Any]]
    rule_checks: list[dict[str, Any]]
    missing: list[dict[str, str]]
    new: list[dict[str, str]]

    @property
    def failures(self) -> list[dict[str, Any]]:
        """Checks that failed: moved metrics, broken rules and baseline cases not in results."""
        return (
            [c for c in self.tolerance_checks if not c["ok"]]
            + [c for c in self.rule_checks if not c["holds"]]
            + self.missing
        )

    @property
    def ok(self) -> bool:
        return not self.failures

    def to_json(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "moved": [_jsonable(c) for c in self.tolerance_checks if not c["ok"]],
            "rules": [_jsonable(c) for c in self.rule_checks],
            "missing": self.missing,
            "new": self.new,
            "checked": {"metrics": len(self.tolerance_checks), "rules": len(self.rule_checks)},
        }


def _jsonable(check: dict[str, Any]) -> dict[str, Any]:
    return {
        key: (_json_value(value) if isinstance(value, float | np.generic) else value)
        for key, value in check.items()
    }


def compare(
    summary: pd.DataFrame,
    baseline: Baseline | None = None,
    rules: Sequence[str | Rule] = (),
) -> Comparison:
    """Check ``summary`` against a baseline's tolerances and rules, plus extra ``rules``.

    Parameters
    ----------
    summary : pandas.DataFrame
        Rows of one or several runs or sweeps (see :func:`load_summaries`).
    baseline : Baseline, optional
        Reference values; without one only the rules are checked.
    rules : sequence of str or Rule
        Further relation rules (parsed with :func:`parse_rule`).

    Raises
    ------
    CompareError
        If a rule or the baseline names a controller or metric that the results lack.
    """
    index = _index(summary)
    available_metrics = metric_columns(summary)
    controllers = sorted({ctrl for _, ctrl in index})
    cases = sorted({case for case, _ in index})
    # Rules of the baseline describe the whole suite: one whose scenario or controllers are
    # absent from these results is reported as missing (a failed check), while a rule given
    # here that cannot apply is a mistake in the input.
    baseline_rules = list(baseline.rules if baseline else [])
    given_rules = [r if isinstance(r, Rule) else parse_rule(r) for r in rules]
    all_rules = baseline_rules + given_rules
    scenarios = sorted(set(summary["scenario"].astype(str)))
    problems: list[FieldProblem] = []
    for rule in all_rules:
        for ref in rule.refs:
            if ref.controller not in controllers:
                problems.append(
                    FieldProblem(
                        f"rule {rule.text!r}",
                        f"unknown controller {ref.controller!r}",
                        ", ".join(controllers),
                    )
                )
            if ref.metric not in available_metrics:
                problems.append(
                    FieldProblem(
                        f"rule {rule.text!r}",
                        f"unknown metric {ref.metric!r}",
                        ", ".join(available_metrics),
                    )
                )
        if rule in given_rules and rule.scope is not None and rule.scope not in scenarios:
            problems.append(
                FieldProblem(
                    f"rule {rule.text!r}", f"unknown scenario {rule.scope!r}", ", ".join(scenarios)
                )
            )
    if baseline is not None:
        unknown = [m for m in baseline.metrics if m not in available_metrics]
        problems += [
            FieldProblem(f"metrics: {m!r}", "not in the results", ", ".join(available_metrics))
            for m in unknown
        ]
        problems += _value_type_problems(baseline, summary)
    if problems:
        source = str(baseline.path) if baseline is not None and baseline.path else "compare"
        raise CompareError(source, problems)

    tolerance_checks: list[dict[str, Any]] = []
    missing: list[dict[str, str]] = []
    new: list[dict[str, str]] = []
    if baseline is not None:
        for case, ctrls in sorted(baseline.values.items()):
            for ctrl, metrics in sorted(ctrls.items()):
                row = index.get((case, ctrl))
                if row is None:
                    missing.append({"case": case, "controller": ctrl, "problem": "not in results"})
                    continue
                for metric in baseline.metrics:
                    if metric not in metrics:
                        continue
                    tolerance_checks.append(
                        _tolerance_check(case, ctrl, metric, row[metric], metrics[metric], baseline)
                    )
        new = [
            {"case": case, "controller": ctrl}
            for case, ctrl in sorted(index)
            if ctrl not in baseline.values.get(case, {})
        ]

    rule_checks: list[dict[str, Any]] = []
    applied: set[str] = set()
    by_case: dict[str, dict[str, pd.Series]] = {}
    for (case, ctrl), row in index.items():
        by_case.setdefault(case, {})[ctrl] = row
    for rule in all_rules:
        needed = {ref.controller for ref in rule.refs}
        for case in cases:
            rows = by_case[case]
            scenario = str(next(iter(rows.values()))["scenario"])
            if rule.scope is not None and rule.scope != scenario:
                continue
            if not needed <= set(rows):
                continue
            left, right, holds = rule.evaluate(rows)
            rule_checks.append(
                {"rule": rule.text, "case": case, "left": left, "right": right, "holds": holds}
            )
            applied.add(rule.text)
    idle = [rule for rule in given_rules if rule.text not in applied]
    missing += [
        {"case": rule.scope or "*", "controller": "*", "problem": f"rule {rule.text!r} not tested"}
        for rule in baseline_rules
        if rule.text not in applied
    ]
    if idle:
        # A rule that tests nothing would pass silently forever: refuse it.
        raise CompareError(
            "compare",
            [
                FieldProblem(
                    f"rule {rule.text!r}",
                    "no case has all of its controllers"
                    + (f" in scenario {rule.scope!r}" if rule.scope else ""),
                    "cases: " + ", ".join(f"{c} ({', '.join(sorted(by_case[c]))})" for c in cases),
                )
                for rule in idle
            ],
        )
    return Comparison(tolerance_checks, rule_checks, missing, new)


def _is_boolean(column: pd.Series) -> bool:
    """Whether a summary column holds a yes/no metric (``diverged``), whatever its dtype."""
    if pd.api.types.is_bool_dtype(column):
        return True
    values = column.dropna()
    return column.dtype == object and len(values) > 0 and all(isinstance(v, bool) for v in values)


def _value_type_problems(baseline: Baseline, summary: pd.DataFrame) -> list[FieldProblem]:
    """Baseline values of the wrong kind: a boolean for a numeric metric, or the reverse.

    Compared as they are, ``"z_rmse": true`` would pass for any non-zero RMSE (truthiness)
    and ``"diverged": 0.5`` for any divergence: both are mistakes in the file, not results.
    """
    boolean = {m: _is_boolean(summary[m]) for m in baseline.metrics if m in summary}
    problems = []
    for case, ctrls in sorted(baseline.values.items()):
        for ctrl, metrics in sorted(ctrls.items()):
            for metric, value in metrics.items():
                if metric not in boolean or isinstance(value, bool) == boolean[metric]:
                    continue
                where = f"values.{case}.{ctrl}.{metric}"
                if boolean[metric]:
                    shown = "null" if isinstance(value, float) and math.isnan(value) else value
                    problem = f"is {shown!r}, but {metric} is a yes/no metric"
                    problems.append(FieldProblem(where, problem, "true or false"))
                else:
                    problem = f"is {json.dumps(value)}, but {metric} is a number"
                    problems.append(FieldProblem(where, problem, "a number, or null if undefined"))
    return problems


def _tolerance_check(
    case: str, ctrl: str, metric: str, current: Any, base: Any, baseline: Baseline
) -> dict[str, Any]:
    tol = baseline.tolerance(metric)
    if isinstance(base, bool) or isinstance(current, bool | np.bool_):
        ok = bool(current) == bool(base)
        current, base = bool(current), bool(base)
    else:
        current, base = float(current), float(base)
        ok = tol.allows(current, base)
    return {
        "case": case,
        "controller": ctrl,
        "metric": metric,
        "baseline": base,
        "current": current,
        "abs_tol": tol.abs,
        "rel_tol": tol.rel,
        "ok": ok,
    }
