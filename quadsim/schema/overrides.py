"""``--set PATH=VALUE``: change a scenario from the command line without editing its file.

A path is written in the target grammar of sweeps (:mod:`quadsim.schema.targets`): a short name
(``mass``, ``beta``, ``beta.z``, ``kp``, ...) or a dotted path into the resolved scenario
(``plant.mass``, ``controllers.fosmc.beta``, ``disturbances[0].magnitude``). The value is read
as YAML by the one reader, :mod:`quadsim.foundation.files` (``3.5``, ``1e-2``, ``[1, 0, 0]``,
``tanh``, ``true``, ``{intensity: severe}``; YAML 1.2 numbers, so ``010`` is ten). The overrides
are written into a copy of the resolved scenario in the order given, and the result is
validated by the schema exactly like a file, so a rejected value is reported with the field,
the problem and what is allowed.

A block that is off is left out of the resolved scenario (``wind.turbulence``, ``sensors``);
it can be switched on by setting the whole block, e.g.
``--set 'wind.turbulence={intensity: moderate}'``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ..foundation.errors import FieldProblem, ScenarioError
from ..foundation.files import check_text, parse_yaml
from . import Scenario, scenario_from_dict
from .targets import TargetError, resolve_target, set_path

__all__ = ["Override", "apply_overrides", "parse_override"]


@dataclass(frozen=True)
class Override:
    """One ``--set``: as written, the value read, and the addresses it changed."""

    text: str
    path: str
    value: Any
    addresses: tuple[str, ...]

    def record(self) -> dict[str, Any]:
        """What the manifest stores."""
        return {"set": self.text, "value": self.value, "addresses": list(self.addresses)}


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
        parent, _, last = path.rpartition(".")
        # A block that is off is absent from the resolved scenario: allow setting it whole
        # under an existing mapping; the schema then judges the key and its value.
        if parent and last and not last.endswith("]"):
            try:
                parents = resolve_target(parent, data).addresses
            except TargetError:
                parents = ()
            if parents and all(_is_mapping(data, a) for a in parents):
                return [(*a, last) for a in parents]
        raise _problem(text, str(exc), source=source) from None


def _is_mapping(data: Any, address: tuple[str | int, ...]) -> bool:
    node = data
    for part in address:
        node = node[part]
    return isinstance(node, dict)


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
        applied.append(Override(text, path, value, dotted))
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
