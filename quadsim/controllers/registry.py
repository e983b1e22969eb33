"""The controller registry: every controller type, declared once, looked up by its ``type``.

Built-in types register themselves when :mod:`quadsim.controllers` is imported; plugins are
found through the entry-point group ``quadsim.controllers`` (each entry point names a
:class:`~quadsim.controllers.base.Controller` subclass, or a module that registers its own).
Everything that depends on the set of controllers derives from here: the scenario schema's
discriminated union, the sweep short names, the memory estimate, the generated reference.
"""

from __future__ import annotations

import functools
import operator
from importlib import metadata
from typing import Annotated, Any

from pydantic import Field

from .base import Controller

__all__ = [
    "ENTRY_POINT_GROUP",
    "controller_types",
    "get",
    "on_register",
    "plugin_errors",
    "plugin_sources",
    "register",
    "spec_union",
    "sweep_names",
]

#: The entry-point group plugins register their controllers under.
ENTRY_POINT_GROUP = "quadsim.controllers"

_types: dict[str, type[Controller]] = {}
_plugins_loaded = False
_plugin_errors: dict[str, str] = {}
_plugin_sources: dict[str, str] = {}

_REQUIRED = ("type", "spec", "law")
_listeners: list = []


def on_register(callback) -> None:
    """Call ``callback()`` whenever a new type is registered (the schema rebuilds its union)."""
    _listeners.append(callback)


def register(cls: type[Controller]) -> type[Controller]:
    """Register a controller type (usable as a class decorator).

    Raises
    ------
    TypeError
        If the declaration lacks ``type``, ``spec`` or ``law``, or its spec's ``type`` field
        is not the literal tag.
    ValueError
        If another class already registered the same ``type``.
    """
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        raise TypeError(f"{cls!r} is not a quadsim.controllers.Controller subclass")
    missing = [name for name in _REQUIRED if not hasattr(cls, name)]
    if missing:
        raise TypeError(f"controller {cls.__name__} does not declare {', '.join(missing)}")
    field = cls.spec.model_fields.get("type")
    if field is None or getattr(field.annotation, "__args__", None) != (cls.type,):
        raise TypeError(
            f"controller {cls.__name__}: its spec needs the field type: Literal[{cls.type!r}]"
        )
    known = _types.get(cls.type)
    if known is not None and known is not cls:
        raise ValueError(
            f"controller type {cls.type!r} is registered twice: {known.__module__}."
            f"{known.__qualname__} and {cls.__module__}.{cls.__qualname__}"
        )
    _types[cls.type] = cls
    if known is None:
        for callback in _listeners:
            callback()
    return cls


def _load_plugins() -> None:
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    for entry in metadata.entry_points(group=ENTRY_POINT_GROUP):
        before = set(_types)
        try:
            loaded = entry.load()
            if isinstance(loaded, type) and issubclass(loaded, Controller):
                register(loaded)
        except Exception as error:  # a broken plugin must not break every other scenario
            _plugin_errors[entry.name] = f"{entry.value}: {type(error).__name__}: {error}"
            continue
        # Results name the distribution and version that computed them (the manifest's
        # provenance): a plugin's law is not part of quadsim's commit.
        dist = getattr(entry, "dist", None)
        source = f"{dist.name} {dist.version}" if dist is not None else entry.value
        for type_name in set(_types) - before:
            _plugin_sources[type_name] = source


def controller_types() -> dict[str, type[Controller]]:
    """Every registered controller type by its ``type`` tag (built-ins first, then plugins)."""
    _load_plugins()
    return dict(_types)


def get(type_name: str) -> type[Controller]:
    """The declaration of one controller type; ``KeyError`` naming the known types."""
    types = controller_types()
    if type_name not in types:
        known = ", ".join(types)
        broken = "".join(f"; plugin {n} failed to load ({e})" for n, e in _plugin_errors.items())
        raise KeyError(f"unknown controller type {type_name!r}; known: {known}{broken}")
    return types[type_name]


def plugin_errors() -> dict[str, str]:
    """Plugins of the entry-point group that failed to load, with the error."""
    _load_plugins()
    return dict(_plugin_errors)


def plugin_sources() -> dict[str, str]:
    """Controller types registered by plugins -> the distribution and version providing each."""
    _load_plugins()
    return dict(_plugin_sources)


def spec_union() -> Any:
    """The discriminated union of every registered spec, for the scenario schema."""
    specs = tuple(cls.spec for cls in controller_types().values())
    union = functools.reduce(operator.or_, specs)
    return Annotated[union, Field(discriminator="type")]


def sweep_names() -> dict[str, tuple[tuple[str, ...], str]]:
    """Short sweep names -> (controller types that have the field, the field's alias).

    A short name applies to every registered type that declares it, so ``kp`` reaches FBL and
    PID alike, ``beta`` every fractional sliding-mode type.
    """
    out: dict[str, tuple[list[str], str]] = {}
    for type_name, cls in controller_types().items():
        for short, field in cls.sweep_names.items():
            types, known_field = out.setdefault(short, ([], field))
            if known_field != field:
                raise ValueError(
                    f"sweep short name {short!r} means field {known_field!r} for "
                    f"{', '.join(types)} but {field!r} for {type_name}"
                )
            types.append(type_name)
    return {short: (tuple(types), field) for short, (types, field) in out.items()}
