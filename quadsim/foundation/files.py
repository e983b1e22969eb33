"""Reading the files users give quadsim: UTF-8 text and strict YAML, or one clear error.

:func:`read_text_file` and :func:`load_yaml_file` read every user file (scenario, sweep and
baseline files, and the shipped presets): they turn unreadable or undecodable files, YAML
syntax errors, duplicate keys and absurd nesting into an
:class:`~quadsim.foundation.errors.InputError` naming the file, never into a traceback. This module
imports only PyYAML, so anything may use it (the presets are read while the scenario schema is being
built).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from .errors import FieldProblem, InputError, ScenarioError

__all__ = [
    "MAX_NESTING",
    "StrictLoader",
    "load_yaml_file",
    "parse_yaml",
    "read_text_file",
]

#: Deepest nesting of mappings and lists accepted in a scenario, sweep or baseline file. Real
#: files nest fewer than ten levels; the YAML and JSON parsers recurse once per level, so a
#: file nested hundreds of levels deep would exhaust Python's stack instead of being refused.
MAX_NESTING = 50


def read_text_file(
    path: str | Path, error: type[InputError] = ScenarioError, kind: str = "YAML"
) -> str:
    """The text of a UTF-8 file (a leading byte-order mark is allowed).

    Parameters
    ----------
    path : path
        The file.
    error : type of InputError
        Raised for a file that cannot be read or is not UTF-8 text.
    kind : str
        What the file should be, for the message (``"YAML"``, ``"JSON"``).

    Raises
    ------
    InputError
        Of type ``error``, naming the file and the first undecodable byte.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except IsADirectoryError:
        raise error(str(path), [FieldProblem("", "is a folder", f"a {kind} file")]) from None
    except OSError as exc:
        problem = FieldProblem("", f"cannot read file: {exc.strerror}", f"a readable {kind} file")
        raise error(str(path), [problem]) from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        offset = exc.start + len(raw) - len(exc.object)  # the decoder dropped a BOM, if any
        problem = (
            f"not a UTF-8 text file (byte 0x{raw[offset]:02x} at offset {offset}); "
            f"save it as UTF-8 {kind}"
        )
        raise error(str(path), [FieldProblem("", problem)]) from None
    nul = text.find("\x00")
    if nul >= 0:
        # Valid UTF-8 may hold NUL bytes, but no text file does: this is a binary file.
        problem = f"not a text file (NUL character at offset {nul}); give a UTF-8 {kind} file"
        raise error(str(path), [FieldProblem("", problem)])
    return text


class _StrictYAMLError(yaml.MarkedYAMLError):
    """Valid YAML that :class:`StrictLoader` refuses; ``allowed`` says what it accepts."""

    def __init__(self, problem: str, mark: Any, allowed: str):
        super().__init__(problem=problem, problem_mark=mark)
        self.allowed = allowed


class StrictLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses duplicate keys and nesting deeper than MAX_NESTING.

    PyYAML keeps the last of two equal keys silently, so ``beta:`` given twice would simulate
    a value the reader of the file may not see; and its composer recurses once per level.
    Keys merged in with ``<<: *anchor`` may still be overridden: that is what merging is for.
    """

    def __init__(self, stream: str):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        if not self.check_event(yaml.SequenceStartEvent, yaml.MappingStartEvent):
            return super().compose_node(parent, index)
        self._depth += 1
        try:
            if self._depth > MAX_NESTING:
                raise _StrictYAMLError(
                    f"nested more than {MAX_NESTING} levels deep (quadsim files need < 10)",
                    self.peek_event().start_mark,
                    f"at most {MAX_NESTING} levels of mappings and lists",
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, Any] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.setdefault(key, key_node)
                except TypeError:  # an unhashable key: the base class says so
                    continue
                if first is not key_node:
                    raise _StrictYAMLError(
                        f"duplicate key {key!r} (first at line {first.start_mark.line + 1}, "
                        f"again at line {key_node.start_mark.line + 1}); keep one of them",
                        key_node.start_mark,
                        "each key once per mapping",
                    )
        return super().construct_mapping(node, deep=deep)


def parse_yaml(text: str, source: str, error: type[InputError] = ScenarioError) -> Any:
    """Parse YAML text with :class:`StrictLoader`.

    Raises
    ------
    InputError
        Of type ``error``, naming ``source`` and the line of the problem.
    """
    try:
        return yaml.load(text, Loader=StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        if isinstance(exc, _StrictYAMLError):
            raise error(source, [FieldProblem(where, exc.problem, exc.allowed)]) from None
        problem = getattr(exc, "problem", None) or str(exc)
        raise error(
            source, [FieldProblem(where, f"YAML syntax error: {problem}", "valid YAML")]
        ) from None
    except RecursionError:  # e.g. a long chain of merge keys: deep in another way
        problem = f"nested too deeply (the limit is {MAX_NESTING} levels of mappings and lists)"
        raise error(source, [FieldProblem("", problem)]) from None


def load_yaml_file(path: str | Path, error: type[InputError] = ScenarioError) -> Any:
    """Read and parse a UTF-8 YAML file (see :func:`read_text_file` and :func:`parse_yaml`)."""
    return parse_yaml(read_text_file(path, error), str(path), error)
