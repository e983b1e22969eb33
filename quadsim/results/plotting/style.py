"""The look shared by every figure: one colour per controller, units in labels, log scales
where data span decades, legends above the axes.

Colours and units come from the declarations, not from tables here: a controller type's
colour is :attr:`quadsim.controllers.Controller.color`, a metric's unit
:func:`quadsim.simulation.metrics.metric_unit`, a swept parameter's unit the one its schema
field declares (:func:`quadsim.schema.targets.target_unit`), plugins included.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ...controllers import controller_types
from ...foundation.errors import InputError
from ...schema.targets import target_unit
from ...simulation.metrics import metric_unit
from ..tables import RunData

__all__ = ["PlotError", "controller_color", "controller_colors"]


class PlotError(InputError):
    """Figures that cannot be drawn from the given results or options."""

    heading = "cannot plot"


#: Colours for controllers whose type declares none, and for a second controller of a type in
#: the same figures, picked by a stable hash of the name (none of them a built-in's colour).
FALLBACK_COLORS = ("#7F3C8D", "#11A579", "#3969AC", "#E73F74", "#80BA5A", "#F0E442", "#999999")


INPUTS = (
    ("u1", r"$u_1$ [N]"),
    ("u_phi", r"$u_\phi$ [N m]"),
    ("u_theta", r"$u_\theta$ [N m]"),
    ("u_psi", r"$u_\psi$ [N m]"),
)


RUN_STYLES = ("-", "--", ":", "-.")


#: The reference: a wide light line under the flown ones (runs differ by line style).
REFERENCE_STYLE: dict[str, Any] = {"color": "0.75", "lw": 3.0, "ls": "-", "zorder": 1}


#: Ratio max/min of the positive data from which an axis or colour scale is logarithmic.
LOG_RATIO = 100.0


def type_color(type_name: str | None) -> str | None:
    """The colour a registered controller type declares (:attr:`Controller.color`), or None."""
    cls = controller_types().get(type_name) if type_name else None
    return getattr(cls, "color", None)


def _fallback(name: str, taken: set[str]) -> str:
    start = int.from_bytes(hashlib.sha256(name.encode()).digest()[:4], "big")
    for k in range(len(FALLBACK_COLORS)):
        color = FALLBACK_COLORS[(start + k) % len(FALLBACK_COLORS)]
        if color not in taken:
            return color
    return FALLBACK_COLORS[start % len(FALLBACK_COLORS)]


def controller_color(name: str, type_name: str | None = None) -> str:
    """The colour of controller ``name`` of type ``type_name`` (by default ``name`` itself).

    The type's declared colour, else one of :data:`FALLBACK_COLORS` by a stable hash of the
    name (the same across runs and processes).
    """
    return type_color(type_name or name) or _fallback(name, set())


def controller_colors(summaries: Iterable[pd.DataFrame]) -> dict[str, str]:
    """One colour per controller of the tables, the same for all figures drawn from them.

    The first controller of each type (in table order) takes the type's declared colour; a type
    without one, or a second controller of a type (``fosmc`` and ``fosmc_b03``), takes a
    fallback colour not yet used. Tables without a ``controller_type`` column treat a
    controller name that is a registered type as that type.
    """
    colors: dict[str, str] = {}
    for summary in summaries:
        if "controller" not in summary:
            continue
        names = summary["controller"].astype(str)
        kinds = summary["controller_type"].astype(str) if "controller_type" in summary else names
        for name, kind in dict.fromkeys(zip(names, kinds, strict=True)):
            if name in colors:
                continue
            color = type_color(kind)
            if color is None or color in colors.values():
                color = _fallback(name, set(colors.values()))
            colors[name] = color
    return colors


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


def controller_handles(colors: Mapping[str, str], controllers: Sequence[str]) -> list[Line2D]:
    """Legend entries of ``controllers`` in their colours."""
    return [Line2D([], [], color=colors[c], lw=2, label=c) for c in controllers]


def run_handles(runs: Sequence[RunData]) -> list[Line2D]:
    if len(runs) < 2:
        return []
    return [
        Line2D([], [], color="0.2", ls=RUN_STYLES[i % len(RUN_STYLES)], label=run.label)
        for i, run in enumerate(runs)
    ]


def run_scenario(run: RunData) -> Any:
    """The validated scenario of a results folder (a sweep's base scenario), or None.

    None when the folder has none or it does not validate here (e.g. a plugin controller that
    is not installed): its parameters are then labelled without units.
    """
    data = run.scenario or run.manifest.get("base_scenario")
    if not data:
        return None
    from ...schema import Scenario

    try:
        return Scenario.model_validate(data)
    except (ValueError, TypeError):
        return None


def param_label(param: str, scenario: Any = None) -> str:
    """Axis label of a sweep parameter column, with the unit its schema field declares."""
    name = param.removeprefix("param_")
    unit = target_unit(name, scenario) if scenario is not None else None
    return with_unit(name, unit or "")
