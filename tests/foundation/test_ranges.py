"""Ranges and choices: read from pydantic fields, described in words, parsed strictly."""

from __future__ import annotations

from typing import Literal

import pytest
from pydantic import BaseModel, Field

from quadsim.foundation.ranges import Choices, Range


class _Model(BaseModel):
    count: int = Field(1, ge=1, le=512)
    maybe: int | None = Field(None, ge=0)
    step: float = Field(0.3, gt=0, le=1)
    free: float = 0.0
    mode: Literal["grid", "zip"] = "grid"
    optional_mode: Literal["a", "b", "c"] | None = None
    name: str = ""


def test_of_field_reads_type_and_bounds():
    assert Range.of_field(_Model, "count") == Range(int, 1, 512)
    assert Range.of_field(_Model, "maybe") == Range(int, 0, None)
    assert Range.of_field(_Model, "step") == Range(float, 0, 1, low_open=True)
    assert Range.of_field(_Model, "free") == Range(float)
    assert Choices.of_field(_Model, "mode") == Choices(("grid", "zip"))
    assert Choices.of_field(_Model, "optional_mode") == Choices(("a", "b", "c"))
    with pytest.raises(TypeError):
        Range.of_field(_Model, "name")
    with pytest.raises(TypeError):
        Choices.of_field(_Model, "count")
    with pytest.raises(LookupError):
        Range.of_field(_Model, "missing")


def test_describe():
    assert Range(int, 1, 512).describe() == "an integer from 1 to 512"
    assert Range(int, 0).describe() == "an integer >= 0"
    assert Range(float, 0, 1, low_open=True).describe() == "a number > 0 and <= 1"
    assert Range(float, 0.5, 2.5).describe() == "a number from 0.5 to 2.5"
    assert Range(float).describe() == "a number"
    assert Choices(("grid", "zip")).describe() == "grid or zip"
    assert Choices(("png", "svg", "pdf")).describe() == "png, svg or pdf"


@pytest.mark.parametrize(
    "limits, text, value",
    [
        (Range(int, 1, 512), "1", 1),
        (Range(int, 1, 512), " 512 ", 512),
        (Range(int, 1, 512), "+7", 7),
        (Range(int, 0), "0", 0),
        (Range(float, 0), "0", 0.0),
        (Range(float, 0), "1e-3", 1e-3),
        (Range(float, 0, 1, low_open=True), "1", 1.0),
        (Range(int, 1, 512), 3, 3),  # a default value, not text
    ],
)
def test_parse_accepts(limits, text, value):
    parsed = limits.parse(text)
    assert parsed == value and type(parsed) is limits.kind


@pytest.mark.parametrize(
    "limits, text, message",
    [
        (Range(int, 1, 512), "0", "0 is not an integer from 1 to 512"),
        (Range(int, 1, 512), "-5", "-5 is not an integer from 1 to 512"),
        (Range(int, 1, 512), "513", "513 is not an integer from 1 to 512"),
        (Range(int, 1, 512), "1e3", "'1e3' is not an integer from 1 to 512"),
        (Range(int, 1, 512), "1.0", "'1.0' is not an integer from 1 to 512"),
        (Range(int, 1, 512), "abc", "'abc' is not an integer from 1 to 512"),
        (Range(int, 1, 512), "", "'' is not an integer from 1 to 512"),
        (Range(int, 1, 512), True, "True is not an integer from 1 to 512"),
        (Range(float, 0), "-1e-9", "-1e-9 is not a number >= 0"),
        (Range(float, 0), "nan", "nan is not a number >= 0"),
        (Range(float, 0), "inf", "inf is not a number >= 0"),
        (Range(float, 0, 1, low_open=True), "0", "0 is not a number > 0 and <= 1"),
        (Range(float, 0, 1, high_open=True), "1", "1 is not a number >= 0 and < 1"),
    ],
)
def test_parse_refuses_naming_value_and_range(limits, text, message):
    with pytest.raises(ValueError) as info:
        limits.parse(text)
    assert str(info.value) == message


def test_choices_are_exact():
    choices = Choices(("grid", "zip"))
    assert choices.parse("zip") == "zip"
    for text in ("ZIP", " zip", "spiral", ""):
        with pytest.raises(ValueError, match=f"^{text!r} is not grid or zip$"):
            choices.parse(text)


def test_field_problem_for_the_library():
    problem = Range(int, 1, 512).field_problem("--workers", 0)
    assert problem is not None
    assert problem.format() == "--workers: 0 is out of range (allowed: an integer from 1 to 512)"
    assert Range(int, 1, 512).field_problem("--workers", 4) is None
    problem = Choices(("local", "dask")).field_problem("--executor", "k8s")
    assert problem is not None
    assert problem.format() == "--executor: 'k8s' is not a choice (allowed: local or dask)"
