"""The scenario reference (docs/scenario_reference.md), generated from the schema itself."""

from __future__ import annotations

import types
import typing
from typing import Any

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

from ..foundation.fields import field_unit
from .scenario import Scenario


def _from_plugin(annotation: Any) -> bool:
    # The reference documents quadsim itself: what it is must not depend on which plugins
    # happen to be installed (their controller specs join the scenario's union at import).
    return (
        isinstance(annotation, type)
        and issubclass(annotation, BaseModel)
        and annotation.__module__.partition(".")[0] != "quadsim"
    )


def _type_name(annotation: Any) -> str:
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return _type_name(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if not _from_plugin(a)]
        return " | ".join(_type_name(a) for a in args)
    if origin is typing.Literal:
        return " | ".join(repr(a) for a in typing.get_args(annotation))
    if origin in (list, tuple):
        items = typing.get_args(annotation)
        inner = ", ".join(_type_name(a) for a in items if a is not Ellipsis)
        return f"{origin.__name__}[{inner}]"
    if isinstance(annotation, type):
        if issubclass(annotation, BaseModel):
            return annotation.__name__
        return {"NoneType": "null"}.get(annotation.__name__, annotation.__name__)
    return str(annotation)


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    origin = typing.get_origin(annotation)
    if origin is not None:
        return [m for a in typing.get_args(annotation) for m in _models_in(a)]
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [] if _from_plugin(annotation) else [annotation]
    return []


def _default(field: Any) -> str:
    if field.default is not PydanticUndefined:
        value = field.default
    elif field.default_factory is not None:
        value = field.default_factory()
    else:
        return "**required**"
    if isinstance(value, BaseModel):
        return "(defaults)"
    return f"`{value!r}`"


def reference_markdown() -> str:
    """Markdown tables of every model reachable from :class:`Scenario`.

    Controller specs of installed plugins are left out: the reference describes quadsim.
    """
    lines = [
        "# Scenario reference",
        "",
        "Generated from the schema by `quadsim.schema.reference.reference_markdown()`; a test",
        "keeps this file in step with the code. Per-channel fields take a scalar (all four",
        "channels) or a mapping `{z, roll, pitch, yaw}`; 3-vectors of drag take a scalar too.",
        "`vehicle` and each controller entry may be a preset name or `{preset: NAME, ...}`",
        "with overrides (presets live in `configs/`). The unit column is each field's declared",
        "unit (`quadsim.foundation.fields.field_unit`), the one figures and reports show.",
        "",
    ]
    seen: set[type[BaseModel]] = set()
    queue: list[type[BaseModel]] = [Scenario]
    while queue:
        model = queue.pop(0)
        if model in seen:
            continue
        seen.add(model)
        doc = (model.__doc__ or "").strip().splitlines()[0] if model.__doc__ else ""
        lines += [f"## {model.__name__}", "", doc, ""]
        lines.append("| field | type | unit | default | description |")
        lines.append("|---|---|---|---|---|")
        for name, field in model.model_fields.items():
            key = field.alias or name
            # Brackets escaped: "[0, limit] [N]" would read as a Markdown reference link.
            desc = (field.description or "").replace("|", "\\|").replace("[", "\\[")
            type_name = _type_name(field.annotation).replace("|", "\\|")
            unit = (field_unit(field) or "").replace("|", "\\|")
            lines.append(f"| `{key}` | {type_name} | {unit} | {_default(field)} | {desc} |")
            queue.extend(m for m in _models_in(field.annotation) if m not in seen)
        lines.append("")
    return "\n".join(lines)
