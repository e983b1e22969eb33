"""The headline metrics: what ``quadsim run`` prints side by side and the report tabulates.

Plain constants, imported by the command line at start-up (so nothing heavy here).
"""

from __future__ import annotations

__all__ = ["HEADLINE_METRICS", "OPTIONAL_METRICS", "REPORT_METRICS"]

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
