"""Units and colours come from the declarations: schema fields and controller types."""

from __future__ import annotations

import re

import pandas as pd
import pytest
from pydantic import Field

from quadsim.controllers import controller_types
from quadsim.foundation.fields import StrictModel, field_unit
from quadsim.schema import load_scenario
from quadsim.schema.targets import target_unit

pytest.importorskip("matplotlib")

from quadsim.results.plotting.style import (  # noqa: E402
    FALLBACK_COLORS,
    controller_colors,
    param_label,
)


class _Units(StrictModel):
    mass: float = Field(1.0, description="mass [kg], in [0.1, 10]")
    interval_first: float = Field(1.0, description="in [0, 1], a fraction [-]")
    gain: float = Field(1.0, description="gain [m/s^2 for z, rad/s^2 for angles]")
    explicit: float = Field(1.0, description="no brackets", json_schema_extra={"unit": "N"})
    none: float = Field(1.0, description="a count")


@pytest.mark.parametrize(
    ("name", "unit"),
    [("mass", "kg"), ("interval_first", "-"), ("gain", "m/s^2 for z, rad/s^2 for angles"),
     ("explicit", "N"), ("none", None)],
)  # fmt: skip
def test_field_unit_reads_the_declaration_not_an_interval(name, unit):
    assert field_unit(_Units.model_fields[name]) == unit


@pytest.mark.parametrize(
    ("parameter", "unit"),
    [
        ("mass", "kg"),  # plant.mass
        ("design_mass", "kg"),
        ("beta", "-"),
        ("lambda", "1/s"),
        ("lambda.z", "1/s"),  # the channel field declares none: its parent's
        ("controllers.fbl.kp.z", "1/s^2"),
        ("kd", "1/s"),
        ("trajectory.side", "m"),
        ("seed", None),  # declares none
    ],
)
def test_parameter_units_come_from_the_spec_fields(parameter, unit):
    scenario = load_scenario("scenarios/paper_square.yaml")
    assert target_unit(parameter, scenario) == unit


def test_every_sweep_short_name_of_the_built_ins_has_a_declared_unit():
    # The unit tables that plotting kept beside the schema missed per-channel names and every
    # controller added after them; reading the fields covers each registered type.
    scenario = load_scenario("scenarios/all_controllers.yaml")
    for cls in controller_types().values():
        if not cls.__module__.startswith("quadsim."):
            continue
        for short, field_name in cls.sweep_names.items():
            field = next(
                f for n, f in cls.spec.model_fields.items() if (f.alias or n) == field_name
            )
            if field.annotation in (str,) or "Literal" in str(field.annotation):
                continue  # the switching function is a choice, not a quantity
            assert field_unit(field), (cls.type, short)
    assert param_label("param_lambda.z", scenario) == "lambda.z [1/s]"
    assert param_label("param_beta.z", scenario) == "beta.z [-]"
    assert param_label("param_seed", scenario) == "seed"


def test_each_type_takes_its_declared_colour_and_a_second_of_a_type_its_own():
    summary = pd.DataFrame(
        {
            "controller": ["fbl", "fosmc", "fosmc_b03", "mine"],
            "controller_type": ["fbl", "fosmc", "fosmc", "unregistered"],
        }
    )
    colors = controller_colors([summary])
    assert colors["fbl"] == controller_types()["fbl"].color
    assert colors["fosmc"] == controller_types()["fosmc"].color
    assert colors["fosmc_b03"] in FALLBACK_COLORS and colors["mine"] in FALLBACK_COLORS
    assert len(set(colors.values())) == 4  # distinct within the figures
    assert controller_colors([summary]) == colors  # stable


def test_every_built_in_type_declares_a_distinct_colour():
    built_in = {
        t: cls.color
        for t, cls in controller_types().items()
        if cls.__module__.startswith("quadsim.")
    }
    assert all(c and re.fullmatch(r"#[0-9A-Fa-f]{6}", c) for c in built_in.values()), built_in
    assert len(set(built_in.values())) == len(built_in)
    assert not set(built_in.values()) & set(FALLBACK_COLORS)
