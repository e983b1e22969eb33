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

    def __reduce__(self) -> tuple:
        # Rebuilt from its fields, not from the formatted message: an error raised in a sweep's
        # worker process reaches the parent intact.
        return (type(self), (self.source, self.problems))


class ScenarioError(InputError):
    """A scenario (or sweep) file that cannot be used."""

    heading = "invalid scenario"


class ControllerError(ScenarioError):
    """A controller type whose declaration or law breaks the controller contract.

    Raised before anything is written: by the registry for a plugin it refuses, by the
    first-use check of a law (:mod:`quadsim.controllers.dry_run`) and by the compilation of a
    controller's loop (:mod:`quadsim.controllers.compile_errors`). ``source`` names the type
    and where its code is; ``detail`` is optional text printed after the problems (numba's
    own report of a compile error).
    """

    heading = "controller cannot run"

    def __init__(self, source: str, problems: list[FieldProblem], detail: str = ""):
        self.detail = detail
        super().__init__(source, problems)

    def format(self) -> str:
        if len(self.problems) == 1:
            text = f"{self.source}: {self.problems[0].format()}"
        else:
            text = super().format()
        return f"{text}\n\n{self.detail}" if self.detail else text

    def __reduce__(self) -> tuple:
        return (type(self), (self.source, self.problems, self.detail))
