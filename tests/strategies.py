"""Hypothesis strategies drawn from the scenario schema itself (pydantic field metadata).

:func:`model_data` builds plain data (as a YAML file would hold) for any strict model: each
field's annotation gives its type (numbers, strings, literals, vectors, optional blocks, lists,
discriminated unions, nested models) and its ``gt``/``ge``/``lt``/``le`` metadata the range, so
a field added to the schema is drawn without a change here. Numbers are drawn across the whole
allowed range, its ends and a few extremes (1e-300, 1e-17, 1e16, 1e300) included, as well as
from a typical range near the lower bound.

Three places are not pure metadata: names of shipped presets (vehicle, controllers), the names
of the fractional methods and their options (from the method classes' signatures), and names
matching a pattern.
"""

from __future__ import annotations

import inspect
import math
import types
import typing
from typing import Any

import annotated_types as at
from hypothesis import strategies as st
from pydantic import BaseModel
from pydantic.fields import FieldInfo

from quadsim.fractional.factory import _METHOD_CLASSES
from quadsim.schema import presets
from quadsim.schema.scenario import FractionalSpec
from quadsim.schema.vehicle import VehicleSpec

#: Magnitudes that have broken numerics before: underflow, overflow, spacing of doubles.
EXTREMES = (0.0, 5e-324, 1e-300, 1e-17, 1e-9, 1e-6, 1e-3, 0.5, 1.0, 2.0, 1e3, 1e6, 1e16, 1e300)
FLOAT_MAX = 1.7976931348623157e308


def _bounds(metadata: list[Any]) -> tuple[float | None, bool, float | None, bool]:
    """(low, low is open, high, high is open) from annotated-types metadata."""
    low = high = None
    low_open = high_open = False
    for m in metadata:
        if isinstance(m, at.Gt):
            low, low_open = float(m.gt), True
        elif isinstance(m, at.Ge):
            low, low_open = float(m.ge), False
        elif isinstance(m, at.Lt):
            high, high_open = float(m.lt), True
        elif isinstance(m, at.Le):
            high, high_open = float(m.le), False
        elif isinstance(m, FieldInfo):
            inner = _bounds(m.metadata)
            if inner[0] is not None:
                low, low_open = inner[0], inner[1]
            if inner[2] is not None:
                high, high_open = inner[2], inner[3]
    return low, low_open, high, high_open


def _inside(x: float, low, low_open, high, high_open) -> bool:
    if low is not None and (x < low or (low_open and x == low)):
        return False
    return not (high is not None and (x > high or (high_open and x == high)))


def floats_in(metadata: list[Any]) -> st.SearchStrategy[float]:
    """Finite floats in the field's range: anywhere, its ends, extremes, typical values."""
    low, low_open, high, high_open = _bounds(metadata)
    lo = -FLOAT_MAX if low is None else low
    hi = FLOAT_MAX if high is None else high
    anywhere = st.floats(
        lo, hi, exclude_min=low_open, exclude_max=high_open, allow_nan=False, allow_infinity=False
    )
    special = [s * e for e in EXTREMES for s in (1.0, -1.0)]
    special += [lo, hi, math.nextafter(lo, hi), math.nextafter(hi, lo)]
    special = sorted({x for x in special if _inside(x, low, low_open, high, high_open)})
    typical_hi = min(hi, max(lo, 0.0) + 10.0)
    typical = st.floats(max(lo, -10.0), typical_hi, allow_nan=False, allow_infinity=False).filter(
        lambda x: _inside(x, low, low_open, high, high_open)
    )
    options = [anywhere, typical]
    if special:
        options.insert(0, st.sampled_from(special))
    return st.one_of(options)


def ints_in(metadata: list[Any]) -> st.SearchStrategy[int]:
    low, low_open, high, high_open = _bounds(metadata)
    lo = None if low is None else math.floor(low) + (1 if low_open and low == int(low) else 0)
    hi = None if high is None else math.ceil(high) - (1 if high_open and high == int(high) else 0)
    ends = [v for v in (lo, hi, 2**31, 2**63, 2**64, 10**30) if v is not None]
    ends = [v for v in ends if (lo is None or v >= lo) and (hi is None or v <= hi)]
    small = st.integers(
        lo if lo is not None else -5, min(hi, (lo or 0) + 20) if hi else (lo or 0) + 20
    )
    return st.one_of(st.sampled_from(ends), small, st.integers(lo, hi)) if ends else small


def _pattern(metadata: list[Any]) -> str | None:
    for m in metadata:
        pattern = getattr(m, "pattern", None)
        if pattern:
            return pattern
    return None


def _max_length(metadata: list[Any]) -> int | None:
    for m in metadata:
        if isinstance(m, at.MaxLen):
            return m.max_length
    return None


def _lengths(metadata: list[Any]) -> tuple[int, int]:
    low, high = 0, 3
    for m in metadata:
        if isinstance(m, at.MinLen):
            low = m.min_length
        elif isinstance(m, at.MaxLen):
            high = m.max_length
        elif isinstance(m, FieldInfo):
            low, high = _lengths(m.metadata)
    return low, min(high, low + 3)


def values(annotation: Any, metadata: list[Any], discriminator: Any = None) -> st.SearchStrategy:
    """Values of one annotation with its field metadata."""
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        inner, *extra = typing.get_args(annotation)
        found = next(
            (getattr(m, "discriminator", None) for m in extra if isinstance(m, FieldInfo)), None
        )
        more = [x for m in extra for x in ([m] if not isinstance(m, FieldInfo) else m.metadata)]
        return values(inner, [*metadata, *more], discriminator or found)
    if origin in (typing.Union, types.UnionType):
        members = typing.get_args(annotation)
        if isinstance(discriminator, str):  # a tagged union: each member with its tag
            return st.one_of([_tagged(m, discriminator) for m in members])
        return st.one_of([values(a, metadata) for a in members])
    if annotation is type(None):
        return st.none()
    if origin is typing.Literal:
        return st.sampled_from(typing.get_args(annotation))
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return model_data(annotation)
    if annotation is bool:
        return st.booleans()
    if annotation is int:
        return ints_in(metadata)
    if annotation is float:
        return floats_in(metadata)
    if annotation is str:
        pattern = _pattern(metadata)
        if pattern:
            return st.from_regex(pattern, fullmatch=True).filter(
                lambda s: len(s) <= (_max_length(metadata) or 100)
            )
        return st.text(max_size=20)
    if origin is tuple:
        args = typing.get_args(annotation)
        if Ellipsis in args:
            return st.lists(values(args[0], []), max_size=3).map(tuple)
        return st.tuples(*[values(a, []) for a in args]).map(list)
    if origin is list:
        (item,) = typing.get_args(annotation)
        low, high = _lengths(metadata)
        return st.lists(values(item, []), min_size=low, max_size=high)
    if origin is dict:
        key, item = typing.get_args(annotation)
        return st.dictionaries(values(key, []), values(item, []), max_size=2)
    raise NotImplementedError(f"no strategy for {annotation!r}: extend tests/strategies.py")


def _field_values(model: type[BaseModel], name: str, info: FieldInfo) -> st.SearchStrategy:
    drawn = values(info.annotation, list(info.metadata), info.discriminator)
    if info.annotation is VehicleSpec:
        return st.one_of(st.sampled_from(presets.available("vehicles")), drawn)
    if name == "controllers":
        names = st.sampled_from(presets.available("controllers"))
        return st.lists(
            st.one_of(names, values(_item(info.annotation), [])), min_size=1, max_size=2
        )
    return drawn


def _item(annotation: Any) -> Any:
    return typing.get_args(annotation)[0]


def _method_options(method: str) -> st.SearchStrategy[dict[str, Any]]:
    """Options of one fractional method: the keyword parameters of its class."""
    parameters = inspect.signature(_METHOD_CLASSES[method].__init__).parameters.values()
    skip = {"self", "order", "dt", "shape", "n_steps"}
    names = [p.name for p in parameters if p.name not in skip and p.kind is p.KEYWORD_ONLY]
    names += [
        p.name for p in parameters if p.name not in skip and p.kind is p.POSITIONAL_OR_KEYWORD
    ]
    number = st.one_of(ints_in([]), floats_in([]), st.sampled_from([1, 2, 4, 8, 16, 64]))
    return (
        st.dictionaries(st.sampled_from(names), number, max_size=len(names))
        if names
        else st.just({})
    )


def _tagged(model: type[BaseModel], tag_field: str) -> st.SearchStrategy[dict[str, Any]]:
    """Data for one member of a tagged union, its tag always given."""
    (tag,) = typing.get_args(model.model_fields[tag_field].annotation)
    return model_data(model).map(lambda data: {**data, tag_field: tag})


def model_data(model: type[BaseModel]) -> st.SearchStrategy[dict[str, Any]]:
    """Plain data for ``model``: every required field, each optional one drawn or left out."""
    if model is FractionalSpec:  # the options depend on the method
        return st.sampled_from(sorted(_METHOD_CLASSES)).flatmap(
            lambda method: st.fixed_dictionaries(
                {"method": st.just(method)}, optional={"options": _method_options(method)}
            )
        )
    required, optional = {}, {}
    for name, info in model.model_fields.items():
        key = info.alias or name
        strategy = _field_values(model, name, info)
        (required if info.is_required() else optional)[key] = strategy
    return st.fixed_dictionaries(required, optional=optional)
