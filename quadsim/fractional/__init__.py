"""Fractional calculus: Grünwald–Letnikov weights, offline and online operators.

The GL operator of order :math:`a` with step :math:`h` is
:math:`D^a x(t_n) \\approx h^{-a} \\sum_{j=0}^{n} w_j x_{n-j}` (see :mod:`.weights`).
:func:`grunwald_letnikov` evaluates it on whole signals; the online operators created by
:func:`make_online_operator` evaluate it one sample at a time for a batch of lanes, or (methods
``oustaloup`` and ``refined_oustaloup``) replace it by a band-limited rational filter.
"""

from quadsim.fractional.direct import DirectOperator
from quadsim.fractional.factory import ONLINE_METHODS, make_online_operator
from quadsim.fractional.offline import grunwald_letnikov
from quadsim.fractional.online import OnlineFractionalOperator
from quadsim.fractional.oustaloup import (
    OustaloupOperator,
    RefinedOustaloupOperator,
    oustaloup_error_bound,
    oustaloup_zpk,
    refined_oustaloup_zpk,
)
from quadsim.fractional.partitioned import PartitionedOperator
from quadsim.fractional.soe import SOEOperator, soe_tail_modes
from quadsim.fractional.weights import gl_weights
from quadsim.fractional.window import WindowOperator

__all__ = [
    "ONLINE_METHODS",
    "DirectOperator",
    "OnlineFractionalOperator",
    "OustaloupOperator",
    "PartitionedOperator",
    "RefinedOustaloupOperator",
    "SOEOperator",
    "WindowOperator",
    "gl_weights",
    "grunwald_letnikov",
    "make_online_operator",
    "oustaloup_error_bound",
    "oustaloup_zpk",
    "refined_oustaloup_zpk",
    "soe_tail_modes",
]
