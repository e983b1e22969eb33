r"""Regression gate: compare result metrics with a committed baseline and relation rules.

Two kinds of check, both over ``summary.parquet`` tables (one row per run and controller):

Tolerance checks
    A *baseline* stores metric values per case (scenario, sweep parameters) and controller.
    A current value :math:`c` matches its baseline value :math:`b` when

    .. math:: |c - b| \le \mathrm{abs} + \mathrm{rel}\,|b|,

    the :func:`numpy.isclose` criterion, with per-metric tolerances (``abs`` in the metric's
    unit, ``rel`` dimensionless). NaN matches NaN only (a metric that is undefined, e.g. the
    overshoot of a hover, must stay undefined); booleans (``diverged``) must be equal.

Relation rules
    Inequalities between controllers of the same case, e.g.
    ``fosmc.z_ss_error_pct <= 0.2 * fbl.z_ss_error_pct``. The grammar (parsed here, never
    evaluated by Python's ``eval``)::

        rule       := [scope ":"] expression comparison expression
        scope      := scenario name (the rule applies to that scenario only)
        comparison := "<" | "<=" | ">" | ">=" | "=="
        expression := term (("+" | "-") term)*
        term       := factor (("*" | "/") factor)*
        factor     := number | controller "." metric | ("+" | "-") factor | "(" expression ")"

    A rule without scope applies to every case that has all controllers it names. A
    comparison involving NaN is false: an undefined metric never satisfies a rule. ``==``
    is exact floating-point equality.

The baseline file (JSON, reviewable in a diff) holds the metric list, tolerances, rules and
values; :func:`update_baseline` rewrites only its values (atomically). Problems with the
input (a malformed file or rule, an unknown controller or metric) raise
:class:`CompareError`; a check that fails is a result, not an exception.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import pandas as pd

from ..foundation.errors import FieldProblem, InputError
from ..foundation.expressions import MAX_DEPTH, Expr, ExpressionParser, evaluate, leaves
from ..foundation.files import check_text, load_json_file

__all__ = [
    "BASELINE_FORMAT",
    "DEFAULT_METRICS",
    "Baseline",
    "CompareError",
    "Comparison",
    "Rule",
    "Tolerance",
    "baseline_from_summary",
    "compare",
    "load_baseline",
    "load_summaries",
    "parse_rule",
    "update_baseline",
]

BASELINE_FORMAT = "quadsim-baseline/1"

#: Metrics a new baseline records: the headline tracking, input and divergence metrics.
DEFAULT_METRICS = (
    "x_ss_error_abs",
    "y_ss_error_abs",
    "z_ss_error_abs",
    "z_ss_error_pct",
    "x_rmse",
    "y_rmse",
    "z_rmse",
    "x_overshoot_pct",
    "y_overshoot_pct",
    "z_overshoot_pct",
    "u1_effort",
    "u1_chattering",
    "max_tilt_deg",
    "diverged",
)

#: Summary columns that identify a row rather than measure it.
ID_COLUMNS = (
    "run_id",
    "scenario",
    "run_index",
    "controller",
    "controller_type",
    "design_mass",
    "plant_mass",
    "status",
)
PARAM_PREFIX = "param_"


class CompareError(InputError):
    """Unusable input to a comparison: every problem found, with what is allowed."""

    heading = "cannot compare"


class ResultsError(CompareError):
    """A results folder that is missing or unreadable (for compare, plot and report alike)."""

    heading = "cannot read results"


#: Deepest nesting of parentheses, signs and chained operators in a relation rule. The parser
#: and the evaluation recurse once per level; real rules nest a few levels, and a limit gives
#: a message where 5000 parentheses would exhaust Python's stack.
MAX_RULE_DEPTH = MAX_DEPTH


# --------------------------------------------------------------------------- results


def load_summaries(results: str | Path | Sequence[str | Path]) -> pd.DataFrame:
    """Read ``summary.parquet`` of one results folder, or of every results folder below one.

    Parameters
    ----------
    results : path or sequence of paths
        A folder holding ``summary.parquet`` (a run or a sweep), or a folder whose
        subfolders (at any depth) hold them.

    Returns
    -------
    pandas.DataFrame
        All rows, with a ``source`` column naming the folder each row came from.
    """
    paths = [Path(results)] if isinstance(results, str | Path) else [Path(p) for p in results]
    frames = []
    for root in paths:
        check_results_folder(root)
        direct = root / "summary.parquet"
        files = [direct] if direct.is_file() else sorted(root.rglob("summary.parquet"))
        files = [f for f in files if not any(part.startswith(".") for part in f.parts[-3:-1])]
        if not files:
            raise ResultsError(
                str(root),
                [FieldProblem("", "no summary.parquet here or below", "a results folder")],
            )
        for f in files:
            frame = read_parquet(f)
            frame["source"] = str(f.parent)
            frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def check_results_folder(folder: Path) -> None:
    """Refuse a results path that does not exist or is not a folder, saying which.

    Raises
    ------
    ResultsError
    """
    allowed = "a folder with summary.parquet, written by quadsim run or quadsim sweep"
    if not folder.exists():
        raise ResultsError(str(folder), [FieldProblem("", "does not exist", allowed)])
    if not folder.is_dir():
        raise ResultsError(str(folder), [FieldProblem("", "not a folder", allowed)])


def read_parquet(path: Path) -> pd.DataFrame:
    """Read a Parquet file quadsim wrote; a truncated or corrupt one gives one clear error.

    Raises
    ------
    ResultsError
        Naming the file, with the reader's reason.
    """
    try:
        return pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises several types (ArrowInvalid, OSError, ...)
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        problem = FieldProblem(
            "",
            f"not a readable Parquet file ({reason})",
            "the file as quadsim wrote it: re-run the scenario or sweep to rewrite it",
        )
        raise ResultsError(str(path), [problem]) from None


def param_columns(summary: pd.DataFrame) -> list[str]:
    """The sweep parameter columns (``param_<name>``) of a summary, sorted."""
    return sorted(c for c in summary.columns if c.startswith(PARAM_PREFIX))


def metric_columns(summary: pd.DataFrame) -> list[str]:
    """Columns of a summary that are metrics (numeric or boolean, not identifiers)."""
    return [
        c
        for c in summary.columns
        if c not in ID_COLUMNS
        and c != "source"
        and not c.startswith(PARAM_PREFIX)
        and (pd.api.types.is_numeric_dtype(summary[c]) or pd.api.types.is_bool_dtype(summary[c]))
    ]


def _case_key(row: Mapping[str, Any], params: Sequence[str]) -> str:
    """``scenario`` or ``scenario[mass=3, seed=1]`` for a sweep point."""
    if not params:
        return str(row["scenario"])
    inner = ", ".join(f"{p[len(PARAM_PREFIX) :]}={_plain(row[p])}" for p in params)
    return f"{row['scenario']}[{inner}]"


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def _index(summary: pd.DataFrame) -> dict[tuple[str, str], pd.Series]:
    """Rows keyed by (case, controller); a key that occurs twice is ambiguous."""
    params = param_columns(summary)
    rows: dict[tuple[str, str], pd.Series] = {}
    duplicates: set[tuple[str, str]] = set()
    for _, row in summary.iterrows():
        key = (_case_key(row, params), str(row["controller"]))
        if key in rows:
            duplicates.add(key)
        rows[key] = row
    if duplicates:
        raise CompareError(
            "results",
            [
                FieldProblem(
                    f"{case}/{ctrl}",
                    "several result rows for one case and controller",
                    "one results folder per scenario (remove stale copies)",
                )
                for case, ctrl in sorted(duplicates)
            ],
        )
    return rows


# --------------------------------------------------------------------------- rules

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
_COMPARE = {
    "<": lambda a, b: a < b,
    "<=": lambda a, b: a <= b,
    ">": lambda a, b: a > b,
    ">=": lambda a, b: a >= b,
    "==": lambda a, b: a == b,
}


@dataclass(frozen=True)
class Ref:
    """``controller.metric``: a metric of one controller in the case being checked."""

    controller: str
    metric: str

    def text(self) -> str:
        return f"{self.controller}.{self.metric}"


# An expression tree (quadsim.foundation.expressions): a float, a Ref, ("neg", e) or (op, left,
# right).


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
        holds = not (math.isnan(left) or math.isnan(right)) and _COMPARE[self.comparison](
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
    if parser.peek() is not None:
        parser.fail(f"unexpected {parser.peek()[1]!r} after the right-hand side")
    parser.check_depth(left, right)
    rule = Rule(text=text.strip(), left=left, comparison=token[1], right=right, scope=scope)
    if not rule.refs:
        parser.fail("names no controller.metric: it would not test any result")
    return rule


# --------------------------------------------------------------------------- baseline


@dataclass(frozen=True)
class Tolerance:
    """Allowed change of a metric: ``|c - b| <= abs + rel * |b|``."""

    abs: float = 1e-9
    rel: float = 0.01

    def allows(self, current: float, base: float) -> bool:
        if math.isnan(base) or math.isnan(current):
            return math.isnan(base) and math.isnan(current)
        if math.isinf(base) or math.isinf(current):
            return current == base
        return abs(current - base) <= self.abs + self.rel * abs(base)


@dataclass
class Baseline:
    """Reference metric values with their tolerances and relation rules.

    Attributes
    ----------
    metrics : list of str
        The metrics checked and recorded.
    tolerances : dict
        ``default`` and per-metric :class:`Tolerance`.
    rules : list of Rule
        Relation rules checked with the baseline.
    values : dict
        ``{case: {controller: {metric: value}}}``; a case is a scenario name, with
        ``[name=value, ...]`` appended for a sweep point.
    """

    metrics: list[str]
    tolerances: dict[str, Tolerance] = field(default_factory=lambda: {"default": Tolerance()})
    rules: list[Rule] = field(default_factory=list)
    values: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)
    path: Path | None = None
    description: str = ""

    def tolerance(self, metric: str) -> Tolerance:
        return self.tolerances.get(metric, self.tolerances.get("default", Tolerance()))

    def to_json(self) -> dict[str, Any]:
        return {
            "format": BASELINE_FORMAT,
            "description": self.description,
            "metrics": list(self.metrics),
            "tolerances": {k: {"abs": t.abs, "rel": t.rel} for k, t in self.tolerances.items()},
            "rules": [r.text for r in self.rules],
            "values": {
                case: {
                    ctrl: {m: _json_value(v) for m, v in metrics.items()}
                    for ctrl, metrics in sorted(ctrls.items())
                }
                for case, ctrls in sorted(self.values.items())
            },
        }


def _json_value(value: Any) -> Any:
    """JSON has no NaN: undefined metrics are written as null."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool) or value is None:
        return value
    value = float(value)
    if math.isnan(value):
        return None
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    # 10 significant digits: exact enough for any tolerance, short enough to review.
    return float(f"{value:.10g}")


def _from_json(value: Any) -> Any:
    if value is None:
        return math.nan
    if value in ("inf", "-inf"):
        return float(value)
    return value


def _read_json(path: Path) -> Any:
    """A baseline file's JSON, or :class:`CompareError` naming the file and what to fix."""
    return load_json_file(path, CompareError)


def load_baseline(path: str | Path) -> Baseline:
    """Read and validate a baseline JSON file (format ``quadsim-baseline/1``).

    Raises
    ------
    CompareError
        Naming every malformed field and what it accepts.
    """
    path = Path(path)
    source = str(path)
    data = _read_json(path)
    problems: list[FieldProblem] = []
    if not isinstance(data, dict):
        raise CompareError(source, [FieldProblem("", "must be a JSON object", BASELINE_FORMAT)])
    allowed_keys = {"format", "description", "metrics", "tolerances", "rules", "values"}
    for key in sorted(set(data) - allowed_keys):
        problems.append(FieldProblem(key, "unknown field", ", ".join(sorted(allowed_keys))))
    if data.get("format") != BASELINE_FORMAT:
        problems.append(FieldProblem("format", f"is {data.get('format')!r}", BASELINE_FORMAT))
    metrics = data.get("metrics", list(DEFAULT_METRICS))
    if not (isinstance(metrics, list) and all(isinstance(m, str) for m in metrics) and metrics):
        problems.append(FieldProblem("metrics", "must be a non-empty list", "metric names"))
        metrics = []
    tolerances: dict[str, Tolerance] = {"default": Tolerance()}
    raw_tol = data.get("tolerances", {})
    if not isinstance(raw_tol, dict):
        problems.append(FieldProblem("tolerances", "must be an object", "{metric: {abs, rel}}"))
        raw_tol = {}
    for name, spec in raw_tol.items():
        where = f"tolerances.{name}"
        if name != "default" and name not in metrics:
            problems.append(FieldProblem(where, "not a listed metric", ", ".join(metrics)))
        if not isinstance(spec, dict) or set(spec) - {"abs", "rel"}:
            problems.append(FieldProblem(where, "must be {abs: ..., rel: ...}", "abs, rel"))
            continue
        values = {}
        for k in ("abs", "rel"):
            v = spec.get(k, getattr(Tolerance(), k))
            if isinstance(v, bool) or not isinstance(v, int | float) or not v >= 0:
                problems.append(FieldProblem(f"{where}.{k}", f"is {v!r}", "a number >= 0"))
                v = 0.0
            values[k] = float(v)
        tolerances[name] = Tolerance(**values)
    rules: list[Rule] = []
    raw_rules = data.get("rules", [])
    if not isinstance(raw_rules, list):
        problems.append(FieldProblem("rules", "must be a list", "rule strings"))
        raw_rules = []
    for i, text in enumerate(raw_rules):
        if not isinstance(text, str):
            problems.append(FieldProblem(f"rules[{i}]", "must be a string", "a rule"))
            continue
        try:
            rules.append(parse_rule(text, source))
        except CompareError as exc:
            problems += [FieldProblem(f"rules[{i}]", p.problem, p.allowed) for p in exc.problems]
    values: dict[str, dict[str, dict[str, Any]]] = {}
    raw_values = data.get("values", {})
    if not isinstance(raw_values, dict):
        problems.append(FieldProblem("values", "must be an object", "{case: {controller: ...}}"))
        raw_values = {}
    for case, ctrls in raw_values.items():
        if not isinstance(ctrls, dict):
            problems.append(FieldProblem(f"values.{case}", "must be an object", "controllers"))
            continue
        values[case] = {}
        for ctrl, entries in ctrls.items():
            where = f"values.{case}.{ctrl}"
            if not isinstance(entries, dict):
                problems.append(FieldProblem(where, "must be an object", "{metric: value}"))
                continue
            for metric, v in entries.items():
                if metric not in metrics:
                    problems.append(
                        FieldProblem(f"{where}.{metric}", "not a listed metric", ", ".join(metrics))
                    )
                elif not (v is None or v in ("inf", "-inf") or isinstance(v, int | float)):
                    problems.append(
                        FieldProblem(f"{where}.{metric}", f"is {v!r}", "a number, bool or null")
                    )
            values[case][ctrl] = {m: _from_json(v) for m, v in entries.items()}
    description = data.get("description", "")
    if not isinstance(description, str):
        problems.append(FieldProblem("description", "must be a string", "free text"))
    if problems:
        raise CompareError(source, problems)
    return Baseline(metrics, tolerances, rules, values, path, description)


def baseline_from_summary(summary: pd.DataFrame, template: Baseline | None = None) -> Baseline:
    """A baseline holding the current values, keeping the template's metrics/tolerances/rules."""
    if template is None:
        available = set(metric_columns(summary))
        template = Baseline(metrics=[m for m in DEFAULT_METRICS if m in available])
    _check_metrics(template.metrics, summary, template.path)
    values: dict[str, dict[str, dict[str, Any]]] = {}
    for (case, ctrl), row in _index(summary).items():
        values.setdefault(case, {})[ctrl] = {m: _plain_metric(row[m]) for m in template.metrics}
    return Baseline(
        template.metrics,
        dict(template.tolerances),
        list(template.rules),
        values,
        description=template.description,
    )


def _plain_metric(value: Any) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    return value if isinstance(value, bool) else float(value)


def update_baseline(summary: pd.DataFrame, path: str | Path) -> Baseline:
    """Rewrite (atomically) the baseline at ``path`` with the values of ``summary``.

    An existing file's metrics, tolerances and rules are kept; a new file gets
    :data:`DEFAULT_METRICS`, the default tolerance and no rules.
    """
    from ..foundation.storage import write_text

    path = Path(path)
    template = load_baseline(path) if path.exists() else None
    baseline = baseline_from_summary(summary, template)
    write_text(json.dumps(baseline.to_json(), indent=2) + "\n", path)
    baseline.path = path
    return baseline


def _check_metrics(metrics: Iterable[str], summary: pd.DataFrame, source: Any) -> None:
    available = metric_columns(summary)
    unknown = [m for m in metrics if m not in available]
    if unknown:
        raise CompareError(
            str(source or "baseline"),
            [
                FieldProblem(f"metric {m!r}", "not in the results", ", ".join(available))
                for m in unknown
            ],
        )


# --------------------------------------------------------------------------- comparison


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
