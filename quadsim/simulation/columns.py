"""The columns of a summary table: which identify a row, which are metrics, which to show.

The headline metrics are what ``quadsim run`` prints side by side and the report tabulates;
the sweep metrics are what ``quadsim sweep`` prints and ``quadsim plot`` draws for a sweep.
Imported by the command line at start-up, so nothing heavy at import (pandas is imported by
the functions that take a table).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "HEADLINE_METRICS",
    "ID_COLUMNS",
    "OPTIONAL_METRICS",
    "PARAM_PREFIX",
    "REPORT_METRICS",
    "SWEEP_METRICS",
    "metric_columns",
    "param_columns",
]

#: Metrics shown side by side after a run (all are in summary.parquet).
HEADLINE_METRICS = (
    "z_ss_error_abs",
    "z_ss_error_pct",
    "x_ss_error_abs",
    "y_ss_error_abs",
    "x_rmse",
    "y_rmse",
    "z_rmse",
    "x_overshoot_pct",
    "y_overshoot_pct",
    "z_overshoot_pct",
    "z_settling_time",
    "u1_effort",
    "u1_chattering",
    "u_phi_chattering",
    "u_theta_chattering",
    "u_psi_chattering",
    "max_tilt_deg",
    "rotor_saturation_fraction",
    "diverged",
)

#: Shown only when some run has them (e.g. the rotor model is on).
OPTIONAL_METRICS = ("rotor_saturation_fraction",)

#: The report's tables: the headline with the x settling time too, without the divergence
#: flag.
REPORT_METRICS = tuple(
    m
    for metric in HEADLINE_METRICS
    if metric != "diverged"
    for m in (("x_settling_time", metric) if metric == "z_settling_time" else (metric,))
)


#: Metrics of a sweep: the tables ``quadsim sweep`` prints at the end and the figures
#: ``quadsim plot`` draws unless ``--metrics`` says otherwise (all are in summary.parquet).
SWEEP_METRICS = (
    "z_ss_error_abs",
    "z_rmse",
    "z_settling_time",
    "z_overshoot_pct",
    "x_rmse",
    "u1_chattering",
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


def param_columns(summary: pd.DataFrame) -> list[str]:
    """The sweep parameter columns (``param_<name>``) of a summary, sorted."""
    return sorted(c for c in summary.columns if c.startswith(PARAM_PREFIX))


def metric_columns(summary: pd.DataFrame) -> list[str]:
    """Columns of a summary that are metrics (numeric or boolean, not identifiers)."""
    import pandas as pd

    return [
        c
        for c in summary.columns
        if c not in ID_COLUMNS
        and c != "source"
        and not c.startswith(PARAM_PREFIX)
        and (pd.api.types.is_numeric_dtype(summary[c]) or pd.api.types.is_bool_dtype(summary[c]))
    ]
