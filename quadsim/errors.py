"""Errors that carry what a user must fix: the file, the field and what is allowed."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FieldProblem:
    """One invalid field: its dotted location, the problem and what the field accepts."""

    location: str
    problem: str
    allowed: str = ""

    def format(self) -> str:
        text = f"{self.location or '<top level>'}: {self.problem}"
        return f"{text} (allowed: {self.allowed})" if self.allowed else text


class ScenarioError(ValueError):
    """A scenario (or sweep) file that cannot be used, with every problem found in it."""

    def __init__(self, source: str, problems: list[FieldProblem]):
        self.source = source
        self.problems = problems
        super().__init__(self.format())

    def format(self) -> str:
        lines = [f"{self.source}: invalid scenario ({len(self.problems)} problem(s))"]
        lines += [f"  - {p.format()}" for p in self.problems]
        return "\n".join(lines)
