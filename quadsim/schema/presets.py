"""Named vehicle and controller presets shipped in ``configs/`` (package ``quadsim.configs``)."""

from __future__ import annotations

from functools import cache
from importlib import resources
from typing import Any

from ..foundation.files import parse_yaml

PRESET_KINDS = ("vehicles", "controllers")


@cache
def available(kind: str) -> tuple[str, ...]:
    """Names of the presets of one kind (``"vehicles"`` or ``"controllers"``), sorted."""
    folder = resources.files("quadsim.configs") / kind
    return tuple(
        sorted(p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml"))
    )


@cache
def _load(kind: str, name: str) -> dict[str, Any]:
    text = (resources.files("quadsim.configs") / kind / f"{name}.yaml").read_text("utf-8")
    # The strict loader: a preset with a key given twice is refused like a scenario file.
    data = parse_yaml(text, f"preset {kind}/{name}.yaml")
    if not isinstance(data, dict):
        raise ValueError(f"preset {kind}/{name}.yaml is not a mapping")
    return data


def load_preset(kind: str, name: str) -> dict[str, Any]:
    """A copy of the preset's mapping; ``KeyError`` naming the valid presets if unknown."""
    if kind not in PRESET_KINDS:
        raise ValueError(f"unknown preset kind {kind!r}")
    names = available(kind)
    if name not in names:
        raise KeyError(f"unknown {kind[:-1]} preset {name!r}; available: {', '.join(names)}")
    return dict(_load(kind, name))
