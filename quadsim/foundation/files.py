r"""The one reader of what users hand quadsim: files and command-line values, or one clear error.

Every scenario, sweep, tune and study file, every vehicle and controller preset (shipped or
given by path), every baseline of the gate and every ``--set`` value and ``--rule`` text is read
here, with the same guarantees:

- **size**: at most :data:`MAX_FILE_BYTES` bytes. A file is read up to that many bytes plus
  one, so ``/dev/zero`` or a file that grows while it is read is refused at once; anything
  that is not a regular file (a FIFO, a device, a socket) is refused before reading, so a FIFO
  without a writer cannot hang the command.
- **text**: UTF-8 (a leading byte-order mark allowed); an undecodable byte, a NUL character or
  a lone UTF-16 surrogate (written as the escape ``"\ud800"``, or smuggled into a command-line
  argument as a non-UTF-8 byte) is refused with its line and column.
- **structure**: a key given twice in one mapping is refused naming both lines (PyYAML and
  ``json`` keep the last silently); nesting deeper than :data:`MAX_NESTING` and aliases that
  expand to more than :data:`MAX_ALIAS_NODES` nodes are refused (the parsers and everything
  after them recurse once per level, or walk the expanded tree).
- **time**: linear in the size of the input (no scanner or check here looks back over what it
  has read).
- **values**: YAML is read with the YAML 1.2 core schema (:class:`CoreSchemaResolver`), the
  schema of YAML 1.2 and of JSON, not PyYAML's YAML 1.1 one:

  ===================  ===================  ==========================================
  written              read as              YAML 1.1 (PyYAML's default) read
  ===================  ===================  ==========================================
  ``010``, ``08``      10, 8 (decimal)      8 (octal), ``"08"``
  ``0o10``, ``0x10``   8, 16                ``"0o10"``, 16
  ``1e-2``, ``1e5``    0.01, 100000.0       ``"1e-2"``, ``"1e5"`` (strings)
  ``.inf``, ``.nan``   inf, nan             inf, nan (the schema refuses both)
  ``yes/no/on/off``    strings              booleans
  ``true/false``       booleans             booleans
  ``1_000``, ``1:20``  strings              1000, 80 (sexagesimal)
  ``2024-01-01``       string               a date
  ===================  ===================  ==========================================

  Only the core tags are known (``!!str``, ``!!int``, ``!!float``, ``!!bool``, ``!!null``,
  ``!!seq``, ``!!map``); ``!!binary``, ``!!timestamp``, ``!!set`` and custom tags are refused,
  so every value read is plain JSON data. Merge keys (``<<: *defaults``) are kept.
  An integer longer than :data:`MAX_INTEGER_DIGITS` digits is refused (Python would raise).

This module imports only PyYAML and the standard library, so anything may use it (the shipped
presets are read while the scenario schema is being built).
"""

from __future__ import annotations

import json
import os
import re
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import yaml
from yaml.composer import Composer
from yaml.constructor import ConstructorError, SafeConstructor
from yaml.parser import Parser
from yaml.reader import Reader
from yaml.resolver import BaseResolver
from yaml.scanner import Scanner

from .errors import FieldProblem, InputError, ScenarioError

__all__ = [
    "MAX_ALIAS_NODES",
    "MAX_FILE_BYTES",
    "MAX_INTEGER_DIGITS",
    "MAX_NESTING",
    "CoreSchemaResolver",
    "StrictLoader",
    "check_text",
    "decode_text",
    "load_json_file",
    "load_yaml_file",
    "parse_json",
    "parse_yaml",
    "read_bytes",
    "read_text_file",
]

#: Deepest nesting of mappings and lists accepted in any file or value [levels]. Real files
#: nest fewer than ten levels; the YAML and JSON parsers recurse once per level, so a file
#: nested hundreds of levels deep would exhaust Python's stack instead of being refused.
MAX_NESTING = 50

#: Largest file or value accepted [bytes] (8 MiB). Scenario, sweep and tune files are a few
#: kB and the baseline of a 10 000-case sweep about 3 MB; the pure-Python YAML parser reads
#: about 0.5 MB/s, so the cap also bounds the time a mistaken file (a log, an archive) takes
#: to be refused.
MAX_FILE_BYTES = 8 * 2**20

#: Largest number of nodes that aliases (``*name``) may add to a document by repeating
#: anchored subtrees [nodes]. A merge of shared defaults adds tens; nine nested aliases of
#: nine items each ("billion laughs") would add 9**9 and take hours to validate.
MAX_ALIAS_NODES = 100_000

#: Longest integer literal accepted [digits]. Python refuses to convert longer ones (its
#: ``int_max_str_digits``, 4300); no quadsim value needs more than twenty.
MAX_INTEGER_DIGITS = 1000

_SURROGATE = re.compile("[\ud800-\udfff]")


def _line_column(text: str, index: int) -> str:
    """``"line L, column C"`` (1-based, C in characters) of ``text[index]``."""
    line = text.count("\n", 0, index) + 1
    column = index - (text.rfind("\n", 0, index) + 1) + 1
    return f"line {line}, column {column}"


def _fail(error: type[InputError], source: str, where: str, problem: str, allowed: str = ""):
    raise error(source, [FieldProblem(where, problem, allowed)])


def _file_type(mode: int) -> str:
    for test, name in (
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def read_bytes(
    path: str | Path,
    error: type[InputError] = ScenarioError,
    kind: str = "YAML",
    limit: int | None = None,
) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (default :data:`MAX_FILE_BYTES`).

    The file is opened without blocking (a FIFO without a writer would otherwise hang) and
    refused unless it is a regular file; then at most ``limit + 1`` bytes are read, so a file
    that is, or grows, larger is refused after reading no more than that.

    Raises
    ------
    InputError
        Of type ``error``, naming the file: missing or unreadable, a folder, not a regular
        file, or larger than the limit.
    """
    limit = MAX_FILE_BYTES if limit is None else limit
    source = str(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except IsADirectoryError:
        _fail(error, source, "", "is a folder", f"a {kind} file")
    except OSError as exc:
        _fail(error, source, "", f"cannot read file: {exc.strerror}", f"a readable {kind} file")
    chunks: list[bytes] = []
    size = 0
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            _fail(error, source, "", "is a folder", f"a {kind} file")
        if not stat.S_ISREG(mode):
            _fail(error, source, "", f"is {_file_type(mode)}, not a file", f"a {kind} file on disk")
        while size <= limit:
            chunk = os.read(fd, limit + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        _fail(error, source, "", f"cannot read file: {exc.strerror}", f"a readable {kind} file")
    finally:
        os.close(fd)
    if size > limit:
        _fail(
            error,
            source,
            "",
            f"larger than {limit} bytes ({limit / 2**20:g} MiB); quadsim files are a few kB",
            f"a {kind} file of at most {limit} bytes",
        )
    return b"".join(chunks)


def decode_text(raw: bytes, source: str, error: type[InputError] = ScenarioError, kind="YAML"):
    """``raw`` decoded as UTF-8 text (a leading byte-order mark dropped), checked by
    :func:`check_text`.

    Raises
    ------
    InputError
        Of type ``error``, naming ``source`` and the line and column of the first
        undecodable byte.
    """
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        offset = exc.start + len(raw) - len(exc.object)  # the decoder dropped a BOM, if any
        prefix = raw[:offset].decode("utf-8-sig", errors="replace")
        _fail(
            error,
            source,
            _line_column(prefix, len(prefix)),
            f"not a UTF-8 text file (byte 0x{raw[offset]:02x} at offset {offset})",
            f"save it as UTF-8 {kind}",
        )
    return check_text(text, source, error, kind)


def check_text(text: str, source: str, error: type[InputError] = ScenarioError, kind="YAML") -> str:
    """``text`` itself if it is at most :data:`MAX_FILE_BYTES` characters of valid text.

    For text from anywhere but a file (a command-line argument, whose non-UTF-8 bytes Python
    turns into lone surrogates), and for decoded files: a NUL character or a lone surrogate
    is refused with its line and column.
    """
    if len(text) > MAX_FILE_BYTES:
        _fail(
            error,
            source,
            "",
            f"longer than {MAX_FILE_BYTES} characters",
            f"{kind} of at most {MAX_FILE_BYTES} characters",
        )
    nul = text.find("\x00")
    if nul >= 0:
        # Valid UTF-8 may hold NUL bytes, but no text file does: this is a binary file.
        _fail(
            error,
            source,
            _line_column(text, nul),
            "not text (a NUL character)",
            f"UTF-8 {kind} text",
        )
    bad = _SURROGATE.search(text)
    if bad is not None:
        _fail(
            error,
            source,
            _line_column(text, bad.start()),
            f"not UTF-8 text (a byte that is not UTF-8, or the lone surrogate "
            f"U+{ord(bad.group()):04X})",
            f"UTF-8 {kind} text",
        )
    return text


def read_text_file(
    path: str | Path, error: type[InputError] = ScenarioError, kind: str = "YAML"
) -> str:
    """The text of a UTF-8 file: :func:`read_bytes`, then :func:`decode_text`."""
    return decode_text(read_bytes(path, error, kind), str(path), error, kind)


# -- YAML -------------------------------------------------------------------------------------


class _StrictYAMLError(yaml.MarkedYAMLError):
    """Valid YAML that :class:`StrictLoader` refuses; ``allowed`` says what it accepts."""

    def __init__(self, problem: str, mark: Any, allowed: str):
        super().__init__(problem=problem, problem_mark=mark)
        self.allowed = allowed


class CoreSchemaResolver(BaseResolver):
    """Tags of plain scalars by the YAML 1.2 core schema (YAML 1.2.2, section 10.3.2).

    The regular expressions are the specification's; the merge key ``<<`` is added, as PyYAML
    has it, so that ``<<: *defaults`` keeps working.
    """


for _tag, _pattern, _first in (
    ("null", r"~|null|Null|NULL|", "~nN"),
    ("bool", r"true|True|TRUE|false|False|FALSE", "tTfF"),
    ("int", r"[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+", "-+0123456789"),
    (
        "float",
        r"[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
        r"|[-+]?(?:\.inf|\.Inf|\.INF)|\.nan|\.NaN|\.NAN",
        "-+.0123456789",
    ),
    ("merge", r"<<", "<"),
):
    CoreSchemaResolver.add_implicit_resolver(
        f"tag:yaml.org,2002:{_tag}",
        re.compile(rf"^(?:{_pattern})$"),
        list(_first) + ([""] if _tag == "null" else []),
    )


class _CoreConstructor(SafeConstructor):
    """Plain JSON data from the core-schema tags; every other tag is refused."""

    yaml_constructors: dict[Any, Any] = {}

    def construct_scalar(self, node: Any) -> Any:
        value = super().construct_scalar(node)
        if _SURROGATE.search(value):
            # "\ud83d\ude00" is a UTF-16 pair, one character; a half of one is no text.
            try:
                value = value.encode("utf-16", "surrogatepass").decode("utf-16")
            except UnicodeDecodeError:
                lone = _SURROGATE.search(value)
                assert lone is not None  # searched above
                code = ord(lone.group())
                raise _StrictYAMLError(
                    f"a lone surrogate U+{code:04X} (half of a UTF-16 pair) is not text",
                    node.start_mark,
                    "Unicode characters; write the character itself or \\UXXXXXXXX",
                ) from None
        return value

    def construct_core_int(self, node: Any) -> int:
        text = self.construct_scalar(node)
        digits = text.lstrip("+-")
        if len(digits) > MAX_INTEGER_DIGITS:
            raise _StrictYAMLError(
                f"an integer of {len(digits)} digits",
                node.start_mark,
                f"integers of at most {MAX_INTEGER_DIGITS} digits",
            )
        try:
            if digits.startswith(("0o", "0x")):
                return int(text, 0)
            return int(text, 10)  # YAML 1.2: 010 is ten
        except ValueError:  # an explicit !!int on something else
            raise _StrictYAMLError(
                f"{text!r} is not an integer", node.start_mark, "an integer"
            ) from None

    def construct_core_float(self, node: Any) -> float:
        try:
            return self.construct_yaml_float(node)
        except ValueError:  # an explicit !!float on something else
            text = self.construct_scalar(node)
            raise _StrictYAMLError(
                f"{text!r} is not a number", node.start_mark, "a number"
            ) from None

    def construct_unknown(self, node: Any) -> Any:
        raise _StrictYAMLError(
            f"the tag {node.tag!r} is not used in quadsim files",
            node.start_mark,
            "plain values (strings, numbers, true/false, null), lists and mappings",
        )


for _tag in ("null", "bool", "str", "seq", "map"):
    _full = f"tag:yaml.org,2002:{_tag}"
    _CoreConstructor.add_constructor(_full, SafeConstructor.yaml_constructors[_full])
_CoreConstructor.add_constructor("tag:yaml.org,2002:int", _CoreConstructor.construct_core_int)
_CoreConstructor.add_constructor("tag:yaml.org,2002:float", _CoreConstructor.construct_core_float)
_CoreConstructor.add_constructor(None, _CoreConstructor.construct_unknown)
del _tag, _pattern, _first, _full


class StrictLoader(Reader, Scanner, Parser, Composer, _CoreConstructor, CoreSchemaResolver):
    """A YAML loader with the guarantees of this module (see its docstring).

    The YAML 1.2 core schema (:class:`CoreSchemaResolver`); keys given twice in one mapping,
    nesting deeper than :data:`MAX_NESTING` and alias expansion beyond
    :data:`MAX_ALIAS_NODES` nodes are refused with their line. Keys merged in with
    ``<<: *anchor`` may still be overridden: that is what merging is for.
    """

    def __init__(self, stream: str):
        Reader.__init__(self, stream)
        Scanner.__init__(self)
        Parser.__init__(self)
        Composer.__init__(self)
        _CoreConstructor.__init__(self)
        CoreSchemaResolver.__init__(self)
        self._depth = 0
        self._alias_nodes = 0
        self._sizes: dict[int, int] = {}

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            node = super().compose_node(parent, index)
            self._alias_nodes += self._size(node)
            if self._alias_nodes > MAX_ALIAS_NODES:
                raise _StrictYAMLError(
                    f"aliases (*name) repeat more than {MAX_ALIAS_NODES} nodes",
                    mark,
                    "aliases of small anchored blocks",
                )
            return node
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

    def _size(self, node: Any) -> int:
        """Nodes in the tree under ``node`` with aliases expanded (memoised; no recursion:
        an alias may refer only to a node composed before it, whose size is known)."""
        known = self._sizes.get(id(node))
        if known is not None:
            return known
        total = 1
        for child in _children(node):
            total += self._sizes.get(id(child), 1)
        self._sizes[id(node)] = total
        return total

    def compose_sequence_node(self, anchor: Any) -> Any:
        node = super().compose_sequence_node(anchor)
        self._size(node)
        return node

    def compose_mapping_node(self, anchor: Any) -> Any:
        node = super().compose_mapping_node(anchor)
        self._size(node)
        return node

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


def _children(node: Any) -> Iterator[Any]:
    if isinstance(node, yaml.SequenceNode):
        yield from node.value
    elif isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            yield key
            yield value


def parse_yaml(text: str, source: str, error: type[InputError] = ScenarioError) -> Any:
    """Parse YAML text with :class:`StrictLoader` (after :func:`check_text`).

    Raises
    ------
    InputError
        Of type ``error``, naming ``source`` and the line and column of the problem.
    """
    check_text(text, source, error)
    try:
        return yaml.load(text, Loader=StrictLoader)  # noqa: S506 - a SafeConstructor subclass
    except _StrictYAMLError as exc:
        mark = exc.problem_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}"
        raise error(source, [FieldProblem(where, exc.problem, exc.allowed)]) from None
    except ConstructorError as exc:  # e.g. an unhashable key such as [1, 2]
        mark = exc.problem_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise error(source, [FieldProblem(where, exc.problem or str(exc), "")]) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = exc.problem or str(exc)
        raise error(
            source, [FieldProblem(where, f"YAML syntax error: {problem}", "valid YAML")]
        ) from None
    except yaml.reader.ReaderError as exc:  # a control character YAML does not allow
        problem = f"the character U+{exc.character:04X} is not allowed in YAML"
        where = _line_column(text, exc.position)
        raise error(source, [FieldProblem(where, problem, "printable text")]) from None
    except yaml.YAMLError as exc:
        raise error(source, [FieldProblem("", f"YAML error: {exc}", "valid YAML")]) from None
    except RecursionError:  # e.g. a long chain of merge keys: deep in another way
        problem = f"nested too deeply (the limit is {MAX_NESTING} levels of mappings and lists)"
        raise error(source, [FieldProblem("", problem)]) from None


def load_yaml_file(path: str | Path, error: type[InputError] = ScenarioError) -> Any:
    """Read and parse a UTF-8 YAML file (see :func:`read_text_file` and :func:`parse_yaml`)."""
    return parse_yaml(read_text_file(path, error), str(path), error)


# -- JSON -------------------------------------------------------------------------------------


class _DuplicateKey(ValueError):
    pass


def _refuse_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(key)
        out[key] = value
    return out


_JSON_SURROGATE_ESCAPE = re.compile(r"\\u[dD][89a-fA-F][0-9a-fA-F]{2}")


def _lone_surrogate_escape(text: str) -> int | None:
    """Index of the first ``\\uXXXX`` escape of a lone surrogate in JSON text, if any."""
    pending = None  # a high surrogate waiting for its low half
    for match in _JSON_SURROGATE_ESCAPE.finditer(text):
        code = int(match.group()[2:], 16)
        if code < 0xDC00:
            if pending is not None:
                return pending
            pending = match.start()
        elif pending is not None and match.start() == pending + 6:
            pending = None
        else:
            return pending if pending is not None else match.start()
    return pending


def parse_json(text: str, source: str, error: type[InputError] = ScenarioError) -> Any:
    """Parse JSON text with the guarantees of this module (after :func:`check_text`).

    Raises
    ------
    InputError
        Of type ``error``, naming ``source`` and where the problem is.
    """
    check_text(text, source, error, "JSON")
    too_deep = FieldProblem("", f"nested more than {MAX_NESTING} levels deep", "JSON nested less")
    try:
        data = json.loads(text, object_pairs_hook=_refuse_duplicates)
    except json.JSONDecodeError as exc:
        where = f"line {exc.lineno}, column {exc.colno}"
        raise error(source, [FieldProblem(where, f"not valid JSON: {exc.msg}", "JSON")]) from None
    except _DuplicateKey as exc:
        key = exc.args[0]
        pattern = re.compile(r'"' + re.escape(json.dumps(key)[1:-1]) + r'"\s*:')
        lines = sorted({text.count("\n", 0, m.start()) + 1 for m in pattern.finditer(text)})
        where = f" (at lines {', '.join(map(str, lines))})" if lines else ""
        problem = f"duplicate key {key!r} in one object{where}; keep one of them"
        raise error(source, [FieldProblem("", problem, "each key once per object")]) from None
    except RecursionError:
        raise error(source, [too_deep]) from None
    except ValueError as exc:  # an integer longer than Python converts
        raise error(source, [FieldProblem("", f"not valid JSON: {exc}", "JSON")]) from None
    # json parses some depths its callers could not print or walk: refuse those as well.
    stack = [(data, 1)]
    while stack:
        node, level = stack.pop()
        if level > MAX_NESTING:
            raise error(source, [too_deep])
        if isinstance(node, dict):
            stack.extend((k, level + 1) for k in node)
            stack.extend((v, level + 1) for v in node.values())
        elif isinstance(node, list):
            stack.extend((v, level + 1) for v in node)
        elif isinstance(node, str) and _SURROGATE.search(node):
            index = _lone_surrogate_escape(text)
            where = _line_column(text, index) if index is not None else ""
            problem = "a lone surrogate escape (half of a UTF-16 pair) is not text"
            raise error(source, [FieldProblem(where, problem, "Unicode characters")])
    return data


def load_json_file(path: str | Path, error: type[InputError] = ScenarioError) -> Any:
    """Read and parse a UTF-8 JSON file (see :func:`read_text_file` and :func:`parse_json`)."""
    return parse_json(read_text_file(path, error, "JSON"), str(path), error)
