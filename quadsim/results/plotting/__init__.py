r"""Figures of results folders, drawn from their Parquet tables for publication.

Every figure is built with matplotlib's object-oriented API on a :class:`~matplotlib.figure.Figure`
(no pyplot, no global state, rendered by the Agg canvas), so it works headless and in threads.
This package imports matplotlib at import time; the rest of quadsim imports it only when a
figure is asked for, so quadsim runs without matplotlib installed. Modules: :mod:`.style`
(colours, labels, legends), :mod:`.runs` and :mod:`.sweeps` (the figures), :mod:`.figures`
(which figures a set of folders gets, and writing them).

Conventions of every figure
---------------------------
* **One colour per controller, in every figure**: :func:`controller_colors` gives each
  controller its type's declared colour (:attr:`quadsim.controllers.Controller.color`, the
  Okabe-Ito colour-blind-safe palette for the built-ins), and a controller whose type declares
  none, or a second controller of a type, a fallback colour by a stable hash of its name.
  Several runs in one figure differ by line style.
* **Controllers share their axes**: they are overlaid, never split into panels of their own
  (the one exception is a heat map, one panel per controller with one shared colour scale).
* **Units from the declarations**: a metric's from :func:`quadsim.simulation.metrics.metric_unit`,
  a swept parameter's from the schema field it addresses
  (:func:`quadsim.schema.targets.target_unit`, plugins' fields included); a parameter whose
  field declares no unit (e.g. ``seed``) is labelled by its name. A logarithmic axis or colour
  scale is used when the data span two decades or more, and it is said in the label.
* **Legends sit outside the data** (above the axes).
* **File names carry the study name**: ``<study>_<figure>``; the study of a sweep is its own
  name (``manifest.json``), of runs their scenario names (joined by ``_vs_``) unless given.
* Every drawn artist carries a ``gid`` naming its data, and the tests compare the drawn values
  with the tables.

Figures of runs (``timeseries.parquet``)
----------------------------------------
``position_x|y|z``
    Position and its reference over time, every controller overlaid (paper Figs. 2-9).
``tracking_error``
    :math:`|e_x|, |e_y|, |e_z|` [m] over time, one panel per axis, log scale where the
    controllers' errors differ by decades (e.g. 1e-5 m against 0.1 m).
``inputs``
    :math:`u_1` [N], :math:`u_\phi, u_\theta, u_\psi` [N m]. The light band of each
    controller's colour, behind every line, is the input's range over each decimation window
    (``<input>_min``/``_max``), so sample-rate chattering shows as a band; the line is the
    band's centre, the level the switching chatters about (a kept sample alone would alias the
    switching onto one edge of the band).
``path_3d``, ``path_top``
    The flown paths and the reference path.

Figures of sweeps (``summary``, ``statistics`` and ``paired.parquet``)
----------------------------------------------------------------------
``<metric>_vs_<param>``
    One non-random parameter: the mean over a point's repeats with its 95 % t interval as a
    band (from ``statistics.parquet``), or the value itself when there is one run per point.
``map_<metric>``
    Two non-random parameters (e.g. beta x mass): heat maps, one panel per controller, with one
    colour scale shared by all panels and stated on the colour bar.
``distribution_<metric>``
    Monte Carlo (repeats, no non-random parameter): a box plot per controller over the draws
    (box: quartiles, whiskers: 5-95 % percentiles, white dot: mean) on a violin of the same
    colour; the sample size and diverged runs are in the title.
``<metric>_vs_<drawn>``
    Monte Carlo: each draw's value against the drawn parameter (e.g. the plant mass).
``paired``
    Paired differences A - B (``paired.parquet``) as intervals: the mean difference and its
    95 % t interval per pair, one panel per metric, a zero line for reference.

``quadsim plot --metrics a,b`` chooses the metrics (default :data:`SWEEP_METRICS`; ``all``:
every metric with data).
"""

from ...simulation.columns import SWEEP_METRICS
from ..tables import RunData, load_run
from .figures import figure_plan, make_figures, plot_results, save_figures, study_name
from .runs import errors_figure, inputs_figure, path_figure, position_figure
from .style import PlotError, controller_color, controller_colors
from .sweeps import (
    distribution_figure,
    map_figure,
    paired_figure,
    scatter_figure,
    sweep_figure,
    trend_figure,
)

__all__ = [
    "SWEEP_METRICS",
    "PlotError",
    "RunData",
    "controller_color",
    "controller_colors",
    "distribution_figure",
    "errors_figure",
    "figure_plan",
    "inputs_figure",
    "load_run",
    "make_figures",
    "map_figure",
    "paired_figure",
    "path_figure",
    "plot_results",
    "position_figure",
    "save_figures",
    "scatter_figure",
    "study_name",
    "sweep_figure",
    "trend_figure",
]
