"""Find comments, docstrings and docs that narrate history or cite issue numbers.

Docs and comments say what is; what was lives in git. ``python tools/history_phrases.py
[PATH ...]`` prints every hit as ``path:line: text`` (default paths: quadsim, tests, README.md,
docs) and exits 1 if there is any. :func:`hits` is what ``tests/docs/test_history.py`` runs.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Phrases that tell what the code or a number used to be, or point at an issue tracker.
PATTERNS = {
    "issue number": re.compile(r"\bissues?[ -]?#?\d+", re.I),
    "previously": re.compile(r"\bpreviously\b", re.I),
    "no longer": re.compile(r"\bno longer\b", re.I),
    "used to be": re.compile(r"\bused to (?:be|have|take|give|run)\b", re.I),
    "n-th pass": re.compile(r"\b(?:first|second|third|fourth|earlier|later) pass\b", re.I),
    "was ... before": re.compile(r"\bwas\b[^.;:\n]{0,60}\bbefore (?:this|the|that|it)\b", re.I),
    "the code it replaced": re.compile(r"\bthis [\w ]{0,40}\breplaced\b", re.I),
    "was N x slower": re.compile(r"\bwas [\d.]+ ?x\b", re.I),
}

#: A Markdown region between these lines explains a change on purpose (e.g. why a published
#: table's numbers moved) and is not reported.
ALLOW_START, ALLOW_END = "<!-- history:", "<!-- /history -->"

#: Files the checker does not read (they name the phrases it looks for).
SKIP = {"tools/history_phrases.py", "tests/docs/test_history.py"}


def _files(paths: Iterable[Path]) -> Iterator[Path]:
    for path in paths:
        if path.is_dir():
            yield from sorted(
                p for p in path.rglob("*") if p.suffix in (".py", ".md") and p.is_file()
            )
        elif path.is_file():
            yield path


def hits(paths: Iterable[Path], root: Path = ROOT) -> list[str]:
    """``path:line: [kind] text`` for every line of ``paths`` that matches a pattern."""
    found = []
    for path in _files(paths):
        rel = path.relative_to(root).as_posix() if path.is_relative_to(root) else str(path)
        if rel in SKIP:
            continue
        allowed = False
        for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if line.startswith(ALLOW_START):
                allowed = True
            elif line.startswith(ALLOW_END):
                allowed = False
            if allowed:
                continue
            for kind, pattern in PATTERNS.items():
                if pattern.search(line):
                    found.append(f"{rel}:{number}: [{kind}] {line.strip()}")
                    break
    return found


def main(argv: list[str]) -> int:
    paths = [Path(a) for a in argv] or [ROOT / p for p in ("quadsim", "tests", "README.md", "docs")]
    found = hits([p.resolve() for p in paths])
    print("\n".join(found))
    print(f"{len(found)} line(s) narrate history or cite an issue", file=sys.stderr)
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
