"""Reading scenario files: YAML -> validated :class:`Scenario`, or one clear error.

The file itself is read by :mod:`quadsim.foundation.files` (UTF-8, duplicate keys, nesting depth).
"""

from __future__ import annotations

import types
import typing
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, Tag, ValidationError

from ..foundation.allocator import paused_collector
from ..foundation.errors import FieldProblem, InputError, ScenarioError
from ..foundation.fields import FieldValueError
from ..foundation.files import load_yaml_file
from .scenario import Scenario


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Raises
    ------
    ScenarioError
        Naming the file, each invalid field and what it accepts (unreadable or non-UTF-8
        files, YAML syntax errors, duplicate keys and too deep nesting included).
    """
    path = Path(path)
    return scenario_from_dict(load_yaml_file(path), source=str(path), folder=path.parent)


def scenario_from_dict(
    data: Any, source: str = "<scenario>", folder: str | Path | None = None
) -> Scenario:
    """Validate plain data (as parsed from YAML) into a :class:`Scenario`.

    ``folder`` is where controller presets given as file paths are looked up (the scenario
    file's folder; default the working directory).
    """
    if not isinstance(data, dict):
        raise ScenarioError(
            source, [FieldProblem("", "the file must contain a mapping of scenario fields")]
        )
    try:
        return Scenario.model_validate(data, context={"folder": folder})
    except ValidationError as exc:
        raise ScenarioError(source, problems_from_validation(exc, Scenario)) from None


def scenarios_from_dicts(
    items: Iterable[Any], source: str = "<scenario>", folder: str | Path | None = None
) -> list[Scenario]:
    """:func:`scenario_from_dict` of each item, with Python's cyclic garbage collector paused
    while they are made.

    A scenario is a few dozen container objects; a loop that keeps thousands of them makes
    the collector scan the growing heap again and again (about half the time of building
    4096). Everything made here is kept (the scenarios; the validation's temporaries are freed
    by reference counting as usual), so pausing the collector delays nothing it would free.
    An error names the item: ``<source>[i]``. The scenarios go to the collector's oldest
    generation as they are returned (:func:`~quadsim.foundation.allocator.paused_collector`
    with ``kept=True``), not through two scans of the younger ones.
    """
    with paused_collector(kept=True):
        return [scenario_from_dict(data, f"{source}[{i}]", folder) for i, data in enumerate(items)]


def problems_from_validation(exc: ValidationError, model: type[BaseModel]) -> list[FieldProblem]:
    """Turn pydantic's errors into :class:`FieldProblem` with the field's allowed values."""
    problems = []
    for error in exc.errors(include_url=False):
        loc = tuple(error["loc"])
        message = error["msg"].removeprefix("Value error, ")
        cause = error.get("ctx", {}).get("error")
        if isinstance(cause, FieldValueError):
            # A cross-field check names the field it blames, relative to the failing model.
            loc += cause.field
        if isinstance(cause, InputError):
            # A file read while validating (a preset file): its own problems, under the field.
            where = _dotted(model, loc)
            problems += [
                FieldProblem(where, f"{cause.source}{at}: {p.problem}", p.allowed)
                for p in cause.problems
                for at in [f", {p.location}" if p.location else ""]
            ]
            continue
        if error["type"] == "union_tag_invalid":
            # The tag itself is the bad field; say which tags exist.
            tag_field = error["ctx"]["discriminator"].strip("'")
            message = f"unknown {tag_field} {error['ctx']['tag']!r}"
            if loc[:1] == ("controllers",):
                message += _plugin_hint(str(error["ctx"]["tag"]))
            problems.append(
                FieldProblem(
                    _dotted(model, loc + (tag_field,)),
                    message,
                    f"{tag_field} one of {error['ctx']['expected_tags']}",
                )
            )
            continue
        if error["type"] == "extra_forbidden":
            parent = _field_owner(model, loc[:-1])
            known = sorted(_field_names(parent)) if parent is not None else []
            message = f"unknown key {loc[-1]!r}"
            allowed = f"keys {', '.join(known)}" if known else ""
        else:
            if (
                "input" in error
                and error["type"] not in ("missing",)
                and _is_scalar(error["input"])
            ):
                message = f"{message} (got {error['input']!r})"
            allowed = _field_description(model, loc)
        problems.append(FieldProblem(_dotted(model, loc), message, allowed))
    return _merge_channels(problems)


def _plugin_hint(type_name: str) -> str:
    """Why a controller type may be unknown: its plugin was refused, a plugin that failed to
    import may provide it, or its plugin is missing."""
    from ..controllers.registry import ENTRY_POINT_GROUP, plugin_errors, refused_types

    refused = refused_types().get(type_name)
    if refused is not None:
        return f"; it is the type of plugin {refused}"
    broken = {n: e for n, e in plugin_errors().items()
              if n not in {r.split(" ", 1)[0] for r in refused_types().values()}}  # fmt: skip
    if broken:
        return "; plugin(s) failed to load: " + "; ".join(f"{n}: {e}" for n, e in broken.items())
    return f"; a plugin's type needs the plugin installed (entry-point group {ENTRY_POINT_GROUP})"


def _merge_channels(problems: list[FieldProblem]) -> list[FieldProblem]:
    """One problem for a per-channel field whose four channels failed alike (a bad scalar)."""
    from ..foundation.fields import CHANNELS

    out: list[FieldProblem] = []
    for p in problems:
        parent, _, leaf = p.location.rpartition(".")
        if leaf in CHANNELS and out:
            prev = out[-1]
            if prev.location == parent and prev.problem == p.problem:
                continue
            if prev.location == f"{parent}.{CHANNELS[0]}" and prev.problem == p.problem:
                out[-1] = FieldProblem(parent, prev.problem, prev.allowed.split("; ")[0])
                continue
        out.append(p)
    return out


def _is_scalar(value: Any) -> bool:
    return isinstance(value, str | int | float | bool) or value is None


def _dotted(model: type[BaseModel], loc: tuple[Any, ...]) -> str:
    """``loc`` as ``a.b[0].c``, without the union tags pydantic inserts into it."""
    out = ""
    for part, step in zip(loc, _trace(model, loc), strict=True):
        if step.kind == "tag":
            continue
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def _candidates(annotation: Any) -> list[Any]:
    """The concrete types an annotation may hold (unwrapping Annotated, Optional, unions)."""
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return _candidates(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType):
        return [c for a in typing.get_args(annotation) for c in _candidates(a)]
    return [annotation]


def _tagged_members(annotation: Any, discriminator: Any = None) -> dict[Any, type[BaseModel]]:
    """Tag -> member model of a discriminated union; empty for any other annotation.

    The discriminator is that of ``Field(discriminator=...)``, given on the field
    (``discriminator``) or in ``Annotated`` metadata around the union. A member's tags are its
    ``pydantic.Tag`` or the values of its ``Literal`` discriminator field. Only the union's own
    definition is read, so unions built at run time (e.g. from a registry) work alike.
    """
    if typing.get_origin(annotation) is typing.Annotated:
        inner, *metadata = typing.get_args(annotation)
        for meta in metadata:
            given = getattr(meta, "discriminator", None)
            if given is not None:
                discriminator = given
        return _tagged_members(inner, discriminator)
    if typing.get_origin(annotation) not in (typing.Union, types.UnionType):
        return {}
    if discriminator is None:  # e.g. Optional[a discriminated union]: look inside
        found: dict[Any, type[BaseModel]] = {}
        for member in typing.get_args(annotation):
            found.update(_tagged_members(member))
        return found
    # A pydantic.Discriminator holds a field name or a function (then members carry a Tag).
    key = getattr(discriminator, "discriminator", discriminator)
    members: dict[Any, type[BaseModel]] = {}
    for member in typing.get_args(annotation):
        tag = None
        if typing.get_origin(member) is typing.Annotated:
            member, *metadata = typing.get_args(member)
            tag = next((m.tag for m in metadata if isinstance(m, Tag)), None)
        if not (isinstance(member, type) and issubclass(member, BaseModel)):
            continue
        if tag is not None:
            members[tag] = member
            continue
        fields = member.model_fields.items()
        field = next((f for n, f in fields if isinstance(key, str) and key in (n, f.alias)), None)
        if field is not None and typing.get_origin(field.annotation) is typing.Literal:
            members.update(dict.fromkeys(typing.get_args(field.annotation), member))
    return members


@dataclass(frozen=True)
class _Step:
    """What one part of an error location is in the schema, and where it leads."""

    kind: str | None  # "field", "index", "tag" (of a discriminated union) or None (unknown)
    fields: tuple[tuple[type[BaseModel], str], ...]  # (owner model, field name) for a field
    leads_to: tuple[tuple[Any, Any], ...]  # (annotation, discriminator) at this part


def _trace(model: type[BaseModel], loc: tuple[Any, ...]) -> list[_Step]:
    """One :class:`_Step` per part of ``loc``, following fields, list items and union tags."""
    current: list[tuple[Any, Any]] = [(model, None)]
    steps = []
    for part in loc:
        kind: str | None = None
        fields: list[tuple[type[BaseModel], str]] = []
        nxt: list[tuple[Any, Any]] = []
        for annotation, discriminator in current:
            members = _tagged_members(annotation, discriminator)
            if members:
                # pydantic puts the tag of the member it validated against into the location:
                # following it gives that member's fields, not those of the union's first one.
                if isinstance(part, str | int) and part in members:
                    kind = "tag"
                    nxt.append((members[part], None))
                continue
            for cand in _candidates(annotation):
                origin = typing.get_origin(cand)
                if isinstance(part, int) and origin in (list, tuple):
                    args = typing.get_args(cand)
                    if origin is tuple and Ellipsis not in args:
                        args = args[part : part + 1] or args[:1]
                    kind = "index"
                    nxt.extend((a, None) for a in args[:1])
                elif isinstance(cand, type) and issubclass(cand, BaseModel):
                    by_alias = {f.alias: n for n, f in cand.model_fields.items() if f.alias}
                    name = by_alias.get(part, part)
                    if name in cand.model_fields:
                        info = cand.model_fields[name]
                        kind = "field"
                        fields.append((cand, name))
                        nxt.append((info.annotation, info.discriminator))
        steps.append(_Step(kind, tuple(fields), tuple(nxt)))
        current = nxt
    return steps


def _walk(model: type[BaseModel], loc: tuple[Any, ...]):
    """Yield (owner model, field name) pairs along ``loc``; union tags in ``loc`` are skipped."""
    for step in _trace(model, loc):
        yield from step.fields


def _field_description(model: type[BaseModel], loc: tuple[Any, ...]) -> str:
    from ..foundation.fields import CHANNELS

    path = [owner.model_fields[name] for owner, name in _walk(model, loc)]
    if not path:
        return ""
    if loc and loc[-1] in CHANNELS and len(path) >= 2:
        # The channel's own text says only which channel; its parent says what the value is.
        return f"{path[-2].description}; {path[-1].description}"
    return path[-1].description or ""


def _field_owner(model: type[BaseModel], loc: tuple[Any, ...]) -> type[BaseModel] | None:
    """The model at ``loc`` (for a union member, the one its tag in ``loc`` selects)."""
    if not loc:
        return model
    for annotation, _ in _trace(model, loc)[-1].leads_to:
        for cand in _candidates(annotation):
            if isinstance(cand, type) and issubclass(cand, BaseModel):
                return cand
    return None


def _field_names(model: type[BaseModel]) -> list[str]:
    return [f.alias or n for n, f in model.model_fields.items()]
