"""``--set PATH=VALUE``: change a scenario from the command line without editing its file.

A path is written in the target grammar of sweeps (:mod:`quadsim.schema.targets`): a short name
(``mass``, ``beta``, ``beta.z``, ``kp``, ...) or a dotted path into the resolved scenario
(``plant.mass``, ``controllers.fosmc.beta``, ``disturbances[0].magnitude``). The value is read
as YAML by the one reader, :mod:`quadsim.foundation.files` (``3.5``, ``1e-2``, ``[1, 0, 0]``,
``tanh``, ``true``, ``{intensity: severe}``; YAML 1.2 numbers, so ``010`` is ten). The overrides
are written into a copy of the resolved scenario in the order given, and the result is
validated by the schema exactly like a file, so a rejected value is reported with the field,
the problem and what is allowed.

A field of a block that is off (``sensors.delay``, ``rotors.max_speed``) switches the block on
with its defaults plus that field, as for sweeps and tuning (:mod:`quadsim.schema.targets`); a
whole block is written as given: ``--set 'wind.turbulence={intensity: moderate}'``.

Sweeps and tuning runs apply their ``--set`` items to the base scenario the same way, before
the points or members are built. What each item changed is recorded (:meth:`Override.record`)
in the manifest and as comment lines heading a written scenario (:func:`header_lines`); a
resume compares those changes (:func:`effects`), and a parameter that the sweep or the tuning
run also sets is refused (:func:`conflicts`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ..foundation.errors import FieldProblem, ScenarioError
from ..foundation.files import check_text, parse_yaml
from . import Scenario, scenario_from_dict
from .targets import TargetError, resolve_target, set_path

__all__ = [
    "Override",
    "apply_overrides",
    "conflicts",
    "describe",
    "effects",
    "header_lines",
    "parse_override",
]


@dataclass(frozen=True)
class Override:
    """One ``--set``: as written, the value read, and the addresses it changed."""

    text: str
    path: str
    value: Any
    addresses: tuple[str, ...]
    #: The same addresses as keys into the resolved scenario's data.
    keys: tuple[tuple[str | int, ...], ...] = ()

    def record(self) -> dict[str, Any]:
        """What the manifest stores."""
        return {"set": self.text, "value": self.value, "addresses": list(self.addresses)}


def effects(overrides: Sequence[Override | dict[str, Any]]) -> list[dict[str, Any]]:
    """What ``--set`` items change, whatever names they were written with.

    ``mass=3.5`` and ``plant.mass=3.5`` have the same effect: a resume compares effects, and
    the fingerprints of sweeps and tuning runs include them. Takes :class:`Override` objects
    or their :meth:`~Override.record` (as a manifest stores them).
    """
    records = [o.record() if isinstance(o, Override) else o for o in overrides]
    return [{"addresses": list(r["addresses"]), "value": r["value"]} for r in records]


def describe(overrides: Sequence[Override | dict[str, Any]]) -> str:
    """``--set a=1 --set b=2`` (or ``no --set``), for messages."""
    records = [o.record() if isinstance(o, Override) else o for o in overrides]
    return " ".join(f"--set {r['set']}" for r in records) or "no --set"


def header_lines(overrides: Sequence[Override | dict[str, Any]]) -> list[str]:
    """``# --set PATH=VALUE  ->  addresses`` for each item: the head of a written scenario."""
    records = [o.record() if isinstance(o, Override) else o for o in overrides]
    return [f"# --set {r['set']}  ->  {', '.join(r['addresses'])}" for r in records]


def _touches(key: tuple[str | int, ...], value: Any, other: tuple[str | int, ...]) -> bool:
    """Whether setting ``value`` at ``key`` sets the field at ``other`` too.

    It does if ``other`` is ``key`` or contains it, and if ``other`` lies below ``key`` and
    ``value`` reaches it: through keys (or indices) the value holds, or a scalar set for a whole
    block (``beta=0.7`` sets ``beta.z``). A block set as a mapping leaves what it does not name
    to the defaults, so ``wind.turbulence={intensity: severe}`` does not set
    ``wind.turbulence.w20``.
    """
    n = min(len(key), len(other))
    if key[:n] != other[:n]:
        return False
    node = value
    for part in other[len(key) :]:
        if isinstance(node, dict):
            if part not in node:
                return False
            node = node[part]
        elif isinstance(node, list):
            if not isinstance(part, int) or not -len(node) <= part < len(node):
                return False
            node = node[part]
        else:
            return True
    return True


def conflicts(
    overrides: Sequence[Override],
    varied: Mapping[str, Sequence[tuple[str | int, ...]]],
) -> list[FieldProblem]:
    """A problem for each ``--set`` item that sets a field one of ``varied`` also sets
    (:func:`_touches`).

    The value a sweep or a tuning run writes would silently replace the ``--set`` one (or a
    part of it), so the pair is refused, naming both.

    Parameters
    ----------
    overrides : sequence of Override
        The applied ``--set`` items.
    varied : mapping
        What else sets fields of the same scenario: a label (e.g. ``the sweep parameter
        'mass'``) -> its addresses.
    """
    problems = []
    for o in overrides:
        for key, dotted in zip(o.keys, o.addresses, strict=True):
            hit = [
                label
                for label, keys in varied.items()
                if any(_touches(key, o.value, k) for k in keys)
            ]
            problems += [
                FieldProblem(
                    f"--set {o.text}",
                    f"sets {dotted}, which {label} also sets",
                    "one of the two: drop the --set, or the parameter",
                )
                for label in hit
            ]
    return problems


def _problem(text: str, problem: str, allowed: str = "", source: str = "--set") -> ScenarioError:
    return ScenarioError(source, [FieldProblem(f"--set {text}", problem, allowed)])


def parse_override(text: str) -> tuple[str, Any]:
    """``"plant.mass=3.5"`` -> ``("plant.mass", 3.5)``; the value is read as YAML."""
    # The one reader (quadsim.foundation.files): a byte that is not UTF-8 in the argument, a
    # duplicate key, deep nesting or an oversized value is refused like in a file.
    try:
        check_text(text, "--set")
    except ScenarioError as exc:
        # Not the text itself: it may hold what the terminal cannot print, or megabytes.
        shown = _shown(text)
        raise ScenarioError(
            "--set",
            [
                FieldProblem(f"--set {shown}, {p.location or 'value'}", p.problem, p.allowed)
                for p in exc.problems
            ],
        ) from None
    path, sep, raw = text.partition("=")
    if not sep or not path.strip() or not raw.strip():
        raise _problem(text, "expected PATH=VALUE", "e.g. plant.mass=3.5, beta=0.7")
    try:
        value = parse_yaml(raw, "--set")
    except ScenarioError as exc:
        problems = []
        for p in exc.problems:
            syntax = p.problem.removeprefix("YAML syntax error: ")
            what = "the value is not valid YAML" if syntax != p.problem else "the value"
            where = f", {p.location}" if p.location else ""
            problems.append(FieldProblem(f"--set {text}", f"{what}{where}: {syntax}", p.allowed))
        raise ScenarioError("--set", problems) from None
    # A copy, so that aliases in the value do not share one list between two fields.
    return path.strip(), json.loads(json.dumps(value))


def _shown(text: str, width: int = 60) -> str:
    """``text`` as it can be printed: non-UTF-8 bytes escaped, at most ``width`` characters."""
    printable = text.encode("utf-8", "backslashreplace").decode("utf-8")
    return printable if len(printable) <= width else printable[: width - 3] + "..."


def _addresses(
    path: str, data: dict[str, Any], text: str, source: str
) -> list[tuple[str | int, ...]]:
    try:
        return list(resolve_target(path, data).addresses)
    except TargetError as exc:
        raise _problem(text, str(exc), source=source) from None


def apply_overrides(
    scenario: Scenario, overrides: Sequence[str], source: str = "scenario"
) -> tuple[Scenario, list[Override]]:
    """The scenario with ``overrides`` applied and validated, and what each one changed.

    Parameters
    ----------
    scenario : Scenario
        The scenario as loaded from its file.
    overrides : sequence of str
        ``PATH=VALUE`` items, applied in order (a later one wins).
    source : str
        Name of the file, for error messages.

    Raises
    ------
    ScenarioError
        For a malformed item, a path that addresses nothing (listing the valid names) or a
        value the schema rejects.
    """
    data = scenario.resolved()
    applied = []
    for text in overrides:
        try:
            path, value = parse_override(text)
        except ScenarioError as exc:
            raise ScenarioError(source, exc.problems) from None
        addresses = _addresses(path, data, text, source)
        for address in addresses:
            set_path(data, address, value)
        dotted = tuple(_dotted(a) for a in addresses)
        applied.append(Override(text, path, value, dotted, tuple(tuple(a) for a in addresses)))
    if not applied:
        return scenario, []
    given = " ".join(f"--set {o.text}" for o in applied)
    # The same validation as a file (scenario_from_dict), so errors read the same.
    return scenario_from_dict(data, source=f"{source} with {given}"), applied


def _dotted(address: tuple[str | int, ...]) -> str:
    out = ""
    for part in address:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out
