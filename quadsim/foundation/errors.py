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


class InputError(ValueError):
    """Input a user must fix, with every problem found in it (the CLI exits 2 on it)."""

    #: What could not be done, as in "<source>: invalid scenario (2 problem(s))".
    heading = "invalid input"

    def __init__(self, source: str, problems: list[FieldProblem]):
        self.source = source
        self.problems = problems
        super().__init__(self.format())

    def format(self) -> str:
        lines = [f"{self.source}: {self.heading} ({len(self.problems)} problem(s))"]
        lines += [f"  - {p.format()}" for p in self.problems]
        return "\n".join(lines)


class ScenarioError(InputError):
    """A scenario (or sweep) file that cannot be used."""

    heading = "invalid scenario"
