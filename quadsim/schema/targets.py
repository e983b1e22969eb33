"""Where a value goes: short names and dotted paths into a resolved scenario.

``--set PATH=VALUE`` (:mod:`quadsim.schema.overrides`), sweep parameters
(:mod:`quadsim.experiments.sweep`), tuned parameters and robustness members
(:mod:`quadsim.experiments.tuning.plan`) all name their field here, by a *short name* for a
common target or by a *dotted path* into the fully resolved scenario
(:meth:`quadsim.schema.Scenario.resolved`):

- Controller short names come from the registry: each controller type declares its own
  (:attr:`quadsim.controllers.Controller.sweep_names`), and a short name applies to every
  controller of every type that declares it. ``beta`` is the fractional order of every
  FOSMC, robust and adaptive FOSMC on all four channels, ``beta.z`` only its altitude
  channel; ``lambda``, ``eta``, ``switching``, ``boundary_layer`` reach every sliding-mode
  type, ``kp``, ``kd``, ``ki`` FBL and PID. :func:`short_names` lists them all.
- ``mass`` is the plant mass (``plant.mass``), ``design_mass`` the design model's
  (``vehicle.mass``); ``mass_scale``, ``inertia_scale``, ``drag_scale`` the plant factors;
  ``altitude`` the trajectory's altitude.
- A dotted path addresses list items and vector components by index
  (``disturbances.0.magnitude`` or ``disturbances[0].magnitude``, ``vehicle.inertia[2]``,
  ``trajectory.waypoints[1][3]``), controllers also by name (``controllers.fosmc.beta.z``),
  and fields by their name in the file (``lambda``) or in the schema (``lam``).

Every field of the schema can be addressed, also in a block the resolved scenario leaves out
or holds as null because it is off. The rule is one, whoever writes the value:

- **A block that is off is switched on with its defaults plus the given field.** A block that
  is absent or null (``sensors``, ``rotors``, ``wind.turbulence``, a controller's optional
  block) and whose fields all have defaults is written as its defaults, then the field is set:
  ``--set sensors.delay=0.01`` is the file's ``sensors: {delay: 0.01}``. A block with an
  ``enabled`` switch is switched on: ``--set rotors.max_speed=800`` is the file's
  ``rotors: {enabled: true, max_speed: 800}``. A sweep ``--param sensors.delay=0,0.01``
  switches the sensors on at every point, the value 0 included.
- **A block with required fields, a vector that is unset, a list item that does not exist:
  refused**, with the ``--set`` that gives it whole (``trajectory.step`` needs ``time`` and
  ``position``: ``--set 'trajectory.step={time: <time>, position: [<x>, <y>, <z>]}'``;
  ``initial.position`` is unset: ``--set 'initial.position=[<x>, <y>, <z>]'``; an empty
  ``wind.gusts`` has no item 0). Made up values would be results nobody asked for.
- A whole block or list given as a value is written as given, exactly as in a file
  (``--set 'rotors={max_speed: 800}'`` leaves the rotor model off, as the file would).
- A name that addresses nothing is refused naming the path, the nearest valid names there and
  all of them; a field of another trajectory type or controller type says which types have it.

Values are written into a copy of the resolved scenario as plain data and the result is
validated by the schema, so a scalar given for a per-channel gain or a 3-vector is broadcast
exactly as in a scenario file, and out-of-range values are reported by the schema.
"""

from __future__ import annotations

import difflib
import re
import typing
from dataclasses import dataclass
from typing import Any, Literal

from pydantic import BaseModel, ValidationError
from pydantic.fields import FieldInfo

from ..controllers import sweep_names
from ..controllers.registry import SCENARIO_SHORT_NAMES
from ..foundation.fields import field_unit
from .loading import _candidates
from .scenario import Scenario

__all__ = [
    "Target",
    "TargetError",
    "resolve_target",
    "set_path",
    "short_names",
    "target_unit",
]

Address = tuple[str | int, ...]

#: Short names of single scenario fields (declared with the registry, which keeps controllers'
#: sweep names off them).
_FIELD_ALIASES: dict[str, str] = SCENARIO_SHORT_NAMES


def _controller_fields() -> dict[str, tuple[tuple[str, ...], str]]:
    """Short names of controller fields: the controller types they apply to and the field."""
    return sweep_names()


def short_names() -> dict[str, str]:
    """Every short name, with what it addresses (for help texts and error messages)."""
    return {
        **{
            name: f"{field} of every {'/'.join(types)} controller"
            for name, (types, field) in _controller_fields().items()
        },
        **_FIELD_ALIASES,
    }


class TargetError(ValueError):
    """A parameter name that addresses nothing in the scenario."""


@dataclass(frozen=True)
class Target:
    """The resolved destination(s) of one parameter: addresses into the scenario data."""

    name: str
    addresses: tuple[Address, ...]

    def dotted(self) -> list[str]:
        """The addresses as dotted paths, e.g. ``controllers[1].beta``."""
        return [_format(a) for a in self.addresses]


def _split(path: str) -> list[str | int]:
    parts: list[str | int] = []
    for piece in path.split("."):
        match = re.fullmatch(r"([^\[\]]*)((?:\[\d+\])*)", piece)
        if match is None or (not match.group(1) and not match.group(2)):
            raise TargetError(f"malformed parameter path {path!r}")
        if match.group(1):
            parts.append(int(match.group(1)) if match.group(1).isdigit() else match.group(1))
        parts += [int(i) for i in re.findall(r"\[(\d+)\]", match.group(2))]
    return parts


def _format(address: Address) -> str:
    out = ""
    for part in address:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


# -- the schema along a path ------------------------------------------------------------------


def _members(annotation: Any) -> list[Any]:
    """``annotation`` without ``Annotated`` and ``None``: the alternatives it allows."""
    return [c for c in _candidates(annotation) if c is not type(None)]


def _is_model(annotation: Any) -> bool:
    return isinstance(annotation, type) and issubclass(annotation, BaseModel)


def _tag(model: type[BaseModel]) -> tuple[str, Any] | None:
    """The field (by its key in the data) and value that tag ``model`` in a union."""
    for name, info in model.model_fields.items():
        values = typing.get_args(info.annotation)
        if typing.get_origin(info.annotation) is Literal and len(values) == 1:
            return info.alias or name, values[0]
    return None


def _model_of(annotation: Any, node: Any) -> type[BaseModel] | None:
    """The model of ``annotation`` that data ``node`` is an instance of (for a tagged union,
    the member its tag names), or None if it is no model or the tag matches none."""
    models = [m for m in _members(annotation) if _is_model(m)]
    if len(models) <= 1:
        return models[0] if models else None
    if not isinstance(node, dict):
        return None
    matching = [m for m in models if (tag := _tag(m)) is not None and node.get(tag[0]) == tag[1]]
    return matching[0] if len(matching) == 1 else None


def _field(model: type[BaseModel], part: str | int) -> tuple[str, FieldInfo] | None:
    """The field ``part`` names in ``model`` (by its key in the data or its schema name)."""
    for name, info in model.model_fields.items():
        if part in (name, info.alias):
            return info.alias or name, info
    return None


def _keys(model: type[BaseModel]) -> list[str]:
    return sorted(info.alias or name for name, info in model.model_fields.items())


def _item(annotation: Any, index: int) -> Any:
    """The annotation of item ``index`` of a list or tuple annotation (None if unknown)."""
    for member in _members(annotation):
        origin = typing.get_origin(member)
        args = typing.get_args(member)
        if origin is list and args:
            return args[0]
        if origin is tuple and args:
            if Ellipsis in args:
                return args[0]
            return args[index] if index < len(args) else None
    return None


def _mapping_value(annotation: Any) -> Any:
    """The value annotation of an open mapping (``dict[str, float]``), or None."""
    for member in _members(annotation):
        if typing.get_origin(member) is dict:
            return typing.get_args(member)[1]
    return None


def _child(annotation: Any, node: Any, part: str | int) -> tuple[str | int, Any]:
    """The key ``part`` stands for in data ``node`` (a field's key in the file) and its
    annotation (None where the schema says nothing)."""
    if isinstance(node, list):
        return part, _item(annotation, part) if isinstance(part, int) else None
    model = _model_of(annotation, node)
    if model is not None:
        found = _field(model, part)
        return (found[0], found[1].annotation) if found else (part, None)
    return part, _mapping_value(annotation)


def _annotation_at(data: Any, address: Address) -> Any:
    """The schema annotation of the node at ``address`` of scenario data ``data``."""
    annotation, node = Scenario, data
    for part in address:
        _, annotation = _child(annotation, node, part)
        if isinstance(node, dict):
            node = node.get(part)
        elif isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
            node = node[part]
        else:
            node = None
    return annotation


def _switch_on(annotation: Any) -> dict[str, Any] | None:
    """The data of a block that is off, switched on: its defaults, ``enabled: true`` if it has
    that switch. None if the block cannot be built from defaults (required fields, a union)."""
    models = [m for m in _members(annotation) if _is_model(m)]
    if len(models) != 1:
        return None
    model = models[0]
    enabled = model.model_fields.get("enabled")
    start = {"enabled": True} if enabled is not None and enabled.annotation is bool else {}
    try:
        return model.model_validate(start).model_dump(mode="json", by_alias=True)
    except ValidationError:
        return None


def _placeholder(key: str, annotation: Any) -> str:
    """``<key>``, ``<force|torque>`` or ``[<x>, <y>, <z>]``: a value to fill in."""
    members = _members(annotation)
    literals = [a for m in members if typing.get_origin(m) is Literal for a in m.__args__]
    if literals:
        return "<" + "|".join(map(str, literals)) + ">"
    for member in members:
        args = typing.get_args(member)
        if typing.get_origin(member) is tuple and args and Ellipsis not in args:
            names = ["x", "y", "z"] if len(args) == 3 else [f"{key}{i}" for i in range(len(args))]
            return "[" + ", ".join(f"<{n}>" for n in names) + "]"
    return f"<{key}>"


def _template(key: str, annotation: Any) -> str:
    """Flow YAML for a value of ``annotation``, its required fields as placeholders."""
    members = _members(annotation)
    if any(typing.get_origin(m) is list for m in members):
        return f"[{_template(key, _item(annotation, 0))}]"
    models = [m for m in members if _is_model(m)]
    if not models:
        return _placeholder(key, annotation)
    model = models[0]
    # The tag of a union member first: it says which member the placeholders belong to.
    tag = _tag(model) if len(models) > 1 else None
    parts = [f"{tag[0]}: {tag[1]}"] if tag is not None else []
    for name, info in model.model_fields.items():
        field_key = info.alias or name
        if info.is_required() and not (tag is not None and field_key == tag[0]):
            parts.append(f"{field_key}: {_placeholder(field_key, info.annotation)}")
    return "{" + ", ".join(parts) + "}"


def _give_whole(name: str, address: Address, annotation: Any, why: str) -> TargetError:
    path = _format(address)
    key = str(next((p for p in reversed(address) if isinstance(p, str)), "value"))
    return TargetError(
        f"unknown parameter {name!r}: {path} {why}; give it whole in the scenario or with "
        f"--set '{path}={_template(key, annotation)}'"
    )


def _opened(annotation: Any, name: str, address: Address) -> Any:
    """The data of the absent or null block at ``address``, switched on.

    Raises
    ------
    TargetError
        If it cannot be switched on by its defaults (required fields, an unset vector), with the
        ``--set`` that gives it whole; or if it is a single value, which has no fields.
    """
    members = _members(annotation)
    if any(typing.get_origin(m) is list for m in members):
        return []
    block = _switch_on(annotation)
    if block is not None:
        return block
    models = [m for m in members if _is_model(m)]
    if len(models) == 1:
        required = [
            info.alias or n for n, info in models[0].model_fields.items() if info.is_required()
        ]
        why = (
            f"is not set in this scenario, and {', '.join(required)} "
            f"{'has' if len(required) == 1 else 'have'} no default"
            if required
            else "is not set in this scenario, and its defaults are not a valid block"
        )
        raise _give_whole(name, address, annotation, why)
    if models or any(typing.get_origin(m) is tuple for m in members):
        raise _give_whole(name, address, annotation, "is not set in this scenario")
    raise TargetError(
        f"unknown parameter {name!r}: {_format(address)} is a single value, it has no fields"
    )


# -- resolving a name -------------------------------------------------------------------------


def _nearest(part: str | int, names: list[str]) -> str:
    close = difflib.get_close_matches(str(part), names, n=3, cutoff=0.6)
    return f"; nearest: {', '.join(close)}" if close else ""


def _elsewhere(annotation: Any, part: str | int) -> str:
    """Which other members of a tagged union have field ``part`` (``trajectory.radius`` on a
    square: the circle trajectory)."""
    others = []
    for model in _members(annotation):
        tag = _tag(model) if _is_model(model) else None
        if tag is not None and _field(model, part) is not None:
            others.append(str(tag[1]))
    if not others:
        return ""
    tag = _tag(next(m for m in _members(annotation) if _is_model(m)))
    assert tag is not None  # members above carry a tag, so the union is tagged: all of them do
    return f"; it is a field of {tag[0]} {', '.join(others)}"


def _no_field(name: str, where: str, part: str | int, annotation: Any, node: dict) -> TargetError:
    model = _model_of(annotation, node)
    names = _keys(model) if model is not None else sorted(node)
    top = where == "the scenario"
    candidates = names + (sorted(short_names()) if top else [])
    kind = ""
    if model is not None and (tag := _tag(model)) is not None and len(_members(annotation)) > 1:
        kind = f" ({tag[0]} {tag[1]})"
    return TargetError(
        f"unknown parameter {name!r}: {where}{kind} has no field {part!r}"
        f"{_nearest(part, candidates)}{_elsewhere(annotation, part)} "
        f"(valid there: {', '.join(names)}"
        + (f"; short names: {', '.join(sorted(short_names()))})" if top else ")")
    )


def _walk(data: Any, parts: list[str | int], name: str) -> Address:
    """Resolve ``parts`` against ``data`` and the schema; lists of named items accept names.

    Blocks on the way that are absent or null are looked into switched on (:func:`_opened`),
    without changing ``data``: :func:`set_path` switches them on when a value is written.
    """
    address: list[str | int] = []
    node = data
    annotation = Scenario
    for i, part in enumerate(parts):
        where = _format(tuple(address)) or "the scenario"
        if isinstance(node, dict):
            key, child_annotation = _child(annotation, node, part)
            model = _model_of(annotation, node)
            known = (
                _field(model, part) is not None
                if model is not None
                else key in node or _mapping_value(annotation) is not None
            )
            if not known:
                raise _no_field(name, where, part, annotation, node)
            address.append(key)
            child = node.get(key)
            if child is None and i < len(parts) - 1:
                child = _opened(child_annotation, name, tuple(address))
            node, annotation = child, child_annotation
        elif isinstance(node, list):
            if isinstance(part, int):
                if not 0 <= part < len(node):
                    raise _out_of_range(name, tuple(address), node, part, annotation)
                index = part
            else:
                names = [item.get("name") for item in node if isinstance(item, dict)]
                if part not in names:
                    raise TargetError(
                        f"unknown parameter {name!r}: {where} has no item named {part!r}"
                        f"{_nearest(part, [str(n) for n in names])} "
                        f"(valid there: {', '.join(map(str, names)) or 'indices'} "
                        f"or indices 0..{len(node) - 1})"
                    )
                index = names.index(part)
            address.append(index)
            node, annotation = node[index], _item(annotation, index)
        else:
            raise TargetError(
                f"unknown parameter {name!r}: {where} is a value ({node!r}), it has no field "
                f"{part!r}"
            )
    return tuple(address)


def _out_of_range(
    name: str, address: Address, node: list, index: int, annotation: Any
) -> TargetError:
    if not node:
        return _give_whole(name, address, annotation, f"is empty, it has no item {index}")
    return TargetError(
        f"unknown parameter {name!r}: {_format(address)} has {len(node)} item(s), index "
        f"{index} is out of range (valid: 0..{len(node) - 1})"
    )


def resolve_target(name: str, scenario: dict[str, Any]) -> Target:
    """Find where parameter ``name`` goes in the resolved scenario data.

    Parameters
    ----------
    name : str
        A short name (optionally with a sub-path, e.g. ``beta.z``) or a dotted path.
    scenario : dict
        The resolved scenario, :meth:`~quadsim.schema.Scenario.resolved`.

    Returns
    -------
    Target
        The addresses, with keys as in the file (``lambda``, not ``lam``). An address may run
        through a block that is off; :func:`set_path` switches it on.

    Raises
    ------
    TargetError
        If the name addresses nothing: the message names the nearest valid names at that level
        and all of them, or, for a block that cannot be switched on by its defaults, the
        ``--set`` that gives it whole.
    """
    parts = _split(name)
    head, rest = parts[0], parts[1:]
    fields = _controller_fields()
    if head in fields:
        types_, field = fields[str(head)]
        controllers = scenario.get("controllers", [])
        matches = [i for i, c in enumerate(controllers) if c.get("type") in types_]
        if not matches:
            present = ", ".join(f"{c.get('name')} ({c.get('type')})" for c in controllers)
            raise TargetError(
                f"parameter {name!r} applies to {'/'.join(types_)} controllers, but the scenario "
                f"has only: {present}"
            )
        addresses = tuple(_walk(scenario, ["controllers", i, field, *rest], name) for i in matches)
        return Target(name, addresses)
    if head in _FIELD_ALIASES:
        parts = [*_split(_FIELD_ALIASES[str(head)]), *rest]
    return Target(name, (_walk(scenario, parts, name),))


def set_path(data: Any, address: Address, value: Any) -> None:
    """Set ``data[address[0]][address[1]]... = value`` in place.

    A block on the way that is absent or null is switched on first (its defaults, with
    ``enabled: true`` if it has that switch), so the value lands in it as
    :func:`resolve_target` documents.
    """
    node = data
    for i, part in enumerate(address[:-1]):
        try:
            child = node[part]
        except KeyError:
            child = None
        if child is None:
            where = address[: i + 1]
            child = node[part] = _opened(_annotation_at(data, where), _format(address), where)
        node = child
    node[address[-1]] = value


def _unit_at(model: BaseModel, address: Address) -> str | None:
    """The innermost unit declared along ``address`` of a validated model (``lambda.z``: the
    channel field declares none, so ``lambda``'s)."""
    node: Any = model
    unit = None
    for part in address:
        if isinstance(node, BaseModel):
            fields = type(node).model_fields
            name = next((n for n, f in fields.items() if (f.alias or n) == part), part)
            if name not in fields:
                return unit
            unit = field_unit(fields[name]) or unit
            node = getattr(node, name)
        elif isinstance(node, list | tuple) and isinstance(part, int) and part < len(node):
            node = node[part]
        else:
            return unit
    return unit


def target_unit(name: str, scenario: Scenario) -> str | None:
    """The unit of parameter ``name`` of ``scenario``, as its schema field declares it.

    Parameters
    ----------
    name : str
        A short name or dotted path, as for :func:`resolve_target`.
    scenario : quadsim.schema.Scenario
        The validated scenario the parameter addresses (a sweep's base scenario).

    Returns
    -------
    str or None
        The unit (``"kg"``, ``"1/s"``, ``"-"``); the distinct units joined by " or " when the
        name reaches fields of several units; None when no field on the way declares one or the
        name addresses nothing.
    """
    try:
        target = resolve_target(name, scenario.resolved())
    except TargetError:
        return None
    units = list(dict.fromkeys(u for a in target.addresses if (u := _unit_at(scenario, a))))
    return " or ".join(units) if units else None
