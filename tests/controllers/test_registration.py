"""Registration refuses a declaration that breaks the contract, naming what and why; the
registry is unchanged afterwards (plugins installed in a process: tests/cli/test_broken_plugins.py).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import pytest
from pydantic import Field

from quadsim.controllers import Controller, ControllerSpecBase, controller_types
from quadsim.controllers.base import COS_TILT, GRAVITY, MASS, label_field
from quadsim.controllers.registry import (
    RESERVED_SHORT_NAMES,
    DeclarationError,
    NameClashError,
)
from quadsim.foundation.fields import PositivePerChannel
from quadsim.jit import jit
from quadsim.schema import Scenario


@jit
def _law(params, state, signals, ops, lane, k, u, diag, work):
    u[0] = signals[MASS] * signals[GRAVITY] / signals[COS_TILT]
    u[1] = 0.0
    u[2] = 0.0
    u[3] = 0.0


class GoodSpec(ControllerSpecBase):
    type: Literal["toy_reg"] = Field(description="controller type")
    name: str = label_field("toy_reg")
    gain: PositivePerChannel = Field(1.0, description="a gain [1/s], > 0")


def _declare(spec: type = GoodSpec, **attributes) -> type:
    body = {
        "type": "toy_reg",
        "spec": spec,
        "law": _law,
        "sweep_names": {"gain": "gain"},
        "params": classmethod(lambda cls, specs, design, dt: np.ones((len(specs), 1))),
    }
    body.update(attributes)
    return type("Toy", (Controller,), body)  # fmt: skip


def _refused(cls: type, error: type, match: str, registry) -> None:
    before = dict(registry.controller_types())
    with pytest.raises(error, match=match):
        registry.register(cls)
    assert registry.controller_types() == before


def test_a_good_declaration_registers_and_joins_the_schema(scratch_registry):
    scratch_registry.register(_declare())
    assert "toy_reg" in controller_types()
    assert "GoodSpec" in str(Scenario.model_fields["controllers"].annotation)


def test_a_spec_pydantic_cannot_build_is_refused(scratch_registry):
    class Unresolved(ControllerSpecBase):
        type: Literal["toy_reg"] = Field(description="controller type")
        name: str = label_field("toy_reg")
        extra: NotDefinedAnywhere = Field(None, description="x [-]")  # noqa: F821

    _refused(_declare(Unresolved), DeclarationError,
             r"spec Unresolved cannot be built by pydantic \(PydanticUndefinedAnnotation: name "
             r"'NotDefinedAnywhere' is not defined\)", scratch_registry)  # fmt: skip
    assert "Unresolved" not in str(Scenario.model_fields["controllers"].annotation)


def test_fields_without_description_or_unit_are_refused(scratch_registry):
    class NoUnit(GoodSpec):
        gain: PositivePerChannel = Field(1.0, description="a gain")

    class NoDescription(GoodSpec):
        gain: PositivePerChannel = 1.0

    _refused(
        _declare(NoUnit),
        DeclarationError,
        r"field toy_reg.gain names no unit in its description 'a gain'",
        scratch_registry,
    )
    _refused(_declare(NoDescription), DeclarationError,
             r"field toy_reg.gain has no description", scratch_registry)  # fmt: skip


def test_sweep_names_that_clash_are_refused(scratch_registry):
    # beta is every fractional sliding-mode type's order: meaning another field here would
    # make `--param beta=...` ambiguous for every scenario.
    _refused(
        _declare(sweep_names={"beta": "gain"}),
        NameClashError,
        r"sweep name 'beta' means 'gain' here but 'beta' for fosmc",
        scratch_registry,
    )
    _refused(
        _declare(sweep_names={"duration": "gain"}),
        NameClashError,
        r"sweep name 'duration' is a scenario field's short name",
        scratch_registry,
    )
    _refused(_declare(sweep_names={"g": "no_such"}), NameClashError,
             r"sweep name 'g' names 'no_such', which is no field", scratch_registry)  # fmt: skip
    _refused(
        _declare(sweep_names={"kp": "gain"}),
        NameClashError,
        r"sweep name 'kp' means 'gain' here but 'kp' for fbl",
        scratch_registry,
    )


@pytest.mark.parametrize(
    ("attributes", "match"),
    [
        ({"type": "Toy-Reg"}, "type 'Toy-Reg' must be lower-case letters"),
        ({"state_size": -1}, "state_size must be an int >= 0"),
        ({"n_fractional": 1.5}, "n_fractional must be an int >= 0"),
        ({"diagnostics": ["s_z"]}, "diagnostics must be a tuple of names"),
        ({"diagnostics": ("s_z", "s_z")}, "name one signal twice"),
        ({"diagnostics": ("phi_d",)}, r"diagnostics \['phi_d'\] are names the cascade records"),
        ({"law": _law.py_func}, "law must be decorated with quadsim.jit.jit"),
        ({"layout": {"kp": 4}}, "layout must be a ParamLayout"),
    ],
)
def test_declarations_with_bad_sizes_or_names_are_refused(attributes, match, scratch_registry):
    _refused(_declare(**attributes), DeclarationError, match, scratch_registry)


def test_reserved_short_names_cover_every_top_level_scenario_key():
    # A controller's short name is resolved before a dotted path: one named like a scenario
    # key would capture `--set <key>=...`.
    keys = {f.alias or n for n, f in Scenario.model_fields.items()}
    assert keys <= RESERVED_SHORT_NAMES
