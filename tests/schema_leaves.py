"""The leaves of the scenario schema, and a check that ``--set`` and a sweep reach each one.

The leaves are found by walking the schema's pydantic models, not from a list: every block,
every member of a tagged union (trajectory types, disturbance kinds) and every registered
controller type's spec, plugins included (the scenario's ``controllers`` union is rebuilt from
the registry). A leaf is a field (or a vector component, a list item's field) that holds a
number, a string or a boolean. For each leaf the test builds the smallest base scenario that
holds the leaf's container: blocks whose fields all have defaults are left out (so they are
absent from the resolved scenario, as ``sensors``, ``rotors`` and ``wind.turbulence`` are when
they are off), blocks with required fields, unset vectors and list items are given. Then

1. the dotted path resolves (:func:`quadsim.schema.targets.resolve_target`);
2. ``--set PATH=VALUE`` gives the same resolved scenario as editing the file, where the edit
   follows the documented rule on its own: a block that is off is written as its defaults
   (with ``enabled: true`` if it has that switch) plus the field;
3. a sweep over the path expands into that same scenario.

The new value comes from the leaf's own type and range (another literal, the flipped boolean, a
number inside the bounds), so a field added to the schema is covered without a change here.
Only what metadata cannot say is spelled out below: a trajectory that needs one of two fields
(:data:`EXAMPLES`) and a string checked by a validator (:data:`VALUES`).
"""

from __future__ import annotations

import copy
import json
import math
import types
import typing
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Literal

import annotated_types as at
from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from quadsim.experiments.sweep import SweepSpec, expand
from quadsim.foundation.errors import ScenarioError
from quadsim.schema import Scenario, scenario_from_dict
from quadsim.schema.overrides import apply_overrides
from quadsim.schema.targets import resolve_target
from quadsim.schema.trajectory import CircleSpec

#: The base every leaf's scenario starts from (the required top-level fields). os4 has the
#: rotor data the rotor model needs; 100 samples keep the validation of every leaf cheap.
ROOT: dict[str, Any] = {
    "name": "reach",
    "duration": 1.0,
    "dt": 0.01,
    "vehicle": "os4",
    "trajectory": {"type": "hover"},
}

#: Models whose required data the metadata cannot give: a circle needs exactly one of period
#: and angular_speed. Each variant is tried until the leaf can be set on it.
EXAMPLES: dict[type[BaseModel], list[dict[str, Any]]] = {
    CircleSpec: [{"period": 10.0}, {"angular_speed": 1.0}],
}

#: Values of string fields that a validator checks (no metadata says which names it takes).
VALUES: dict[tuple[str, ...], list[Any]] = {("fractional", "method"): ["direct"]}

MISSING = object()


@dataclass(frozen=True)
class Leaf:
    """One leaf: its path as keys of the file, its type, and the base scenario that holds it."""

    path: tuple[str | int, ...]
    annotation: Any
    metadata: tuple[Any, ...]
    base: dict[str, Any]

    @property
    def dotted(self) -> str:
        out = ""
        for part in self.path:
            out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
        return out


# -- walking the schema -----------------------------------------------------------------------


def _unwrap(annotation: Any, metadata: tuple = ()) -> tuple[list[Any], tuple, bool]:
    """(the alternatives of ``annotation``, its metadata, whether None is allowed)."""
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        inner, *extra = typing.get_args(annotation)
        more = tuple(x for m in extra for x in (m.metadata if isinstance(m, FieldInfo) else [m]))
        return _unwrap(inner, metadata + more)
    if origin in (typing.Union, types.UnionType):
        members, optional = [], False
        for arg in typing.get_args(annotation):
            inner, metadata, none = _unwrap(arg, metadata)
            members += inner
            optional = optional or none
        return members, metadata, optional
    if annotation is type(None):
        return [], metadata, True
    return [annotation], metadata, False


def _is_model(annotation: Any) -> bool:
    return isinstance(annotation, type) and issubclass(annotation, BaseModel)


def _tag(model: type[BaseModel]) -> tuple[str, Any]:
    for name, info in model.model_fields.items():
        if typing.get_origin(info.annotation) is Literal and len(info.annotation.__args__) == 1:
            return info.alias or name, info.annotation.__args__[0]
    raise AssertionError(f"{model.__name__} is a member of a union without a literal tag")


def _bounds(metadata: tuple) -> tuple[float, float, bool, bool]:
    low, high, low_open, high_open = -math.inf, math.inf, False, False
    for m in metadata:
        if isinstance(m, at.Gt):
            low, low_open = float(m.gt), True
        elif isinstance(m, at.Ge):
            low = float(m.ge)
        elif isinstance(m, at.Lt):
            high, high_open = float(m.lt), True
        elif isinstance(m, at.Le):
            high = float(m.le)
    return low, high, low_open, high_open


def _inside(x: float, metadata: tuple) -> bool:
    low, high, low_open, high_open = _bounds(metadata)
    return (x > low or (x == low and not low_open)) and (x < high or (x == high and not high_open))


def _number(metadata: tuple, start: float, kind: type) -> float | int:
    low, high, _, _ = _bounds(metadata)
    finite = [v for v in (low, high) if math.isfinite(v)]
    tries = [start, 0.5, 0.0, *finite, *(sum(finite) / 2 for _ in finite[1:])]
    for x in tries:
        if _inside(kind(x), metadata):
            return kind(x)
    raise AssertionError(f"no example number in {metadata}")


def example(annotation: Any, metadata: tuple = (), index: int = 0) -> Any:
    """Plain data for a required value of ``annotation`` (list items differ by ``index``, so
    that times of waypoints increase)."""
    members, metadata, _ = _unwrap(annotation, metadata)
    member = members[0]
    if _is_model(member):
        data = required_data(member)
        return {**dict([_tag(member)]), **data} if len(members) > 1 else data
    origin, args = typing.get_origin(member), typing.get_args(member)
    if origin is Literal:
        return args[0]
    if origin is tuple:
        return [example(a, (), index) for a in args if a is not Ellipsis]
    if origin is list:
        low = next((m.min_length for m in metadata if isinstance(m, at.MinLen)), 1)
        return [example(args[0], (), index + i) for i in range(max(1, low))]
    if origin is dict:
        return {}
    if member is bool:
        return False
    if member in (int, float):
        return _number(metadata, 1.0 + index, member)
    if member is str:
        return "example"
    raise AssertionError(f"no example for {member!r}: extend example()")


def required_data(model: type[BaseModel], variant: int = 0) -> dict[str, Any]:
    """The required fields of ``model`` as plain data, and its example variant if it has one."""
    data = {
        info.alias or name: example(info.annotation, tuple(info.metadata))
        for name, info in model.model_fields.items()
        if info.is_required()
    }
    variants = EXAMPLES.get(model, [{}])
    return {**data, **variants[variant % len(variants)]}


#: What the walk yields per leaf: (path, label, annotation, metadata, data the base needs).
Found = tuple[tuple, str, Any, tuple, Any]


def _value_leaves(annotation: Any, metadata: tuple, given: bool) -> Iterator[Found]:
    """The leaves below a value of ``annotation``, with the data the base needs there (or
    MISSING); ``given``: whether the value exists (not null) without being written."""
    members, metadata, _ = _unwrap(annotation, metadata)
    models = [m for m in members if _is_model(m)]
    if models:
        for model in models:
            tagged = len(models) > 1
            for path, label, leaf, leaf_meta, need in _model_leaves(model):
                if tagged:
                    need = {**dict([_tag(model)]), **(need if need is not MISSING else {})}
                    label = f"({_tag(model)[1]}){label}"
                elif need is MISSING and not given and not _switchable(model):
                    need = required_data(model)
                yield path, label, leaf, leaf_meta, need
        return
    member = members[0]
    origin, args = typing.get_origin(member), typing.get_args(member)
    if origin is tuple:
        for i, arg in enumerate(a for a in args if a is not Ellipsis):
            yield (i,), f"[{i}]", arg, (), MISSING if given else example(member)
    elif origin is list:
        for path, label, leaf, leaf_meta, need in _value_leaves(args[0], (), False):
            items = example(member, metadata)
            if need is not MISSING:
                items[0] = need
            yield (0, *path), f"[0]{label}", leaf, leaf_meta, items
    elif origin is dict:
        return  # an open mapping (fractional.options): its keys belong to the method
    else:
        yield (), "", annotation, metadata, MISSING


def _switchable(model: type[BaseModel]) -> bool:
    return not any(info.is_required() for info in model.model_fields.values())


def _model_leaves(model: type[BaseModel]) -> Iterator[Found]:
    """The leaves of ``model``, each with the model's data its base needs (once per example
    variant of the model)."""
    for name, info in model.model_fields.items():
        key = info.alias or name
        default = info.get_default(call_default_factory=True)
        given = info.is_required() or default is not None and default is not PydanticUndefined
        for path, label, leaf, leaf_meta, need in _value_leaves(
            info.annotation, tuple(info.metadata), given
        ):
            for variant in range(len(EXAMPLES.get(model, [{}]))):
                data = required_data(model, variant)
                if need is not MISSING:
                    data[key] = need
                # Nothing to write: the block may stay out of the base (off, if it can be).
                yield (key, *path), f".{key}{label}", leaf, leaf_meta, data or MISSING


def leaves() -> dict[str, list[Leaf]]:
    """Every leaf of the scenario schema by its label (a dotted path with the union members on
    the way, e.g. ``trajectory(circle).radius``), with its base scenarios (one per variant)."""
    out: dict[str, list[Leaf]] = {}
    for path, label, annotation, metadata, data in _model_leaves(Scenario):
        base = {**data, **ROOT}
        if path[0] == "trajectory":
            base["trajectory"] = data["trajectory"]
        out.setdefault(label[1:], []).append(Leaf(path, annotation, metadata, base))
    return out


# -- values and the independent edit ----------------------------------------------------------


def _at(data: Any, path: tuple) -> Any:
    for part in path:
        if isinstance(data, dict):
            data = data.get(part)
        elif isinstance(data, list) and isinstance(part, int) and part < len(data):
            data = data[part]
        else:
            return None
    return data


def candidates(leaf: Leaf, current: Any) -> list[Any]:
    """New values for ``leaf``: its type's other values within its range."""
    members, metadata, optional = _unwrap(leaf.annotation, leaf.metadata)
    out: list[Any] = list(VALUES.get(tuple(p for p in leaf.path if isinstance(p, str)), []))
    for member in members:
        origin = typing.get_origin(member)
        if origin is Literal:
            out += [a for a in member.__args__ if a != current] or [current]
        elif member is bool:
            out.append(not current)
        elif member in (int, float):
            x = 1.0 if current is None else float(current)
            tries = [x * 1.5, x + 0.5, x * 0.5, x - 0.5, x + 1, x * 2, 2.0, 1.0, 0.25]
            low, high, _, _ = _bounds(metadata)
            finite = [v for v in (low, high) if math.isfinite(v)]
            tries += [sum(finite) / len(finite)] if finite else []
            tries = [member(t) for t in tries if member is float or t == int(t)]
            out += [t for t in dict.fromkeys(tries) if t != current and _inside(t, metadata)]
        elif member is str:
            out.append("renamed")
    if optional and current is not None:
        out.append(None)
    return out


def _edited(base: dict, path: tuple, value: Any) -> dict:
    """``base`` (resolved data) with ``value`` at ``path``, a block that is off switched on with
    its defaults (``enabled: true`` if it has that switch) - the documented rule, done here by
    validating each block's model on its own."""
    data = copy.deepcopy(base)
    node, annotation = data, Scenario
    for part in path[:-1]:
        members, _, _ = _unwrap(annotation)
        models = [m for m in members if _is_model(m)]
        if isinstance(node, list):
            annotation = typing.get_args(members[0])[0] if members else None
            node = node[part]
            continue
        model = models[0]
        if len(models) > 1:
            model = next(m for m in models if node.get(_tag(m)[0]) == _tag(m)[1])
        info = next(i for n, i in model.model_fields.items() if part in (n, i.alias))
        annotation = info.annotation
        inner = [m for m in _unwrap(annotation)[0] if _is_model(m)]
        if node.get(part) is None and len(inner) == 1:
            switch = {"enabled": True} if "enabled" in inner[0].model_fields else {}
            node[part] = inner[0](**switch).model_dump(mode="json", by_alias=True)
        node = node[part]
    node[path[-1]] = value
    return data


def _new_value(leaf: Leaf, base: Scenario) -> tuple[Any, Scenario] | None:
    """A value the leaf can take, and the edited scenario (None if none is accepted)."""
    resolved = base.resolved()
    current = _at(resolved, leaf.path)
    for value in candidates(leaf, current):
        try:
            edited = scenario_from_dict(_edited(resolved, leaf.path, value), source="<edit>")
        except ScenarioError:
            continue
        if edited.resolved() != resolved or value == current:
            return value, edited
    return None


def check_leaf(label: str, variants: list[Leaf]) -> str:
    """Set the leaf through targets, ``--set`` and a sweep; compare with editing the file."""
    for leaf in variants:
        base = scenario_from_dict(copy.deepcopy(leaf.base), source="<base>")
        found = _new_value(leaf, base)
        if found is not None:
            break
    else:
        return f"{label}: no value of its type and range validates"
    value, edited = found
    target = resolve_target(leaf.dotted, base.resolved())
    assert target.dotted() == [leaf.dotted]
    changed, applied = apply_overrides(base, [f"{leaf.dotted}={json.dumps(value)}"])
    assert applied[0].addresses == (leaf.dotted,)
    assert changed.resolved() == edited.resolved(), leaf.dotted
    plan = expand(SweepSpec(name="reach", params={leaf.dotted: [value]}), base)
    assert plan.scenarios[0].resolved() == edited.resolved(), leaf.dotted
    return ""
