"""The one reader (quadsim.foundation.files): every guarantee, on files and on text.

The YAML 1.2 core schema is checked against Python's own number parsing (an independent
implementation of the same decimal, octal, hexadecimal and float grammar), and positions in
messages against positions computed here from the input.
"""

from __future__ import annotations

import json
import math
import os
import re
import threading

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsim.foundation import files
from quadsim.foundation.errors import InputError, ScenarioError
from quadsim.foundation.files import (
    MAX_ALIAS_NODES,
    MAX_FILE_BYTES,
    MAX_NESTING,
    check_text,
    load_json_file,
    load_yaml_file,
    parse_json,
    parse_yaml,
    read_bytes,
)


def refused(call, *args) -> InputError:
    with pytest.raises(InputError) as info:
        call(*args)
    assert len(info.value.problems) == 1, info.value.format()
    return info.value


# -- numbers and booleans: the YAML 1.2 core schema ---------------------------------------------


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("010", 10),  # decimal in YAML 1.2 (YAML 1.1 read 8)
        ("08", 8),
        ("-010", -10),
        ("+12", 12),
        ("0o10", 8),
        ("0x10", 16),
        ("0xFF", 255),
        ("1e-2", 0.01),  # a float in YAML 1.2 (YAML 1.1 read a string)
        ("1e5", 100000.0),
        ("1E+3", 1000.0),
        ("6.8523015e+5", 685230.15),
        ("1.", 1.0),
        (".5", 0.5),
        ("-.5", -0.5),
        (".inf", math.inf),
        ("-.Inf", -math.inf),
        ("true", True),
        ("False", False),
        ("TRUE", True),
        ("yes", "yes"),  # strings in YAML 1.2 (YAML 1.1 read booleans)
        ("no", "no"),
        ("on", "on"),
        ("off", "off"),
        ("y", "y"),
        ("1_000", "1_000"),  # YAML 1.1 digit separators and sexagesimal: strings
        ("1:20", "1:20"),
        ("0b11", "0b11"),
        ("-0o17", "-0o17"),  # the core schema's octal and hexadecimal have no sign
        ("2024-01-01", "2024-01-01"),  # no timestamps: a date is a string
        ("~", None),
        ("null", None),
        ("", None),
        ("'010'", "010"),
    ],
)
def test_scalars_read_by_the_yaml_1_2_core_schema(text, value):
    assert parse_yaml(f"a: {text}\n", "t")["a"] == value
    assert type(parse_yaml(f"a: {text}\n", "t")["a"]) is type(value)


def test_nan_reads_as_nan():
    assert math.isnan(parse_yaml("a: .nan", "t")["a"])


@settings(max_examples=200, deadline=None)
@given(st.integers(min_value=-(10**30), max_value=10**30), st.integers(0, 5))
def test_decimal_integers_with_leading_zeros_are_decimal(n, zeros):
    sign = "-" if n < 0 else ""
    text = f"{sign}{'0' * zeros}{abs(n)}"
    assert parse_yaml(f"v: {text}", "t")["v"] == int(text, 10) == n


@settings(max_examples=200, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False))
def test_floats_read_back_exactly(x):
    # repr gives the shortest text that Python reads back to the same double: 1e-05, 1e+16, ...
    assert parse_yaml(f"v: {x!r}", "t")["v"] == float(repr(x))


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**64))
def test_octal_and_hexadecimal(n):
    assert parse_yaml(f"v: {n:#o}", "t")["v"] == n
    assert parse_yaml(f"v: {n:#x}", "t")["v"] == n


def test_long_integers_are_refused_not_a_traceback():
    exc = refused(parse_yaml, "duration: " + "1" * 5000, "s.yaml")
    assert "5000 digits" in exc.format() and "line 1, column 11" in exc.format()


@pytest.mark.parametrize(
    "text", ["a: !!binary AAAA", "a: !!timestamp 2001-01-01", "a: !!set {x}", "a: !custom 1"]
)
def test_tags_beyond_the_core_schema_are_refused(text):
    exc = refused(parse_yaml, text, "s.yaml")
    assert "line 1, column 4" in exc.format() and "tag" in exc.format()


@pytest.mark.parametrize("text", ["a: !!int abc", "a: !!float abc"])
def test_explicit_tags_on_the_wrong_text_are_refused(text):
    assert "line 1, column 4" in refused(parse_yaml, text, "s.yaml").format()


# -- duplicate keys -------------------------------------------------------------------------------

key = st.from_regex(r"[a-z][a-z0-9_]{0,8}", fullmatch=True).filter(
    lambda k: k not in ("y", "n", "true", "false", "null")
)


@settings(max_examples=100, deadline=None)
@given(st.lists(key, min_size=1, max_size=12, unique=True), st.data())
def test_a_key_given_twice_is_refused_naming_both_lines(keys, data):
    first = data.draw(st.integers(0, len(keys) - 1))
    second = data.draw(st.integers(first + 1, len(keys)))
    lines = [f"{k}: {i}" for i, k in enumerate(keys)]
    lines.insert(second, f"{keys[first]}: 99")
    indent = data.draw(st.sampled_from(["", "  "]))
    text = ("outer:\n" if indent else "") + "\n".join(indent + line for line in lines)
    offset = 1 if indent else 0
    exc = refused(parse_yaml, text, "s.yaml")
    message = exc.format()
    assert "s.yaml" in message and f"duplicate key {keys[first]!r}" in message
    assert f"first at line {first + 1 + offset}, again at line {second + 1 + offset}" in message


def test_equal_keys_written_differently_are_duplicates():
    # 1 and 01 are the same integer key, true and True the same boolean.
    assert "duplicate key 1" in refused(parse_yaml, "1: a\n01: b", "t").format()
    assert "duplicate key True" in refused(parse_yaml, "true: a\nTrue: b", "t").format()


def test_merged_keys_may_be_overridden():
    text = "base: &b {mass: 2.0, drag: 0.1}\nplant:\n  <<: *b\n  mass: 4.0\n"
    assert parse_yaml(text, "t")["plant"] == {"mass": 4.0, "drag": 0.1}


@settings(max_examples=50, deadline=None)
@given(st.lists(key, min_size=1, max_size=8, unique=True), st.data())
def test_json_duplicate_keys_are_refused(keys, data):
    dup = data.draw(st.sampled_from(keys))
    body = ", ".join(f'"{k}": {i}' for i, k in enumerate([*keys, dup]))
    exc = refused(parse_json, "{" + body + "}", "b.json")
    assert f"duplicate key {dup!r}" in exc.format()


# -- nesting and aliases --------------------------------------------------------------------------


@pytest.mark.parametrize("opening", ["[", "{a: "])
def test_nesting_up_to_the_limit_is_read_deeper_is_refused(opening):
    closing = "]" if opening == "[" else "}"
    inside = opening * MAX_NESTING + "1" + closing * MAX_NESTING
    assert parse_yaml(f"{inside}", "t") is not None
    deeper = opening * (MAX_NESTING + 1) + "1" + closing * (MAX_NESTING + 1)
    exc = refused(parse_yaml, deeper, "t")
    assert f"nested more than {MAX_NESTING} levels" in exc.format()


def test_very_deep_nesting_is_refused_not_a_recursion_error():
    for text in ("[" * 100_000, "a:\n" + "".join(" " * i + "a:\n" for i in range(1, 3000))):
        assert "nested" in refused(parse_yaml, text, "t").format()


def test_json_nesting_limit():
    assert parse_json("[" * MAX_NESTING + "]" * MAX_NESTING, "t") is not None
    for depth in (MAX_NESTING + 1, 100_000):
        assert "nested" in refused(parse_json, "[" * depth + "]" * depth, "t").format()


def test_alias_expansion_is_bounded():
    # Nine levels of nine aliases: 9**9 nodes once expanded ("billion laughs").
    lines = ["l0: &l0 [1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    lines += [f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]" for i in range(1, 9)]
    exc = refused(parse_yaml, "\n".join(lines), "t")
    assert f"more than {MAX_ALIAS_NODES} nodes" in exc.format()
    # A few small aliases are fine.
    assert parse_yaml("\n".join(lines[:3]), "t")["l2"][0][0] == [1] * 9


# -- size and kinds of file -----------------------------------------------------------------------


def test_a_file_over_the_cap_is_refused_after_reading_cap_plus_one_bytes(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_bytes(b"a: " + b"x" * 97)  # 100 bytes
    assert read_bytes(path, limit=100) == path.read_bytes()
    assert "larger than 99 bytes" in refused(read_bytes, path, ScenarioError, "YAML", 99).format()


def test_the_default_cap_applies_to_files(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_bytes(b"#" * (MAX_FILE_BYTES + 1))
    assert f"larger than {MAX_FILE_BYTES} bytes" in refused(load_yaml_file, path).format()


def test_dev_zero_is_refused_at_once():
    assert "character device" in refused(load_yaml_file, "/dev/zero").format()


def test_an_endless_regular_file_is_read_no_further_than_the_cap(monkeypatch, tmp_path):
    # A "regular" file that never ends (as /proc files and network file systems may be).
    reads = []

    def endless(fd, n):
        reads.append(n)
        return b"x" * min(n, 4096)

    monkeypatch.setattr(files.os, "read", endless)
    path = tmp_path / "s.yaml"
    path.write_text("a: 1")
    assert (
        "larger than 10000 bytes"
        in refused(read_bytes, path, ScenarioError, "YAML", 10_000).format()
    )
    assert sum(min(n, 4096) for n in reads) == 10_001


def test_a_fifo_without_a_writer_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "scenario.yaml"
    os.mkfifo(fifo)
    outcome: list[BaseException] = []
    thread = threading.Thread(target=lambda: outcome.append(refused(load_yaml_file, fifo)))
    thread.daemon = True
    thread.start()
    thread.join(10)
    assert not thread.is_alive(), "reading a FIFO blocked"
    assert "FIFO" in outcome[0].format()


def test_missing_files_and_folders(tmp_path):
    assert "No such file" in refused(load_yaml_file, tmp_path / "nope.yaml").format()
    assert "is a folder" in refused(load_yaml_file, tmp_path).format()


def test_text_over_the_cap_is_refused():
    exc = refused(check_text, "x" * (MAX_FILE_BYTES + 1), "--set")
    assert f"longer than {MAX_FILE_BYTES} characters" in exc.format()


# -- text: UTF-8, NUL, surrogates -----------------------------------------------------------------


def position(text: str, index: int) -> str:
    before = text[:index]
    return f"line {before.count(chr(10)) + 1}, column {index - (before.rfind(chr(10)) + 1) + 1}"


lines_of_text = st.lists(
    st.from_regex(r"[a-z]{1,6}: [a-zé€ 0-9]{0,12}", fullmatch=True), min_size=1
)


@settings(max_examples=100, deadline=None)
@given(lines_of_text, st.data(), st.sampled_from([b"\xff", b"\xe9", b"\xc3(", b"\x80"]))
def test_a_byte_that_is_not_utf8_is_refused_with_its_line_and_column(
    tmp_path_factory, lines, data, bad
):
    text = "\n".join(lines)
    index = data.draw(st.integers(0, len(text)))
    raw = text[:index].encode() + bad + text[index:].encode()
    path = tmp_path_factory.mktemp("u") / "s.yaml"
    path.write_bytes(raw)
    exc = refused(load_yaml_file, path)
    assert exc.problems[0].location == position(text, index), exc.format()
    assert f"byte 0x{bad[0]:02x}" in exc.format() and str(path) in exc.format()


@settings(max_examples=100, deadline=None)
@given(lines_of_text, st.data())
def test_a_nul_character_is_refused_with_its_line_and_column(lines, data):
    text = "\n".join(lines)
    index = data.draw(st.integers(0, len(text)))
    exc = refused(parse_yaml, text[:index] + "\x00" + text[index:], "s.yaml")
    assert exc.problems[0].location == position(text, index)


@pytest.mark.parametrize("escape", ["\\ud800", "\\udfff", "\\ud83d", "\\ude00\\ud83d"])
def test_lone_surrogate_escapes_are_refused(escape):
    text = f'name: ok\ndescription: "abc{escape}"\n'
    exc = refused(parse_yaml, text, "s.yaml")
    assert exc.problems[0].location == "line 2, column 14" and "surrogate" in exc.format()
    exc = refused(parse_json, f'{{"name": "ok",\n "d": "abc{escape}"}}', "b.json")
    assert exc.problems[0].location.startswith("line 2, column") and "surrogate" in exc.format()


def test_a_surrogate_pair_is_one_character():
    assert parse_yaml('a: "\\ud83d\\ude00"', "t")["a"] == "\U0001f600"
    assert parse_json('{"a": "\\ud83d\\ude00"}', "t")["a"] == "\U0001f600"


def test_a_non_utf8_command_line_byte_is_refused_with_its_column():
    # Python decodes a command-line argument's bytes with surrogateescape: 0xff -> U+DCFF.
    argument = os.fsdecode(b"name=caf\xff")
    exc = refused(check_text, argument, "--set")
    assert exc.problems[0].location == "line 1, column 9" and "not UTF-8" in exc.format()


def test_a_byte_order_mark_is_allowed(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_bytes(b"\xef\xbb\xbfa: 1\n")
    assert load_yaml_file(path) == {"a": 1}


def test_control_characters_are_refused_with_their_position():
    exc = refused(parse_yaml, "a: 1\nb: x\x07y", "t")
    assert exc.problems[0].location == "line 2, column 5" and "U+0007" in exc.format()


# -- JSON -----------------------------------------------------------------------------------------


def test_json_file_round_trip_and_errors(tmp_path):
    path = tmp_path / "b.json"
    data = {"format": "x", "values": [{"a": 1.5, "b": [1, 2]}]}
    path.write_text(json.dumps(data))
    assert load_json_file(path) == data
    path.write_text('{"a": 010}')
    exc = refused(load_json_file, path)
    assert "not valid JSON" in exc.format() and "line 1, column 8" in exc.format()
    path.write_text('{"a": ' + "1" * 5000 + "}")
    assert "not valid JSON" in refused(load_json_file, path).format()


def test_the_error_type_is_the_callers(tmp_path):
    class Mine(InputError):
        heading = "mine"

    path = tmp_path / "x.yaml"
    path.write_text("a: 1\na: 2\n")
    with pytest.raises(Mine, match=re.escape(str(path))):
        load_yaml_file(path, Mine)
