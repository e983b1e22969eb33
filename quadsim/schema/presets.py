"""Named vehicle and controller presets shipped in ``configs/`` (package ``quadsim.configs``)."""

from __future__ import annotations

from functools import cache
from importlib import resources
from importlib.resources.abc import Traversable
from typing import Any

from ..foundation.errors import FieldProblem, ScenarioError
from ..foundation.files import load_yaml_file

PRESET_KINDS = ("vehicles", "controllers")


def _folder(kind: str) -> Traversable:
    """Where the shipped presets of one kind are."""
    return resources.files("quadsim.configs") / kind


@cache
def available(kind: str) -> tuple[str, ...]:
    """Names of the presets of one kind (``"vehicles"`` or ``"controllers"``), sorted."""
    return tuple(
        sorted(p.name[: -len(".yaml")] for p in _folder(kind).iterdir() if p.name.endswith(".yaml"))
    )


@cache
def _load(kind: str, name: str) -> dict[str, Any]:
    # The one reader, as for a scenario file: a preset with a key given twice, 010 or a byte
    # that is not UTF-8 is refused with a ScenarioError naming the preset file and the line.
    with resources.as_file(_folder(kind) / f"{name}.yaml") as path:
        source = f"{kind[:-1]} preset file {path}"
        try:
            data = load_yaml_file(path, ScenarioError)
        except ScenarioError as exc:
            raise ScenarioError(source, exc.problems) from None
    if not isinstance(data, dict):
        raise ScenarioError(source, [FieldProblem("", f"a {kind[:-1]} preset is a mapping")])
    return data


def load_preset(kind: str, name: str) -> dict[str, Any]:
    """A copy of the preset's mapping; ``KeyError`` naming the valid presets if unknown."""
    if kind not in PRESET_KINDS:
        raise ValueError(f"unknown preset kind {kind!r}")
    names = available(kind)
    if name not in names:
        raise KeyError(f"unknown {kind[:-1]} preset {name!r}; available: {', '.join(names)}")
    return dict(_load(kind, name))
