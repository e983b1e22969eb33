"""The first-use check of a law: every way a law can index outside its arguments is refused
before the compiled loop runs, with the array, the index, the declared size and the line.

Each broken law below would, compiled, write into another lane's rows or outside any array
(the loop does not check indices); the check runs its Python form instead, in milliseconds.
"""

from __future__ import annotations

import inspect
from typing import Literal

import numpy as np
import pytest
from pydantic import Field

from quadsim.controllers import (
    Controller,
    ControllerSpecBase,
    ParamLayout,
    controller_types,
    dry_run,
)
from quadsim.controllers.base import COS_TILT, E_DOT, GRAVITY, MASS, E, label_field
from quadsim.controllers.checks import CHECK_DESIGN, behaviour_problems
from quadsim.foundation.errors import ControllerError
from quadsim.fractional.compiled import step4
from quadsim.jit import jit
from quadsim.simulation.batch import simulate
from quadsim.testing import check_scenario, default_entry, make_spec

DT = 0.001


class ToySpec(ControllerSpecBase):
    type: Literal["toy_checked"] = Field(description="controller type")
    name: str = label_field("toy_checked")


LAYOUT = ParamLayout(kp=4)
KP = LAYOUT.kp


def _toy(law, state_size: int = 1, diagnostics: tuple = (), n_fractional: int = 0) -> type:
    return type(
        "Toy",
        (Controller,),
        {
            "type": "toy_checked",
            "spec": ToySpec,
            "law": law,
            "state_size": state_size,
            "diagnostics": diagnostics,
            "n_fractional": n_fractional,
            "params": classmethod(lambda cls, specs, design, dt: np.full((len(specs), 4), 4.0)),
            "fractional_orders": classmethod(
                lambda cls, params: tuple(
                    np.full((len(params), 4), 0.5) for _ in range(n_fractional)
                )
            ),
        },
    )


def _check(cls: type, lanes: int = 3) -> None:
    design = CHECK_DESIGN.take(np.zeros(lanes, dtype=int))
    dry_run.check_law(cls, cls.params([None] * lanes, design, DT), design, DT)


def _line(law, text: str) -> int:
    lines, first = inspect.getsourcelines(law.py_func)
    return first + next(i for i, line in enumerate(lines) if text in line)


@jit
def _hover_thrust(params, state, signals, ops, lane, k, u, diag, work):
    u[0] = signals[MASS] * (signals[GRAVITY] + params[KP] * signals[E]) / signals[COS_TILT]
    u[1] = 0.0
    u[2] = 0.0
    u[3] = 0.0


@jit
def _state_of_four(params, state, signals, ops, lane, k, u, diag, work):
    _hover_thrust(params, state, signals, ops, lane, k, u, diag, work)
    for i in range(4):
        state[i] = signals[E_DOT + i]


def test_a_state_larger_than_declared_is_refused_with_array_index_size_and_line():
    with pytest.raises(ControllerError) as caught:
        _check(_toy(_state_of_four, state_size=2))
    line = _line(_state_of_four, "state[i] = ")
    assert str(caught.value) == (
        f"controller type 'toy_checked': law at {__file__}:{line}: writes state[2], outside "
        "state, which has 2 floats (state_size = 2)"
    )
    _check(_toy(_state_of_four, state_size=4))  # the declared size that fits passes


def test_a_law_writing_state_with_state_size_zero_is_refused():
    with pytest.raises(ControllerError, match=r"writes state\[0\], outside state, which has 0"):
        _check(_toy(_state_of_four, state_size=0))


@jit
def _fifth_input(params, state, signals, ops, lane, k, u, diag, work):
    _hover_thrust(params, state, signals, ops, lane, k, u, diag, work)
    u[4] = 0.0


@jit
def _diag_offset(params, state, signals, ops, lane, k, u, diag, work):
    _hover_thrust(params, state, signals, ops, lane, k, u, diag, work)
    for c in range(4):
        diag[1 + c] = signals[E + c]


@jit
def _negative_index(params, state, signals, ops, lane, k, u, diag, work):
    _hover_thrust(params, state, signals, ops, lane, k, u, diag, work)
    state[-2] = 1.0


@jit
def _params_beyond_row(params, state, signals, ops, lane, k, u, diag, work):
    _hover_thrust(params, state, signals, ops, lane, k, u, diag, work)
    u[1] = params[KP + 4] * signals[E + 1]


@jit
def _work_beyond(params, state, signals, ops, lane, k, u, diag, work):
    _hover_thrust(params, state, signals, ops, lane, k, u, diag, work)
    work[40] = 1.0


@jit
def _view_beyond(params, state, signals, ops, lane, k, u, diag, work):
    _hover_thrust(params, state, signals, ops, lane, k, u, diag, work)
    scratch = work[0:4]
    scratch[5] = 1.0


@jit
def _negative_only_in_a_branch(params, state, signals, ops, lane, k, u, diag, work):
    _hover_thrust(params, state, signals, ops, lane, k, u, diag, work)
    if signals[E] < 0.0:  # half the random samples take it
        state[-3] = 0.0


@pytest.mark.parametrize(
    ("law", "sizes", "message"),
    [
        (_fifth_input, {}, r"writes u\[4\], outside u, which has 4 floats \(4: the thrust"),
        (_diag_offset, {"diagnostics": ("a", "b", "c", "d")},
         r"writes diag\[4\], outside diag, which has 4 floats \(its 4 diagnostics\)"),
        (_negative_index, {}, r"writes state\[-2\], outside state, which has 1 float "),
        (_params_beyond_row, {},
         r"reads params\[4\], outside params, which has 4 floats \(the 4 floats of a params"),
        (_work_beyond, {}, r"writes work\[40\], outside work, which has 32 floats \(N_WORK"),
        (_view_beyond, {}, r"writes work\[0:4\]\[5\], outside work\[0:4\], which has 4 floats"),
        (_negative_only_in_a_branch, {}, r"writes state\[-3\]"),
    ],
)  # fmt: skip
def test_every_index_outside_an_argument_is_refused(law, sizes, message):
    with pytest.raises(ControllerError, match=message):
        _check(_toy(law, **sizes))


@jit
def _no_yaw_torque(params, state, signals, ops, lane, k, u, diag, work):
    u[0] = signals[MASS] * signals[GRAVITY] / signals[COS_TILT]
    u[1] = 0.0
    u[2] = 0.0
    diag[0] = 1.0


def test_outputs_left_unwritten_are_refused():
    # The loop's scratch keeps the previous sample's u and diag: a law that skips one reuses it.
    with pytest.raises(ControllerError, match=r"leaves u\[3\] unwritten"):
        _check(_toy(_no_yaw_torque, diagnostics=("one",)))
    with pytest.raises(ControllerError, match=r"leaves diag\[1\] \(two\) unwritten"):
        _check(_toy(_hover_thrust_and_one_diag, diagnostics=("one", "two")))


@jit
def _hover_thrust_and_one_diag(params, state, signals, ops, lane, k, u, diag, work):
    _hover_thrust(params, state, signals, ops, lane, k, u, diag, work)
    diag[0] = 1.0


@jit
def _steps_twice(params, state, signals, ops, lane, k, u, diag, work):
    _hover_thrust(params, state, signals, ops, lane, k, u, diag, work)
    step4(ops[0], lane, k, work[0:4], work[4:8])
    step4(ops[0], lane, k, work[0:4], work[4:8])


@jit
def _steps_in_a_branch(params, state, signals, ops, lane, k, u, diag, work):
    _hover_thrust(params, state, signals, ops, lane, k, u, diag, work)
    if signals[E] > 0.0:
        step4(ops[0], lane, k, work[0:4], work[4:8])


@jit
def _steps_lane_zero(params, state, signals, ops, lane, k, u, diag, work):
    _hover_thrust(params, state, signals, ops, lane, k, u, diag, work)
    step4(ops[0], 0, k, work[0:4], work[4:8])


@jit
def _steps_short_out(params, state, signals, ops, lane, k, u, diag, work):
    _hover_thrust(params, state, signals, ops, lane, k, u, diag, work)
    step4(ops[0], lane, k, work[0:4], work[4:6])


@jit
def _steps_a_second_operator(params, state, signals, ops, lane, k, u, diag, work):
    _hover_thrust(params, state, signals, ops, lane, k, u, diag, work)
    step4(ops[0], lane, k, work[0:4], work[4:8])
    step4(ops[1], lane, k, work[0:4], work[4:8])


@pytest.mark.parametrize(
    ("law", "message"),
    [
        (_steps_twice, r"steps ops\[0\] 2 times in one sample"),
        (_steps_in_a_branch, r"steps ops\[0\] 0 times in one sample"),
        (_steps_lane_zero, r"calls step4\(ops\[0\], lane=0, k=\d+\) for lane 1 at sample"),
        (_steps_short_out, r"passes step4 an out of 2 floats"),
        (_steps_a_second_operator, r"uses ops\[1\], outside ops, which has 1 float "
                                   r"\(n_fractional = 1\)"),
    ],
)  # fmt: skip
def test_fractional_operators_are_stepped_once_per_sample_with_the_lane_s_own_rows(law, message):
    with pytest.raises(ControllerError, match=message):
        _check(_toy(law, n_fractional=1))


def test_a_state_of_another_shape_than_declared_is_refused():
    toy = _toy(_hover_thrust, state_size=2)
    toy.init = classmethod(lambda cls, params: np.zeros((len(params), 3)))
    with pytest.raises(ControllerError, match=r"init: returns state of shape \(3, 3\), but "
                                              r"state_size = 2 makes \(3, 2\)"):  # fmt: skip
        _check(toy)


@pytest.mark.parametrize("type_name", sorted(controller_types()))
def test_every_registered_law_passes(type_name):
    # The built-ins (and installed plugins) meet the contract on their default entries.
    cls = controller_types()[type_name]
    spec = check_scenario([default_entry(type_name)]).controllers[0]
    design = CHECK_DESIGN.take(np.zeros(4, dtype=int))
    dry_run.check_law(cls, cls.params([spec] * 4, design, DT), design, DT, samples=64)
    assert behaviour_problems(cls, make_spec(cls)) == []


def test_simulate_refuses_a_broken_law_before_compiling(monkeypatch, scratch_registry):
    from quadsim.controllers import registry

    registry.register(_toy(_state_of_four, state_size=2))
    compiled = []
    monkeypatch.setattr("quadsim.simulation.loop.compiled_loop", compiled.append)
    with pytest.raises(ControllerError, match=r"writes state\[2\]"):
        simulate(check_scenario(["fbl_paper", {"type": "toy_checked"}]))
    assert compiled == []  # refused while the batch was built, before any loop


def test_the_python_form_runs_helpers_in_python_and_uses_numpy_indexing():
    # python_form replaces every @jit callee by its own Python form (nothing compiles), so an
    # index outside an array raises where compiled code would not.
    law = dry_run.law_python_form(_toy(_state_of_four))
    args = dry_run.lane_arguments(_toy(_state_of_four, state_size=4), np.full(4, 4.0),
                                  np.zeros(4), np.ones(dry_run.N_SIGNALS), 0, 0)  # fmt: skip
    law(*args)
    assert list(args[1]) == [1.0] * 4 and args[6][0] == 5.0  # m (g + kp e) / cos = 1 (1 + 4)
    assert "_hover_thrust" in law.__globals__
    assert not hasattr(law.__globals__["_hover_thrust"], "py_func")  # plain Python
