"""quadsim.testing's law comparison and hover check: they pass on correct laws and fail, with
a message naming what differs, on wrong ones.

The references here are the numpy channel laws of the test oracle (``tests/oracle``), written
from the equations, adapted to :class:`quadsim.testing.LawInputs`.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import pytest
from oracle.fbl import FeedbackLinearization
from oracle.pid import PID
from oracle.sliding_mode import FractionalSlidingMode, SlidingMode
from pydantic import Field

from quadsim.controllers import Controller, ControllerSpecBase, controller_types
from quadsim.controllers.base import COS_TILT, E_DOT, GRAVITY, MASS, E, label_field
from quadsim.jit import jit
from quadsim.testing import LawInputs, compare_law, hover_check

SAMPLES = 120


def _reference(oracle_class: type, tamper=None) -> type:
    """A compare_law reference from an oracle's channel law (``tamper(u)`` edits its u)."""

    class Reference:
        def __init__(self, specs, design, dt):
            self.oracle = oracle_class(specs, design, dt, SAMPLES)

        def step(self, x: LawInputs):
            u = self.oracle.channel_inputs(x.error, x.error_rate, x.desired_acc, x.state,
                                           x.euler_rates, x.cos_tilt)  # fmt: skip
            diag = getattr(self.oracle, "diagnostics_surface", np.zeros((len(u), 0)))
            return (tamper(u) if tamper else u), diag

    return Reference


@pytest.mark.parametrize(
    ("type_name", "oracle", "specs"),
    [
        ("fbl", FeedbackLinearization, None),
        ("pid", PID, [{}, {"ki": 2.0}]),
        ("smc", SlidingMode, [{"switching": "tanh", "eta": 3.0}, {"switching": "tanh"}]),
        ("fosmc", FractionalSlidingMode, [{"beta": 0.2}, {"beta": 0.7}, {}]),
    ],
)
def test_built_in_laws_equal_their_oracle_on_random_samples(type_name, oracle, specs):
    # Round-off: the compiled and numpy laws compute the same sums (FOSMC's operators: the
    # direct method on both sides, summed in another order).
    result = compare_law(type_name, _reference(oracle), specs, samples=SAMPLES)
    assert max(result.relative_error.values()) <= 1e-14
    n_outputs = 4 + len(controller_types()[type_name].diagnostics)
    assert result.compiled.shape == (SAMPLES, len(specs or [None] * 3), n_outputs)


def test_a_wrong_reference_fails_naming_the_output_and_sample():
    def flip_roll(u):
        u[:, 1] = -u[:, 1]
        return u

    with pytest.raises(AssertionError) as caught:
        compare_law("fbl", _reference(FeedbackLinearization, flip_roll), samples=SAMPLES)
    text = str(caught.value)
    assert "u_phi: relative error" in text and "first at sample 0 lane 0" in text
    assert "u1" not in text  # only what differs is named


class OffsetSpec(ControllerSpecBase):
    type: Literal["toy_offset"] = Field(description="controller type")
    name: str = label_field("toy_offset")
    feedforward: float = Field(0.98, gt=0, description="hover thrust over m g [-]")


@jit
def _offset_law(params, state, signals, ops, lane, k, u, diag, work):
    """PD on altitude with a hover feedforward of params[0] m g, and level attitude (PD)."""
    accel = 4.0 * signals[E] + 4.0 * signals[E_DOT]
    u[0] = signals[MASS] * (params[0] * signals[GRAVITY] + accel) / signals[COS_TILT]
    for c in range(1, 4):
        u[c] = 0.5 * (16.0 * signals[E + c] + 8.0 * signals[E_DOT + c])


class Offset(Controller):
    type = "toy_offset"
    spec = OffsetSpec
    law = _offset_law

    @classmethod
    def params(cls, specs, design, dt):
        return np.array([[s.feedforward] for s in specs])


def test_hover_check_passes_every_built_in_and_fails_a_law_that_sags(scratch_registry):
    presets = [cls.preset for cls in controller_types().values() if cls.preset is not None]
    result = hover_check(presets)
    assert np.all(np.abs(result.thrust_ratio - 1.0) < 1e-3)
    scratch_registry.register(Offset)
    # With 2 % too little feedforward and no integral action, PD settles where
    # kp e_z = 0.02 g: e_z = 0.02 * 9.8 / 4 = 4.9 cm; the thrust still balances the weight.
    with pytest.raises(AssertionError, match=r"toy_offset: position error \[.*\] m > 0.01 m"):
        hover_check({"type": "toy_offset"}, position_tolerance=0.01)
    sagging = hover_check({"type": "toy_offset"}, position_tolerance=0.06)
    assert sagging.position_error[0, 2] == pytest.approx(0.02 * 9.8 / 4.0, rel=1e-3)
