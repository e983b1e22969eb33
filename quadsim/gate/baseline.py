r"""The baseline: reference metric values per case and controller, with tolerances and rules.

A current value :math:`c` matches its baseline value :math:`b` when

.. math:: |c - b| \le \mathrm{abs} + \mathrm{rel}\,|b|,

the :func:`numpy.isclose` criterion, with per-metric tolerances (``abs`` in the metric's unit,
``rel`` dimensionless). NaN matches NaN only (a metric that is undefined, e.g. the overshoot of
a hover, must stay undefined); booleans (``diverged``) must be equal.

The file (JSON, format :data:`BASELINE_FORMAT`, reviewable in a diff) holds the metric list,
tolerances, rules and values; :func:`update_baseline` rewrites only its values (atomically).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..foundation.errors import FieldProblem
from ..foundation.files import load_json_file
from ..simulation.columns import metric_columns
from .cases import CompareError, _index
from .rules import Rule, parse_rule

__all__ = [
    "BASELINE_FORMAT",
    "Baseline",
    "DEFAULT_METRICS",
    "Tolerance",
    "baseline_from_summary",
    "check_baseline_output",
    "load_baseline",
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
        bounds: dict[str, float] = {}
        for k in ("abs", "rel"):
            v = spec.get(k, getattr(Tolerance(), k))
            if isinstance(v, bool) or not isinstance(v, int | float) or not v >= 0:
                problems.append(FieldProblem(f"{where}.{k}", f"is {v!r}", "a number >= 0"))
                v = 0.0
            bounds[k] = float(v)
        tolerances[name] = Tolerance(**bounds)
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


def check_baseline_output(path: str | Path) -> Path:
    """Check, before any work, that the baseline file ``path`` may be written.

    It must be a file name in a folder quadsim may write in; an existing file must be a
    baseline (it is read, and its metrics, tolerances and rules are kept), so
    ``--update-baseline`` never overwrites a file that is not one.

    Raises
    ------
    StorageError
        For a path that cannot be written (a folder, under a file, read-only, too long).
    CompareError
        For an existing file that is not a valid baseline.
    """
    from ..foundation.storage import check_output_files

    path = Path(path)
    check_output_files(path.parent, [path.name], "--baseline", replace=True)
    if path.exists():
        load_baseline(path)
    return path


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
