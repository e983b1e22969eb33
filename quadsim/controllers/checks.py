"""What a controller declaration must satisfy before it joins the registry.

Two kinds of checks, each returning a list of problems (plain sentences, empty if none):

:func:`declaration_problems`
    The declaration as written, without running any of it: the ``type`` tag, the spec (a
    :class:`~quadsim.controllers.base.ControllerSpecBase` that pydantic can build, with the
    literal ``type`` field and a description, with its unit, on every field), the sizes and
    names, and the sweep short names (each a field of the spec, none taken by a scenario field
    or meaning another field for a type registered before). The registry runs them on every
    type it registers, built-in or plugin; they cost microseconds per field.
:func:`behaviour_problems`
    The declaration run on a spec made of its defaults and the paper's 2 kg design model
    (:data:`CHECK_DESIGN`): ``params`` rows of the width of the type's
    :class:`~quadsim.controllers.base.ParamLayout`, ``init`` and ``fractional_orders`` of the
    declared shapes, and the law's first-use check (:mod:`.dry_run`). The registry runs them
    on plugins as it loads them; a spec without defaults for every field is checked the same
    way when it first runs.

:mod:`quadsim.testing` runs both, and more, on any registered type (plugins' own tests).
"""

from __future__ import annotations

import re
import types
import typing
from collections.abc import Iterable, Mapping
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ValidationError

from ..foundation.errors import ControllerError
from ..foundation.fields import _Channels
from ..plant.model import VehicleParams
from .base import STANDARD_DIAGNOSTICS, Controller, ControllerSpecBase, ParamLayout
from .dry_run import check_law

__all__ = [
    "CHECK_DESIGN",
    "CHECK_DT",
    "TYPE_PATTERN",
    "UNIT",
    "behaviour_problems",
    "declaration_problems",
    "default_spec",
    "sweep_name_problems",
    "undocumented_fields",
]

#: A unit in a field's description: anything in brackets (``[1/s]``, ``[-]``), or the words.
UNIT = re.compile(r"\[[^\]]+\]|\bunitless\b|\bdimensionless\b")
#: Controller type tags: lower-case letters, digits and _ (they are YAML tags and table values).
TYPE_PATTERN = re.compile(r"^[a-z][a-z0-9_]*$")
#: The design model of :func:`behaviour_problems`: the paper's 2 kg airframe
#: (``configs/vehicles/paper_2kg.yaml``).
CHECK_DESIGN = VehicleParams.single(
    mass=2.0, inertia=(1.2416, 1.2416, 2.4832), drag=(0.01,) * 3, rot_drag=(0.012,) * 3,
    gravity=9.8,
)  # fmt: skip
#: Sample time of :func:`behaviour_problems` [s].
CHECK_DT = 0.001


def _strip(annotation: Any) -> Any:
    """The type inside ``Annotated[...]`` and ``Optional[...]``."""
    while True:
        origin = typing.get_origin(annotation)
        if origin is typing.Annotated:
            annotation = typing.get_args(annotation)[0]
            continue
        if origin in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(annotation) if a is not type(None)]
            if len(args) == 1:
                annotation = args[0]
                continue
        return annotation


def _numeric(annotation: Any) -> bool:
    """A float, an int, a per-channel gain or a tuple of them: a quantity with a unit."""
    annotation = _strip(annotation)
    if annotation in (float, int):
        return True
    if isinstance(annotation, type) and issubclass(annotation, _Channels):
        return True
    if typing.get_origin(annotation) is tuple:
        return all(_numeric(a) for a in typing.get_args(annotation))
    return False


def undocumented_fields(model: type[BaseModel], path: str) -> list[str]:
    """Fields of ``model`` (and its nested models) without a description, and quantities
    whose description names no unit (:data:`UNIT`)."""
    problems = []
    for name, field in model.model_fields.items():
        where = f"{path}.{field.alias or name}"
        annotation = _strip(field.annotation)
        description = field.description or ""
        if not description.strip():
            problems.append(f"field {where} has no description")
        elif _numeric(annotation) and not UNIT.search(description):
            problems.append(
                f"field {where} names no unit in its description {description!r} "
                "(write it in brackets, e.g. [1/s], or [-] for a pure number)"
            )
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            if not issubclass(annotation, _Channels):
                problems += undocumented_fields(annotation, where)
    return problems


def _first_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return f"{type(error).__name__}: {text[0] if text else ''}".rstrip(": ")


def _spec_problems(cls: type[Controller]) -> list[str]:
    spec = cls.spec
    if not (isinstance(spec, type) and issubclass(spec, ControllerSpecBase)):
        return [f"spec {spec!r} is not a ControllerSpecBase subclass"]
    name = spec.__name__
    if not spec.__pydantic_complete__:
        try:
            spec.model_rebuild(raise_errors=True)
        except Exception as error:  # pydantic's errors for an annotation it cannot resolve
            return [f"spec {name} cannot be built by pydantic ({_first_line(error)})"]
    field = spec.model_fields.get("type")
    if (
        field is None
        or typing.get_origin(field.annotation) is not Literal
        or (typing.get_args(field.annotation) != (cls.type,))
    ):
        return [f"spec {name} needs the field type: Literal[{cls.type!r}]"]
    return undocumented_fields(spec, cls.type)


def sweep_name_problems(
    cls: type[Controller],
    known: Mapping[str, tuple[tuple[str, ...], str]],
    reserved: Iterable[str],
) -> list[str]:
    """Problems of the sweep short names of ``cls``.

    Parameters
    ----------
    known : mapping
        The short names of the types registered before: name -> (types, field alias).
    reserved : iterable of str
        Short names of scenario fields (``mass``, ...).
    """
    problems = []
    if not isinstance(cls.sweep_names, dict):
        return ["sweep_names must be a dict of short name -> spec field"]
    aliases = {f.alias or n for n, f in cls.spec.model_fields.items()}
    reserved = set(reserved)
    for short, field in cls.sweep_names.items():
        if not (isinstance(short, str) and isinstance(field, str)):
            problems.append(f"sweep name {short!r}: names and fields must be strings")
        elif field not in aliases:
            problems.append(f"sweep name {short!r} names {field!r}, which is no field of the spec")
        elif short in reserved:
            problems.append(f"sweep name {short!r} is a scenario field's short name")
        elif short in known and known[short][1] != field:
            types_, other = known[short]
            problems.append(
                f"sweep name {short!r} means {field!r} here but {other!r} for "
                f"{', '.join(types_)}; choose another short name"
            )
    return problems


def declaration_problems(cls: type[Controller]) -> list[str]:
    """Problems of a declaration as written (see the module docstring); nothing is run."""
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        return [f"{cls!r} is not a quadsim.controllers.Controller subclass"]
    missing = [name for name in ("type", "spec", "law") if not hasattr(cls, name)]
    if missing:
        return [f"{cls.__qualname__} does not declare {', '.join(missing)}"]
    if not (isinstance(cls.type, str) and TYPE_PATTERN.match(cls.type)):
        return [f"type {cls.type!r} must be lower-case letters, digits and _"]
    problems = _spec_problems(cls)
    for name in ("state_size", "n_fractional"):
        value = getattr(cls, name)
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= 0):
            problems.append(f"{name} must be an int >= 0, not {value!r}")
    diagnostics = cls.diagnostics
    if not (isinstance(diagnostics, tuple) and all(isinstance(d, str) for d in diagnostics)):
        problems.append("diagnostics must be a tuple of names")
    else:
        if len(set(diagnostics)) != len(diagnostics):
            problems.append(f"diagnostics {diagnostics} name one signal twice")
        taken = sorted(set(diagnostics) & set(STANDARD_DIAGNOSTICS))
        if taken:
            problems.append(f"diagnostics {taken} are names the cascade records for every type")
    if cls.layout is not None and not isinstance(cls.layout, ParamLayout):
        problems.append(f"layout must be a ParamLayout, not {cls.layout!r}")
    if not callable(getattr(cls.law, "py_func", None)):
        problems.append("law must be decorated with quadsim.jit.jit")
    return problems


def default_spec(cls: type[Controller]) -> ControllerSpecBase | None:
    """The spec made of the defaults of every field, or None if some field has none."""
    try:
        return cls.spec.model_validate({"type": cls.type})
    except ValidationError:
        return None


def _layouts(cls: type[Controller]) -> list[ParamLayout]:
    """The declared layout, else every ParamLayout among the globals of the law's module."""
    if cls.layout is not None:
        return [cls.layout]
    law = getattr(cls.law, "py_func", cls.law)
    return [v for v in getattr(law, "__globals__", {}).values() if isinstance(v, ParamLayout)]


def behaviour_problems(cls: type[Controller], spec: ControllerSpecBase | None = None) -> list[str]:
    """Problems of the declaration run on ``spec`` (default: :func:`default_spec`; no problems
    if that is None) and :data:`CHECK_DESIGN`; see the module docstring."""
    spec = spec if spec is not None else default_spec(cls)
    if spec is None:
        return []
    design = CHECK_DESIGN
    try:
        params = np.asarray(cls.params([spec, spec], design.take(np.array([0, 0])), CHECK_DT))
    except Exception as error:
        return [f"params() raised {_first_line(error)}"]
    if params.ndim != 2 or params.shape[0] != 2 or params.dtype.kind not in "fiu":
        return [f"params() of 2 lanes returned {params.dtype} of shape {params.shape}: "
                "it must be a float array, one row per lane"]  # fmt: skip
    params = params.astype(float)
    layouts = _layouts(cls)
    if layouts and all(layout.size != params.shape[1] for layout in layouts):
        sizes = " or ".join(str(layout.size) for layout in layouts)
        return [f"params() returns rows of {params.shape[1]} floats, but its ParamLayout has "
                f"{sizes}"]  # fmt: skip
    try:
        orders = cls.fractional_orders(params)
    except Exception as error:
        return [f"fractional_orders() raised {_first_line(error)}"]
    if len(orders) != cls.n_fractional:
        return [f"fractional_orders() returned {len(orders)} operators, n_fractional = "
                f"{cls.n_fractional}"]  # fmt: skip
    for i, order in enumerate(orders):
        order = np.asarray(order)
        if order.shape != (2, 4) or not np.all(np.abs(order) <= 1):
            return [f"fractional_orders()[{i}] must be (lanes, 4) orders in [-1, 1], got "
                    f"shape {order.shape}"]  # fmt: skip
    try:
        check_law(cls, params, design.take(np.array([0, 0])), CHECK_DT)
    except ControllerError as error:
        return [error.problems[0].format()]
    except Exception as error:
        return [f"init() raised {_first_line(error)}"]
    return []
