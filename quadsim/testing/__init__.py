"""Tests for a controller's author: completeness, the law against a reference, a hover check.

Public and installed with quadsim, so that a plugin's test suite needs quadsim and nothing of
its checkout (``docs/controllers.md``, rule 8, and ``examples/plugins/quadsim-stsmc/tests``)::

    from quadsim.testing import check_controller, compare_law, hover_check

    def test_complete():
        check_controller("stsmc")            # what quadsim checks of its own built-ins

    def test_law_equals_reference():
        compare_law("stsmc", SuperTwistingReference)   # 1e-12 on random samples

    def test_hover():
        hover_check({"type": "stsmc"})       # holds the step; thrust = m g at rest

:mod:`.completeness`
    The checks of every registered type (preset or defaults, schema, sweep names, the
    declaration run on a batch, the memory estimate, a loop that compiles and runs).
:mod:`.law`
    :func:`compare_law`: the compiled law, alone, against the author's numpy reference on
    random samples, to round-off; :class:`LawInputs` is what the reference receives.
:mod:`.hover`
    :func:`hover_check`: the closed loop on the nominal vehicle, with physical verdicts.

Debugging a law in Python: :func:`law_arguments` makes one lane's arguments (arrays of the
declared sizes that name themselves when indexed outside) and :func:`law_python_form` the law
as plain Python (``print`` and breakpoints work), see ``docs/controllers.md``.

Importing this module imports quadsim's simulation (and numba when a check compiles); it is
for tests and notebooks, not for code that runs in quadsim's commands.
"""

from __future__ import annotations

from ..controllers.dry_run import ArgumentArray, law_python_form, random_signals
from .arguments import law_arguments
from .completeness import (
    check_controller,
    check_scenario,
    declaration_consistency_problems,
    default_entry,
    memory_problems,
    preset_problems,
    run_problems,
    schema_problems,
    sweep_problems,
)
from .hover import HoverResult, hover_check
from .law import (
    LawComparison,
    LawInputs,
    Reference,
    compare_law,
    fractional_reference,
    lanes_design,
    make_spec,
)

__all__ = [
    "ArgumentArray",
    "HoverResult",
    "LawComparison",
    "LawInputs",
    "Reference",
    "check_controller",
    "check_scenario",
    "compare_law",
    "declaration_consistency_problems",
    "default_entry",
    "fractional_reference",
    "hover_check",
    "law_arguments",
    "lanes_design",
    "law_python_form",
    "make_spec",
    "memory_problems",
    "preset_problems",
    "random_signals",
    "run_problems",
    "schema_problems",
    "sweep_problems",
]
