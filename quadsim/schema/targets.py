"""Where a sweep parameter's values go: short names and dotted paths into a resolved scenario.

A parameter is named either by a *short name* for a common target or by a *dotted path* into
the fully resolved scenario (:meth:`quadsim.schema.Scenario.resolved`):

- Controller short names come from the registry: each controller type declares its own
  (:attr:`quadsim.controllers.Controller.sweep_names`), and a short name applies to every
  controller of every type that declares it. ``beta`` is the fractional order of every
  FOSMC, robust and adaptive FOSMC on all four channels, ``beta.z`` only its altitude
  channel; ``lambda``, ``eta``, ``switching``, ``boundary_layer`` reach every sliding-mode
  type, ``kp``, ``kd``, ``ki`` FBL and PID. :func:`short_names` lists them all.
- ``mass`` is the plant mass (``plant.mass``), ``design_mass`` the design model's
  (``vehicle.mass``); ``mass_scale``, ``inertia_scale``, ``drag_scale`` the plant factors;
  ``altitude`` the trajectory's altitude.
- A dotted path addresses list items by index (``disturbances.0.magnitude`` or
  ``disturbances[0].magnitude``) and controllers also by name (``controllers.fosmc.beta.z``).

Values are written into a copy of the resolved scenario as plain data and the result is
validated by the schema, so a scalar given for a per-channel gain or a 3-vector is broadcast
exactly as in a scenario file, and out-of-range values are reported by the schema.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from ..controllers import sweep_names
from ..controllers.registry import SCENARIO_SHORT_NAMES

__all__ = ["Target", "TargetError", "resolve_target", "set_path", "short_names"]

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


def _walk(data: Any, parts: list[str | int], name: str) -> Address:
    """Resolve ``parts`` against ``data``; lists of named items accept names."""
    address: list[str | int] = []
    node = data
    for part in parts:
        where = _format(tuple(address)) or "the scenario"
        if isinstance(node, dict):
            if part not in node:
                raise TargetError(
                    f"unknown parameter {name!r}: {where} has no field {part!r} "
                    f"(valid there: {', '.join(sorted(node))}); "
                    f"short names: {', '.join(sorted(short_names()))}"
                )
            address.append(part)
            node = node[part]
        elif isinstance(node, list):
            if isinstance(part, int):
                if not 0 <= part < len(node):
                    raise TargetError(
                        f"unknown parameter {name!r}: {where} has {len(node)} item(s), "
                        f"index {part} is out of range"
                    )
                index = part
            else:
                names = [item.get("name") for item in node if isinstance(item, dict)]
                if part not in names:
                    raise TargetError(
                        f"unknown parameter {name!r}: {where} has no item named {part!r} "
                        f"(valid there: {', '.join(map(str, names)) or 'indices'} "
                        f"or indices 0..{len(node) - 1})"
                    )
                index = names.index(part)
            address.append(index)
            node = node[index]
        else:
            raise TargetError(
                f"unknown parameter {name!r}: {where} is a value ({node!r}), it has no field "
                f"{part!r}"
            )
    return tuple(address)


def resolve_target(name: str, scenario: dict[str, Any]) -> Target:
    """Find where parameter ``name`` goes in the resolved scenario data.

    Parameters
    ----------
    name : str
        A short name (optionally with a sub-path, e.g. ``beta.z``) or a dotted path.
    scenario : dict
        The resolved scenario, :meth:`~quadsim.schema.Scenario.resolved`.

    Raises
    ------
    TargetError
        If the name addresses nothing; the message lists the valid names at that level.
    """
    parts = _split(name)
    head, rest = parts[0], parts[1:]
    fields = _controller_fields()
    if head in fields:
        types, field = fields[str(head)]
        controllers = scenario.get("controllers", [])
        matches = [i for i, c in enumerate(controllers) if c.get("type") in types]
        if not matches:
            present = ", ".join(f"{c.get('name')} ({c.get('type')})" for c in controllers)
            raise TargetError(
                f"parameter {name!r} applies to {'/'.join(types)} controllers, but the scenario "
                f"has only: {present}"
            )
        addresses = tuple(_walk(scenario, ["controllers", i, field, *rest], name) for i in matches)
        return Target(name, addresses)
    if head in _FIELD_ALIASES:
        parts = [*_split(_FIELD_ALIASES[str(head)]), *rest]
    return Target(name, (_walk(scenario, parts, name),))


def set_path(data: Any, address: Address, value: Any) -> None:
    """Set ``data[address[0]][address[1]]... = value`` in place."""
    node = data
    for part in address[:-1]:
        node = node[part]
    node[address[-1]] = value
