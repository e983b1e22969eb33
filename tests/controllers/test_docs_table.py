"""docs/controllers.md agrees with the code: its table of built-in types is the registry's, and
its excerpts of the super-twisting plugin are verbatim.

Regenerate the table with ``python tests/controllers/test_docs_table.py``.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from quadsim.controllers import controller_types

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "controllers.md"
START, END = "<!-- controller-table:start -->", "<!-- controller-table:end -->"


def controller_table() -> str:
    """Markdown table of the built-in controller types, from their declarations.

    Plugins are left out: the document describes quadsim, whatever else is installed.
    """
    lines = [
        "| type | preset | sweep short names (-> field) | state [floats/lane] "
        "| fractional operators | diagnostics |",
        "|---|---|---|---|---|---|",
    ]
    for type_name, cls in controller_types().items():
        if not cls.__module__.startswith("quadsim."):
            continue
        names = ", ".join(
            f"`{short}`" if short == field else f"`{short}` -> `{field}`"
            for short, field in cls.sweep_names.items()
        )
        diagnostics = ", ".join(f"`{d}`" for d in cls.diagnostics) or "-"
        preset = f"`{cls.preset}`" if cls.preset else "-"
        lines.append(
            f"| `{type_name}` | {preset} | {names} | {cls.state_size} | {cls.n_fractional} "
            f"| {diagnostics} |"
        )
    return "\n".join(lines)


def _with_table(text: str) -> str:
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{START}\n{controller_table()}\n{END}{tail}"


def test_table_of_builtin_types_is_the_registrys():
    text = DOC.read_text()
    assert START in text and END in text
    assert text == _with_table(text), (
        "the table of docs/controllers.md is stale; run python tests/controllers/test_docs_table.py"
    )


def _excerpts(text: str) -> list[tuple[str, list[str]]]:
    """``(file, lines)`` of every code block announced by ``<!-- excerpt: FILE -->``, with
    the indentation of the block (a list item's) removed."""
    pattern = re.compile(r"^( *)<!-- excerpt: (\S+) -->\n\1```[a-z]*\n(.*?)\n\1```", re.S | re.M)
    out = []
    for m in pattern.finditer(text):
        indent = m.group(1)
        lines = [line.removeprefix(indent) for line in m.group(3).splitlines()]
        out.append((m.group(2), lines))
    return out


def test_excerpts_are_verbatim_and_in_order():
    excerpts = _excerpts(DOC.read_text())
    assert len(excerpts) >= 4
    for name, lines in excerpts:
        source = (ROOT / name).read_text().splitlines()
        position = 0
        for line in lines:
            if line.strip() in ("...", "# ..."):
                continue  # an elision
            try:
                position = source.index(line, position) + 1
            except ValueError:
                raise AssertionError(f"{name}: not found in order: {line!r}") from None


if __name__ == "__main__":
    DOC.write_text(_with_table(DOC.read_text()))
    print(f"wrote the table of {DOC}", file=sys.stderr)
