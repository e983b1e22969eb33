"""What a figure file may be: its format and its resolution.

Read by the command line before matplotlib is imported (this module imports neither), and
checked again by :func:`quadsim.results.plotting.figures.save_figures`.
"""

from __future__ import annotations

from collections.abc import Sequence

from ..foundation.errors import FieldProblem
from ..foundation.ranges import Choices, Range

__all__ = ["DPI", "FORMATS", "figure_problems", "parse_formats"]

#: File formats of the figures (matplotlib's writers of these three are always present).
FORMATS = Choices(("png", "svg", "pdf"))

#: Resolution of raster figures [dots per inch]. Below 50 the labels (8-10 pt) are a few
#: pixels tall; 1200 is the line-art resolution journals ask for (a 6.4 x 4.8 in figure is then
#: 7680 x 5760 pixels, 177 MB of RGBA while it is drawn).
DPI = Range(int, 50, 1200)


def parse_formats(text: str) -> list[str]:
    """``"png,svg"`` -> ``["png", "svg"]``: comma-separated :data:`FORMATS`, each once.

    Raises
    ------
    ValueError
        For an empty list or item, or a format that is not one of :data:`FORMATS`.
    """
    items = [item.strip() for item in text.split(",")]
    if not any(items) or not all(items):
        raise ValueError(f"{text!r} is not a comma-separated list of {FORMATS.describe()}")
    for item in items:
        FORMATS.parse(item)
    return list(dict.fromkeys(items))


def figure_problems(formats: Sequence[str], dpi: int) -> list[FieldProblem]:
    """What is wrong with ``formats`` and ``dpi`` (empty if nothing)."""
    found = [FORMATS.field_problem("--format", f) for f in formats]
    if not formats:
        found.append(FieldProblem("--format", "no format given", FORMATS.describe()))
    found.append(DPI.field_problem("--dpi", dpi))
    return [p for p in found if p is not None]
