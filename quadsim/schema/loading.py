"""Reading scenario files: YAML -> validated :class:`Scenario`, or one clear error."""

from __future__ import annotations

import types
import typing
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from ..errors import FieldProblem, ScenarioError
from .common import FieldValueError
from .scenario import Scenario


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Raises
    ------
    ScenarioError
        Naming the file, each invalid field and what it accepts (YAML syntax errors included).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError(
            str(path), [FieldProblem("", f"cannot read file: {exc.strerror}")]
        ) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ScenarioError(
            str(path), [FieldProblem(where, f"YAML syntax error: {problem}", "valid YAML")]
        ) from None
    return scenario_from_dict(data, source=str(path), folder=path.parent)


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
            problems.append(
                FieldProblem(
                    _dotted(model, loc + (tag_field,)),
                    f"unknown {tag_field} {error['ctx']['tag']!r}",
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
    tags = {i for i, part in enumerate(loc) if _is_tag(model, loc[:i], part)}
    out = ""
    for i, part in enumerate(loc):
        if i in tags:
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


def _walk(model: type[BaseModel], loc: tuple[Any, ...]):
    """Yield (owner model, field name) pairs along ``loc``; union tags in ``loc`` are skipped."""
    current: list[Any] = [model]
    for part in loc:
        nxt: list[Any] = []
        for ann in current:
            for cand in _candidates(ann):
                origin = typing.get_origin(cand)
                if isinstance(part, int) and origin in (list, tuple):
                    args = typing.get_args(cand)
                    nxt.extend(args[:1] if origin is list else args[part : part + 1] or args[:1])
                elif isinstance(cand, type) and issubclass(cand, BaseModel):
                    fields = cand.model_fields
                    by_alias = {f.alias: n for n, f in fields.items() if f.alias}
                    name = by_alias.get(part, part)
                    if name in fields:
                        yield cand, name
                        nxt.append(fields[name].annotation)
                    elif _tag_of(cand) == part:
                        nxt.append(cand)  # pydantic puts the discriminator's tag in loc
        current = nxt


def _is_tag(model: type[BaseModel], prefix: tuple[Any, ...], part: Any) -> bool:
    if not isinstance(part, str) or not prefix:
        return False
    owners = [owner.model_fields[name].annotation for owner, name in _walk(model, prefix)]
    if not owners:
        return False
    last = owners[-1]
    if isinstance(prefix[-1], int):  # an element of a list of tagged specs
        last = next((typing.get_args(c)[0] for c in _candidates(last) if typing.get_args(c)), last)
    return any(
        isinstance(c, type) and issubclass(c, BaseModel) and _tag_of(c) == part
        for c in _candidates(last)
    )


def _tag_of(model: type[BaseModel]) -> Any:
    for key in ("type", "kind"):
        field = model.model_fields.get(key)
        if field is not None and typing.get_origin(field.annotation) is typing.Literal:
            return typing.get_args(field.annotation)[0]
    return None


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
    if not loc:
        return model
    owner: Any = None
    for owner_model, name in _walk(model, loc):
        owner = owner_model.model_fields[name].annotation
    if owner is None:
        return None
    for cand in _candidates(owner):
        if isinstance(cand, type) and issubclass(cand, BaseModel):
            return cand
    # a discriminated union: the tag is the last element of loc
    for cand in _candidates(owner):
        if typing.get_origin(cand) is list:
            for inner in _candidates(typing.get_args(cand)[0]):
                if isinstance(inner, type) and issubclass(inner, BaseModel):
                    return inner
    return None


def _field_names(model: type[BaseModel]) -> list[str]:
    return [f.alias or n for n, f in model.model_fields.items()]
