"""The controller registry: every controller type, declared once, looked up by its ``type``.

Built-in types register themselves when :mod:`quadsim.controllers` is imported; plugins are
found through the entry-point group ``quadsim.controllers`` (each entry point names a
:class:`~quadsim.controllers.base.Controller` subclass, or a module that registers its own).
Everything that depends on the set of controllers derives from here: the scenario schema's
discriminated union, the sweep short names, the memory estimate, the generated reference.

Registration refuses a declaration that breaks the contract (:mod:`.checks`): in-process,
:func:`register` raises; a plugin is refused as a whole, whatever went wrong while loading it
(an exception at import, ``SystemExit`` included, a declaration problem, or its first-use
check on its default spec), with one warning line on stderr, and every other type keeps
working. A scenario that names a refused plugin's type is refused with the reason.
"""

from __future__ import annotations

import functools
import hashlib
import operator
import sys
from importlib import metadata
from pathlib import Path
from typing import Annotated, Any

from pydantic import Field

from ..foundation.jit import module_digest
from .base import Controller
from .checks import behaviour_problems, declaration_problems, sweep_name_problems

__all__ = [
    "ENTRY_POINT_GROUP",
    "DeclarationError",
    "NameClashError",
    "RESERVED_SHORT_NAMES",
    "SCENARIO_SHORT_NAMES",
    "controller_types",
    "get",
    "on_register",
    "plugin_errors",
    "plugin_sources",
    "refused_types",
    "register",
    "spec_union",
    "sweep_names",
    "sweep_names_of",
]

#: The entry-point group plugins register their controllers under.
ENTRY_POINT_GROUP = "quadsim.controllers"

#: Short names of single scenario fields (resolved by :mod:`quadsim.schema.targets`).
SCENARIO_SHORT_NAMES: dict[str, str] = {
    "mass": "plant.mass",
    "design_mass": "vehicle.mass",
    "mass_scale": "plant.mass_scale",
    "inertia_scale": "plant.inertia_scale",
    "drag_scale": "plant.drag_scale",
    "altitude": "trajectory.altitude",
}
#: Names no controller's sweep short name may take: a short name is resolved before a dotted
#: path, so it would capture ``--set duration=...``. The scenario's short names and top-level
#: keys (``tests/controllers/test_plugin_refusal.py`` keeps the keys in step with the schema).
RESERVED_SHORT_NAMES = frozenset(SCENARIO_SHORT_NAMES) | {
    "name", "description", "duration", "dt", "substeps", "seed", "vehicle", "plant",
    "trajectory", "wind", "disturbances", "initial", "controllers", "fractional", "backend",
    "metrics", "output", "envelope", "thrust_limit", "rotors", "sensors", "ground",
}  # fmt: skip


class DeclarationError(TypeError):
    """A declaration that breaks the controller contract."""


class NameClashError(ValueError):
    """A sweep short name that a scenario field or another type already means."""


_types: dict[str, type[Controller]] = {}
_plugins_loaded = False
_plugin_errors: dict[str, str] = {}
_refused_types: dict[str, str] = {}  # type of a refused plugin -> "<entry> (<dist>), refused: why"
_plugin_sources: dict[str, dict[str, str]] = {}
_listeners: list = []


def on_register(callback) -> None:
    """Call ``callback()`` whenever the set of types changes (the schema rebuilds its union)."""
    _listeners.append(callback)


def _notify() -> None:
    for callback in _listeners:
        callback()


def _short_names(exclude: str) -> dict[str, tuple[tuple[str, ...], str]]:
    return sweep_names_of({t: c for t, c in _types.items() if t != exclude})


def register(cls: type[Controller]) -> type[Controller]:
    """Register a controller type (usable as a class decorator).

    Raises
    ------
    TypeError
        If the declaration breaks the contract (:func:`.checks.declaration_problems`: no
        ``type``, ``spec`` or ``law``, a spec pydantic cannot build or without the literal
        ``type`` field, a field without a description or unit, ...).
    ValueError
        If another class already registered the same ``type``, or a sweep short name clashes
        with a scenario field's or means another field for a registered type.
    """
    problems = declaration_problems(cls)
    name = getattr(cls, "__qualname__", repr(cls))
    if isinstance(getattr(cls, "type", None), str):
        name = f"{name} (type {cls.type!r})"
    if problems:
        raise DeclarationError(f"controller {name}: {'; '.join(problems)}")
    known = _types.get(cls.type)
    if known is not None and known is not cls:
        raise ValueError(
            f"controller type {cls.type!r} is registered twice: {known.__module__}."
            f"{known.__qualname__} and {cls.__module__}.{cls.__qualname__}"
        )
    clashes = sweep_name_problems(cls, _short_names(cls.type), RESERVED_SHORT_NAMES)
    if clashes:
        raise NameClashError(f"controller {name}: {'; '.join(clashes)}")
    _types[cls.type] = cls
    if known is None:
        try:
            _notify()
        except Exception as error:
            del _types[cls.type]
            _notify()
            raise DeclarationError(
                f"controller {name}: its spec breaks the scenario schema: {error}"
            ) from error
    return cls


def _package_digest(module: str) -> str:
    """SHA-256 over the files of the loaded modules of ``module``'s top-level package, by
    module name: the digests recorded when ``@jit`` functions were defined (the code as
    imported), else the file read now (just after the import)."""
    top = module.split(".")[0]
    digest = hashlib.sha256()
    for name in sorted(n for n in list(sys.modules) if n == top or n.startswith(top + ".")):
        path = getattr(sys.modules.get(name), "__file__", None)
        if not path:
            continue
        recorded = module_digest(name)
        if recorded is None:
            try:
                recorded = hashlib.sha256(Path(path).read_bytes()).hexdigest()
            except OSError:
                continue
        digest.update(f"{name}:{recorded};".encode())
    return digest.hexdigest()


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _load_entry(entry: metadata.EntryPoint, declared: list[str]) -> None:
    """Load one plugin entry point, appending the type it declares to ``declared``."""
    loaded = entry.load()
    if isinstance(loaded, type) and issubclass(loaded, Controller):
        if isinstance(getattr(loaded, "type", None), str):
            declared.append(loaded.type)
        register(loaded)
    elif not isinstance(loaded, type(sys)):
        raise TypeError(
            f"names {loaded!r}, which is neither a Controller subclass nor a module that "
            "registers one"
        )


def _load_plugins() -> None:
    global _plugins_loaded
    if _plugins_loaded:
        return
    _plugins_loaded = True
    for entry in metadata.entry_points(group=ENTRY_POINT_GROUP):
        before = dict(_types)
        dist = getattr(entry, "dist", None)
        label = f"{dist.name} {dist.version}" if dist is not None else entry.value
        declared: list[str] = []
        try:
            _load_entry(entry, declared)
            new = [t for t in _types if t not in before]
            declared += new
            problems = [f"type {t!r}: {p}" for t in new for p in behaviour_problems(_types[t])]
            if problems:
                raise _Refused("; ".join(problems))
        except (Exception, SystemExit) as error:  # a broken plugin must not break the others
            if set(_types) != set(before):
                _types.clear()
                _types.update(before)
                _notify()
            if isinstance(error, _Refused | DeclarationError | NameClashError):
                reason = str(error)
            elif isinstance(error, SystemExit):
                reason = f"SystemExit({error.code!r}) while importing {entry.value}"
            else:
                reason = f"{type(error).__name__}: {error}"
            reason = _one_line(reason)
            _plugin_errors[entry.name] = f"{entry.value}: {reason}"
            for type_name in declared:
                if type_name not in before:
                    _refused_types[type_name] = f"{entry.name} ({label}), refused: {reason}"
            print(
                f"quadsim: controller plugin {entry.name!r} ({label}) refused: {reason}",
                file=sys.stderr,
                flush=True,
            )
            continue
        # Results name the distribution, version and source digest that computed them (the
        # manifest's provenance): a plugin's law is not part of quadsim's commit, and an
        # editable plugin keeps its version while its code changes.
        source = {
            "distribution": dist.name if dist is not None else entry.value,
            "version": dist.version if dist is not None else "",
            "source_sha256": _package_digest(entry.module),
        }
        for type_name in _types:
            if type_name not in before:
                _plugin_sources[type_name] = source


class _Refused(Exception):
    """A plugin that loaded but whose declaration fails its checks."""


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
    """Plugins of the entry-point group that were refused, with the reason."""
    _load_plugins()
    return dict(_plugin_errors)


def refused_types() -> dict[str, str]:
    """Types declared by refused plugins -> which plugin, and why it was refused."""
    _load_plugins()
    return dict(_refused_types)


def plugin_sources() -> dict[str, dict[str, str]]:
    """Controller types registered by plugins -> ``distribution``, ``version`` and
    ``source_sha256`` (a digest of the plugin package's modules as imported)."""
    _load_plugins()
    return {t: dict(s) for t, s in _plugin_sources.items()}


def spec_union() -> Any:
    """The discriminated union of every registered spec, for the scenario schema."""
    specs = tuple(cls.spec for cls in controller_types().values())
    union = functools.reduce(operator.or_, specs)
    return Annotated[union, Field(discriminator="type")]


def sweep_names_of(
    types: dict[str, type[Controller]],
) -> dict[str, tuple[tuple[str, ...], str]]:
    """The short sweep names of ``types`` (see :func:`sweep_names`)."""
    out: dict[str, tuple[list[str], str]] = {}
    for type_name, cls in types.items():
        for short, field in cls.sweep_names.items():
            names, known_field = out.setdefault(short, ([], field))
            if known_field != field:  # register() refuses this; a guard for edited classes
                raise ValueError(
                    f"sweep short name {short!r} means field {known_field!r} for "
                    f"{', '.join(names)} but {field!r} for {type_name}"
                )
            names.append(type_name)
    return {short: (tuple(names), field) for short, (names, field) in out.items()}


def sweep_names() -> dict[str, tuple[tuple[str, ...], str]]:
    """Short sweep names -> (controller types that have the field, the field's alias).

    A short name applies to every registered type that declares it, so ``kp`` reaches FBL and
    PID alike, ``beta`` every fractional sliding-mode type.
    """
    return sweep_names_of(controller_types())
