"""The look shared by every figure: one colour per controller, units in labels, log scales
where data span decades, legends above the axes.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ...foundation.errors import InputError
from ...simulation.metrics import metric_unit
from ..tables import RunData

__all__ = ["PlotError", "SWEEP_METRICS", "controller_color"]


class PlotError(InputError):
    """Figures that cannot be drawn from the given results or options."""

    heading = "cannot plot"


#: Metrics drawn for a sweep unless ``--metrics`` says otherwise.
SWEEP_METRICS = (
    "z_ss_error_abs",
    "z_rmse",
    "z_settling_time",
    "z_overshoot_pct",
    "x_rmse",
    "u1_chattering",
)


#: Okabe & Ito (2008) colour-blind-safe colours of the shipped controllers.
CONTROLLER_COLORS = {
    "fbl": "#0072B2",  # blue
    "fosmc": "#D55E00",  # vermillion
    "robust_fosmc": "#009E73",  # bluish green
    "smc": "#CC79A7",  # reddish purple
    "pid": "#E69F00",  # orange
    "adaptive_fosmc": "#56B4E9",  # sky blue
}


#: Colours for other controller names, picked by a stable hash of the name.
_EXTRA_COLORS = ("#000000", "#F0E442", "#7F3C8D", "#11A579", "#3969AC", "#E73F74", "#80BA5A")


INPUTS = (
    ("u1", r"$u_1$ [N]"),
    ("u_phi", r"$u_\phi$ [N m]"),
    ("u_theta", r"$u_\theta$ [N m]"),
    ("u_psi", r"$u_\psi$ [N m]"),
)


RUN_STYLES = ("-", "--", ":", "-.")


#: The reference: a wide light line under the flown ones (runs differ by line style).
REFERENCE_STYLE = {"color": "0.75", "lw": 3.0, "ls": "-", "zorder": 1}


#: Ratio max/min of the positive data from which an axis or colour scale is logarithmic.
LOG_RATIO = 100.0


def controller_color(name: str) -> str:
    """The colour of controller ``name`` in every figure (stable across runs and processes)."""
    if name in CONTROLLER_COLORS:
        return CONTROLLER_COLORS[name]
    digest = int.from_bytes(hashlib.sha256(name.encode()).digest()[:4], "big")
    return _EXTRA_COLORS[digest % len(_EXTRA_COLORS)]


def spans_decades(values: Any) -> bool:
    """True when the positive finite values span at least :data:`LOG_RATIO`."""
    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v) & (v > 0)]
    return v.size >= 2 and v.max() / v.min() >= LOG_RATIO


def with_unit(label: str, unit: str) -> str:
    return f"{label} [{unit}]" if unit else label


def metric_label(metric: str, log: bool = False) -> str:
    unit = metric_unit(metric)
    text = with_unit(metric, unit if unit != "-" else "-")
    return f"{text}, log scale" if log else text


def legend_above(fig: Figure, handles: list, ncols: int | None = None) -> None:
    """One legend for the figure, above the axes (outside the data)."""
    if handles:
        fig.legend(
            handles=handles,
            loc="outside upper center",
            ncols=ncols or min(len(handles), 6),
            fontsize="small",
            frameon=False,
        )


def controller_handles(controllers: Sequence[str]) -> list[Line2D]:
    return [Line2D([], [], color=controller_color(c), lw=2, label=c) for c in controllers]


def run_handles(runs: Sequence[RunData]) -> list[Line2D]:
    if len(runs) < 2:
        return []
    return [
        Line2D([], [], color="0.2", ls=RUN_STYLES[i % len(RUN_STYLES)], label=run.label)
        for i, run in enumerate(runs)
    ]


#: Units of the common sweep parameters, by short name or last path element.
PARAMETER_UNITS = {
    "beta": "-",
    "mass": "kg",
    "design_mass": "kg",
    "mass_scale": "-",
    "inertia_scale": "-",
    "drag_scale": "-",
    "altitude": "m",
    "lambda": "1/s",
    "eta": "1/s",
    "kp": "1/s^2",
    "kd": "1/s",
    "ki": "1/s^3",
    "magnitude": "N or N m",
    "seed": "-",
}


def param_label(param: str) -> str:
    name = param.removeprefix("param_")
    return with_unit(name, PARAMETER_UNITS.get(name.split(".")[-1], ""))
