"""Where generated text goes: marked blocks and inline values in README.md and docs/**.md.

A block::

    <!-- generated: tuned_comparison.holdout -->
    | controller | ... |
    <!-- /generated: tuned_comparison.holdout -->

and an inline value, inside a sentence::

    FOSMC's held-out objective is <!-- value: tuned_comparison.fosmc_over_fbl -->3.4<!-- /value -->×

The text between the markers is :func:`.tables.BLOCKS` ``[name].render(results)``; everything
outside them is left as written. ``docs/index.md`` (the site's front page) is README.md with its
``docs/`` links made relative to docs/, so the README is written once.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from .sources import ROOT
from .tables import BLOCKS, Results

__all__ = ["Change", "documents", "front_page", "render_text", "render_tree"]

BLOCK = re.compile(
    r"(?P<open><!-- generated: (?P<name>[\w.]+) -->\n)(?P<body>(?:.*?\n)?)"
    r"(?P<close><!-- /generated: (?P=name) -->)",
    re.S,
)
INLINE = re.compile(
    r"(?P<open><!-- value: (?P<name>[\w.]+) -->)(?P<body>.*?)(?P<close><!-- /value -->)"
)
#: Marker names anywhere in a text (to find a name that no renderer knows).
ANY = re.compile(r"<!-- (?:generated|value): ([\w.]+) -->")

FRONT_PAGE = "docs/index.md"


@dataclass(frozen=True)
class Change:
    """A generated block whose committed text differs from what its results give."""

    path: str
    name: str
    old: str
    new: str

    def describe(self) -> str:
        diff = difflib.unified_diff(
            self.old.splitlines(), self.new.splitlines(), "committed", "generated", lineterm=""
        )
        return f"{self.path}: {self.name} would change:\n" + "\n".join(diff)


def documents(root: Path = ROOT) -> list[Path]:
    """The Markdown files that may hold generated blocks (README.md and docs/**.md)."""
    found = [root / "README.md", *sorted((root / "docs").rglob("*.md"))]
    return [p for p in found if p.exists() and p.relative_to(root).as_posix() != FRONT_PAGE]


def render_text(
    text: str,
    results: Results,
    where: str,
    timings: Results | None = None,
    skip_missing: bool = False,
) -> tuple[str, list[Change]]:
    """``text`` with every marked block re-rendered, and the blocks that changed.

    Timing blocks are rendered from ``timings`` when given (the committed results), the
    others from ``results``. A block whose results file is missing is an error, or with
    ``skip_missing`` left as it is (``render`` of a tree still being measured).
    """
    changes: list[Change] = []

    def renderer(name: str) -> Callable[[], str] | None:
        if name not in BLOCKS:
            raise KeyError(f"{where}: no generator for the marked block {name!r}")
        use = timings if BLOCKS[name].timing and timings is not None else results
        missing = [s for s in BLOCKS[name].sources if s not in use]
        if missing:
            if skip_missing:
                return None
            raise KeyError(
                f"{where}: block {name!r} needs docs/results/{missing[0]}.json "
                f"(python -m tools.gendocs measure {missing[0]})"
            )
        return lambda: BLOCKS[name].render(use)

    def replace(match: re.Match[str], inline: bool) -> str:
        name = match["name"]
        render = renderer(name)
        if render is None:
            return match[0]
        new = render()
        if inline and "\n" in new:
            raise ValueError(f"{where}: inline value {name!r} rendered more than one line")
        if not inline:
            new += "\n"  # a block's body ends with its last line's newline
        if new != match["body"]:
            changes.append(Change(where, name, match["body"], new))
        return match["open"] + new + match["close"]

    known = {m["name"] for m in BLOCK.finditer(text)} | {m["name"] for m in INLINE.finditer(text)}
    unclosed = [n for n in ANY.findall(text) if n not in known]
    if unclosed:
        raise ValueError(f"{where}: marker {unclosed[0]!r} has no matching closing marker")
    text = BLOCK.sub(lambda m: replace(m, False), text)
    text = INLINE.sub(lambda m: replace(m, True), text)
    return text, changes


def front_page(readme: str) -> str:
    """docs/index.md from README.md: links into docs/ made relative to docs/."""
    note = "<!-- docs/index.md is README.md, copied by python -m tools.gendocs render -->\n"
    return note + re.sub(r"(\]\(|src=\")docs/", r"\1", readme)


def render_tree(
    results: Results,
    root: Path = ROOT,
    write: bool = True,
    timings: Results | None = None,
    paths: Iterable[Path] | None = None,
    skip_missing: bool = False,
) -> list[Change]:
    """Re-render every document under ``root``; write them if ``write``; return the changes."""
    changes: list[Change] = []
    for path in paths if paths is not None else documents(root):
        where = path.relative_to(root).as_posix()
        old = path.read_text()
        new, changed = render_text(old, results, where, timings, skip_missing)
        changes += changed
        if write and new != old:
            path.write_text(new)
        if where == "README.md":
            index = root / FRONT_PAGE
            page = front_page(new)
            committed = index.read_text() if index.exists() else ""
            if page != committed:
                changes.append(Change(FRONT_PAGE, "README.md copy", committed, page))
                if write:
                    index.write_text(page)
    return changes
