"""Reading scenario files: YAML -> validated :class:`Scenario`, or one clear error.

:func:`read_text_file` and :func:`load_yaml_file` are the readers of every user file quadsim
takes (scenario, sweep and baseline files): they turn undecodable bytes, YAML syntax errors,
duplicate keys and absurd nesting into an :class:`~quadsim.errors.InputError` naming the file,
never into a traceback.
"""

from __future__ import annotations

import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, Tag, ValidationError

from ..errors import FieldProblem, InputError, ScenarioError
from .common import FieldValueError
from .scenario import Scenario

#: Deepest nesting of mappings and lists accepted in a scenario, sweep or baseline file. Real
#: files nest fewer than ten levels; the YAML and JSON parsers recurse once per level, so a
#: file nested hundreds of levels deep would exhaust Python's stack instead of being refused.
MAX_NESTING = 50


def read_text_file(
    path: str | Path, error: type[InputError] = ScenarioError, kind: str = "YAML"
) -> str:
    """The text of a UTF-8 file (a leading byte-order mark is allowed).

    Parameters
    ----------
    path : path
        The file.
    error : type of InputError
        Raised for a file that cannot be read or is not UTF-8 text.
    kind : str
        What the file should be, for the message (``"YAML"``, ``"JSON"``).

    Raises
    ------
    InputError
        Of type ``error``, naming the file and the first undecodable byte.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except IsADirectoryError:
        raise error(str(path), [FieldProblem("", "is a folder", f"a {kind} file")]) from None
    except OSError as exc:
        problem = FieldProblem("", f"cannot read file: {exc.strerror}", f"a readable {kind} file")
        raise error(str(path), [problem]) from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        offset = exc.start + len(raw) - len(exc.object)  # the decoder dropped a BOM, if any
        problem = (
            f"not a UTF-8 text file (byte 0x{raw[offset]:02x} at offset {offset}); "
            f"save it as UTF-8 {kind}"
        )
        raise error(str(path), [FieldProblem("", problem)]) from None
    nul = text.find("\x00")
    if nul >= 0:
        # Valid UTF-8 may hold NUL bytes, but no text file does: this is a binary file.
        problem = f"not a text file (NUL character at offset {nul}); give a UTF-8 {kind} file"
        raise error(str(path), [FieldProblem("", problem)])
    return text


class _StrictYAMLError(yaml.MarkedYAMLError):
    """Valid YAML that :class:`StrictLoader` refuses; ``allowed`` says what it accepts."""

    def __init__(self, problem: str, mark: Any, allowed: str):
        super().__init__(problem=problem, problem_mark=mark)
        self.allowed = allowed


class StrictLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses duplicate keys and nesting deeper than MAX_NESTING.

    PyYAML keeps the last of two equal keys silently, so ``beta:`` given twice would simulate
    a value the reader of the file may not see; and its composer recurses once per level.
    Keys merged in with ``<<: *anchor`` may still be overridden: that is what merging is for.
    """

    def __init__(self, stream: str):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        if not self.check_event(yaml.SequenceStartEvent, yaml.MappingStartEvent):
            return super().compose_node(parent, index)
        self._depth += 1
        try:
            if self._depth > MAX_NESTING:
                raise _StrictYAMLError(
                    f"nested more than {MAX_NESTING} levels deep (quadsim files need < 10)",
                    self.peek_event().start_mark,
                    f"at most {MAX_NESTING} levels of mappings and lists",
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, Any] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.setdefault(key, key_node)
                except TypeError:  # an unhashable key: the base class says so
                    continue
                if first is not key_node:
                    raise _StrictYAMLError(
                        f"duplicate key {key!r} (first at line {first.start_mark.line + 1}, "
                        f"again at line {key_node.start_mark.line + 1}); keep one of them",
                        key_node.start_mark,
                        "each key once per mapping",
                    )
        return super().construct_mapping(node, deep=deep)


def parse_yaml(text: str, source: str, error: type[InputError] = ScenarioError) -> Any:
    """Parse YAML text with :class:`StrictLoader`.

    Raises
    ------
    InputError
        Of type ``error``, naming ``source`` and the line of the problem.
    """
    try:
        return yaml.load(text, Loader=StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        if isinstance(exc, _StrictYAMLError):
            raise error(source, [FieldProblem(where, exc.problem, exc.allowed)]) from None
        problem = getattr(exc, "problem", None) or str(exc)
        raise error(
            source, [FieldProblem(where, f"YAML syntax error: {problem}", "valid YAML")]
        ) from None
    except RecursionError:  # e.g. a long chain of merge keys: deep in another way
        problem = f"nested too deeply (the limit is {MAX_NESTING} levels of mappings and lists)"
        raise error(source, [FieldProblem("", problem)]) from None


def load_yaml_file(path: str | Path, error: type[InputError] = ScenarioError) -> Any:
    """Read and parse a UTF-8 YAML file (see :func:`read_text_file` and :func:`parse_yaml`)."""
    return parse_yaml(read_text_file(path, error), str(path), error)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Raises
    ------
    ScenarioError
        Naming the file, each invalid field and what it accepts (unreadable or non-UTF-8
        files, YAML syntax errors, duplicate keys and too deep nesting included).
    """
    return scenario_from_dict(load_yaml_file(path), source=str(path))


def scenario_from_dict(data: Any, source: str = "<scenario>") -> Scenario:
    """Validate plain data (as parsed from YAML) into a :class:`Scenario`."""
    if not isinstance(data, dict):
        raise ScenarioError(
            source, [FieldProblem("", "the file must contain a mapping of scenario fields")]
        )
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(source, problems_from_validation(exc, Scenario)) from None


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
        if error["type"] == "union_tag_invalid":
            # The tag itself is the bad field; say which tags exist.
            tag_field = error["ctx"]["discriminator"].strip("'")
            message = f"unknown {tag_field} {error['ctx']['tag']!r}"
            if loc[:1] == ("controllers",):
                message += _plugin_hint()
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


def _plugin_hint() -> str:
    """Why a controller type may be unknown: a plugin that failed to load, or is missing."""
    from ..controllers.registry import ENTRY_POINT_GROUP, plugin_errors

    broken = plugin_errors()
    if broken:
        return "; plugin(s) failed to load: " + "; ".join(f"{n}: {e}" for n, e in broken.items())
    return f"; a plugin's type needs the plugin installed (entry-point group {ENTRY_POINT_GROUP})"


def _merge_channels(problems: list[FieldProblem]) -> list[FieldProblem]:
    """One problem for a per-channel field whose four channels failed alike (a bad scalar)."""
    from .common import CHANNELS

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
            found = getattr(meta, "discriminator", None)
            if found is not None:
                discriminator = found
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
        kind, fields, nxt = None, [], []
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
    from .common import CHANNELS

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
