"""What a results folder must hold: the columns of each table, and its manifest.

The readers (:mod:`quadsim.results.tables`, and through them ``compare``, ``plot`` and
``report``) check every table against its :class:`TableLayout` when they read it, so a valid
Parquet file with the wrong columns, or with text where a metric should be, is one
:class:`~quadsim.results.tables.ResultsError` naming the file and the columns, never a
``KeyError`` in a figure or a gate that passes on nothing.

The layouts follow the writers: the identity columns are those of
:data:`quadsim.simulation.columns.ID_COLUMNS`; a metric is any column that
:func:`quadsim.simulation.metrics.metric_unit` gives a unit (the writers' naming,
``<signal>_<metric>``); the time series' signals are the model's
:data:`~quadsim.plant.model.STATE_NAMES` and :data:`~quadsim.plant.model.INPUT_NAMES`; the
statistics are those :func:`quadsim.experiments.statistics.describe` and ``paired`` write.
The tests check each layout against tables the writers wrote.

Required are the columns some reader relies on; a declared optional column is checked for
its kind where present; other columns (a sweep's ``param_*``, a plug-in's diagnostics) are
left alone.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import pandas as pd
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ..foundation.errors import FieldProblem
from ..plant.model import INPUT_NAMES, STATE_NAMES
from ..simulation.columns import ID_COLUMNS
from ..simulation.metrics import metric_unit

__all__ = [
    "PAIRED",
    "RUN_SUMMARY",
    "STATISTICS",
    "SWEEP_SUMMARY",
    "TIMESERIES",
    "TableLayout",
    "manifest_problems",
]

#: What a column holds: ``text`` (strings), ``integer``, ``number`` (integer or float, not
#: bool) or ``flag`` (bool).
Kind = Literal["text", "integer", "number", "flag"]

_KIND_TEXT = {
    "text": "text",
    "integer": "integers",
    "number": "numbers",
    "flag": "true/false values",
}


def holds(column: pd.Series, kind: Kind) -> bool:
    """Whether ``column`` holds values of ``kind``; a column without values holds any kind."""
    if column.isna().all():
        return True  # e.g. the empty paired table of a one-controller sweep
    types = pd.api.types
    if kind == "text":
        return types.is_string_dtype(column)
    if kind == "flag":
        return types.is_bool_dtype(column)
    if kind == "integer":
        return types.is_integer_dtype(column) and not types.is_bool_dtype(column)
    return types.is_numeric_dtype(column) and not types.is_bool_dtype(column)


def _kind_of(column: pd.Series) -> str:
    types = pd.api.types
    if types.is_bool_dtype(column):
        return "true/false values"
    if types.is_numeric_dtype(column):
        return "numbers"
    if types.is_string_dtype(column):
        return "text"
    return f"values of type {column.dtype}"


@dataclass(frozen=True)
class TableLayout:
    """The columns a result table must (``required``) and may (``optional``) hold.

    Attributes
    ----------
    file : str
        The file name in a results folder, e.g. ``summary.parquet``.
    what : str
        What writes it, for the message (``"quadsim run or quadsim sweep"``).
    required, optional : mapping of str to Kind
    metrics : bool
        Whether every metric column (:func:`metric_unit`) must hold numbers (or flags).
    rows : bool
        Whether the table must have a row.
    """

    file: str
    what: str
    required: Mapping[str, Kind]
    optional: Mapping[str, Kind] = field(default_factory=dict)
    metrics: bool = False
    rows: bool = True

    def problems(self, frame: pd.DataFrame) -> list[FieldProblem]:
        """Every way ``frame`` differs from the layout (empty: it fits)."""
        allowed = f"the {self.file} that {self.what} writes"
        missing = [c for c in self.required if c not in frame.columns]
        problems = []
        if missing:
            problems.append(
                FieldProblem(
                    "columns",
                    f"missing {', '.join(missing)}",
                    f"{allowed}, with the columns {', '.join(self.required)}",
                )
            )
        if len(set(frame.columns)) != len(frame.columns):
            twice = sorted({c for c in frame.columns if list(frame.columns).count(c) > 1})
            problems.append(FieldProblem("columns", f"{', '.join(twice)} given twice", allowed))
            return problems
        for name in frame.columns:
            kind = self.required.get(name) or self.optional.get(name)
            if kind is None and self.metrics and metric_unit(str(name)):
                kind = "flag" if name == "diverged" else "number"
            if kind is not None and not holds(frame[name], kind):
                problems.append(
                    FieldProblem(
                        str(name),
                        f"holds {_kind_of(frame[name])}, not {_KIND_TEXT[kind]}",
                        allowed,
                    )
                )
        if self.rows and not missing and len(frame) == 0:
            problems.append(FieldProblem("rows", "the table is empty", allowed))
        return problems


#: Identity columns of every summary (:data:`ID_COLUMNS`), by what they hold.
_ID_KINDS: dict[str, Kind] = {
    "run_id": "text",
    "scenario": "text",
    "run_index": "integer",
    "controller": "text",
    "controller_type": "text",
    "design_mass": "number",
    "plant_mass": "number",
    "status": "text",
}
assert set(_ID_KINDS) == set(ID_COLUMNS), "every identity column has its kind"

#: Read by every reader: the case (scenario), the lane (run, controller), and divergence
#: (without which a diverged run's metrics would count as a controller's).
_SUMMARY_REQUIRED = ("run_id", "scenario", "controller", "diverged")

RUN_SUMMARY = TableLayout(
    "summary.parquet",
    "quadsim run or quadsim sweep",
    {c: _ID_KINDS.get(c, "flag") for c in _SUMMARY_REQUIRED},
    {**_ID_KINDS, "point": "integer", "chunk": "integer"},
    metrics=True,
)

#: A sweep's summary also numbers its points and says each row's status (report, figures).
SWEEP_SUMMARY = TableLayout(
    "summary.parquet",
    "quadsim sweep",
    {**RUN_SUMMARY.required, "point": "integer", "status": "text"},
    RUN_SUMMARY.optional,
    metrics=True,
)

#: The signals a run's time series may hold (each a float per sample).
_SIGNALS: dict[str, Kind] = {
    name: "number"
    for name in (
        *STATE_NAMES,
        *(f"{s}_meas" for s in STATE_NAMES),
        *(f"{s}_ref" for s in ("x", "y", "z", "phi", "theta", "psi")),
        *(f"e_{s}" for s in ("x", "y", "z", "phi", "theta", "psi")),
        *INPUT_NAMES,
        *(f"{u}_{end}" for u in INPUT_NAMES for end in ("min", "max")),
        "wind_x",
        "wind_y",
        "wind_z",
    )
}

TIMESERIES = TableLayout(
    "timeseries.parquet",
    "quadsim run (output.timeseries: true)",
    {"run_id": "text", "controller": "text", "t": "number"},
    {"step": "integer", **_SIGNALS},
)

#: Per group and controller, the distribution of each metric (``describe``).
STATISTICS = TableLayout(
    "statistics.parquet",
    "quadsim sweep",
    {
        "controller": "text",
        "metric": "text",
        **dict.fromkeys(("n_runs", "n_diverged", "n_missing", "n"), "integer"),
        **dict.fromkeys(("mean", "std", "p5", "p50", "p95", "ci_low", "ci_high"), "number"),
    },
    {"unit": "text", "sem": "number", "ci_method": "text"},
    rows=False,
)

#: Per group and pair of controllers, the paired differences (``paired``); empty for a
#: sweep of one controller.
PAIRED = TableLayout(
    "paired.parquet",
    "quadsim sweep",
    {
        **dict.fromkeys(("pair", "a", "b", "metric"), "text"),
        **dict.fromkeys(("n_pairs", "n_diverged_a", "n_diverged_b", "n_missing", "n"), "integer"),
        **dict.fromkeys(
            ("mean_a", "mean_b", "mean_diff", "ci_low", "ci_high", "p_ttest", "p_wilcoxon"),
            "number",
        ),
        "fraction_a_lower": "number",
    },
    {
        "unit": "text",
        "std_diff": "number",
        "sem_diff": "number",
        "median_diff": "number",
        "ci_method": "text",
    },
    rows=False,
)


# -- manifest.json -------------------------------------------------------------------------


class _Open(BaseModel):
    model_config = ConfigDict(extra="allow")


class _Override(_Open):
    set: str


class _Statistics(_Open):
    by: list[str] = []
    interval: str = ""
    paired_tests: list[str] = []


class _Common(_Open):
    backend: str = "not recorded"
    wall_time_s: float | None = None
    provenance: dict[str, Any] = {}


class RunManifest(_Common):
    """The fields of a run's ``manifest.json`` that the readers use."""

    kind: Literal["run"]
    scenario_name: str = ""
    n_steps: int | None = None
    lanes: int | None = None
    overrides: list[_Override] = []


class SweepManifest(_Common):
    """The fields of a sweep's ``manifest.json`` that the readers use."""

    kind: Literal["sweep"]
    name: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.\-]*$")
    base_scenario: dict[str, Any] = {}
    n_points: int | None = None
    n_lanes: int | None = None
    n_steps: list[int] = []
    chunks: list[Any] = []
    chunk_time_s: float | None = None
    statistics: _Statistics = _Statistics()


#: The manifests a results folder may hold, by their ``kind``.
MANIFESTS: dict[str, type[BaseModel]] = {"run": RunManifest, "sweep": SweepManifest}


def manifest_problems(data: Any) -> list[FieldProblem]:
    """Every way the parsed ``manifest.json`` ``data`` is not a run's or a sweep's manifest."""
    from ..schema.loading import problems_from_validation

    allowed = "the manifest.json that quadsim run or quadsim sweep writes"
    if not isinstance(data, dict):
        return [FieldProblem("", f"is a JSON {type(data).__name__}, not an object", allowed)]
    model = MANIFESTS.get(data.get("kind"))  # type: ignore[arg-type]
    if model is None:
        kind = data.get("kind")
        problem = "no kind" if kind is None else f"kind {kind!r}"
        return [
            FieldProblem("kind", f"{problem}: not the manifest of a run or sweep folder", allowed)
        ]
    try:
        model.model_validate(data)
    except ValidationError as exc:
        return problems_from_validation(exc, model)
    return []
