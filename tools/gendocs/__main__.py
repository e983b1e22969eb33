"""``python -m tools.gendocs {list,measure,render,check}`` (run from the repository root).

* ``list`` — the sources, their commands and whether ``check`` re-measures them;
* ``measure NAME ... | --all`` — run the sources' commands, write ``docs/results/<name>.json``;
* ``render [--check]`` — rewrite the generated blocks of README.md and docs/ from the committed
  results files; with ``--check`` write nothing and exit 1 if any block would change;
* ``check --measure NAME,... | --deterministic`` — re-run those sources into a temporary folder
  and exit 1 if any generated block would change with their fresh figures (the CI docs step).
"""

from __future__ import annotations

import argparse
import shlex
import sys
import tempfile
from pathlib import Path

from .markers import render_tree
from .sources import RESULTS, ROOT, SOURCES, load_results, measure


def _names(text: str | None, everything: bool, deterministic: bool) -> list[str]:
    if everything:
        return list(SOURCES)
    if deterministic:
        return [n for n, s in SOURCES.items() if s.deterministic]
    names = [n for n in (text or "").replace(",", " ").split() if n]
    unknown = [n for n in names if n not in SOURCES]
    if unknown:
        raise SystemExit(f"unknown source {unknown[0]!r}; sources: {', '.join(SOURCES)}")
    return names


def check(
    names: list[str], root: Path = ROOT, results_dir: Path = RESULTS, keep: Path | None = None
) -> int:
    """Re-measure ``names`` and compare the blocks they feed with the committed text.

    ``keep``: a folder to leave the fresh results files in (else a temporary one).
    """
    committed = load_results(results_dir)
    results = dict(committed)
    with tempfile.TemporaryDirectory(prefix="gendocs-check-") as tmp:
        into = keep if keep is not None else Path(tmp)
        for name in names:
            results[name] = measure(SOURCES[name], into, log=print, checking=True)
    changes = render_tree(results, root, write=False, timings=committed)
    return report(changes, f"with fresh figures of {', '.join(names)}")


def report(changes: list, context: str) -> int:
    if not changes:
        print(f"generated docs up to date ({context})")
        return 0
    for change in changes:
        print(change.describe(), file=sys.stderr)
    print(
        f"{len(changes)} generated block(s) differ ({context}); if the change is intended, "
        "run python -m tools.gendocs measure NAME and render, and commit both",
        file=sys.stderr,
    )
    return 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tools.gendocs", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("list", help="the sources and their commands")
    p_measure = commands.add_parser("measure", help="run sources, write their results files")
    p_measure.add_argument("names", nargs="*")
    p_measure.add_argument("--all", action="store_true")
    p_measure.add_argument(
        "--script-args", default="", help="more arguments of a script source, e.g. '--against DIR'"
    )
    p_render = commands.add_parser("render", help="rewrite the generated blocks")
    p_render.add_argument("--check", action="store_true", help="write nothing, exit 1 on change")
    p_check = commands.add_parser("check", help="re-measure, exit 1 if a block would change")
    p_check.add_argument("--measure", dest="names", default="")
    p_check.add_argument("--deterministic", action="store_true")
    p_check.add_argument("--keep", type=Path, help="leave the fresh results files here")
    args = parser.parse_args(argv)

    if args.command == "list":
        for name, source in SOURCES.items():
            kind = "checked" if source.deterministic else "timings, labelled"
            print(f"{name:24s} {kind:18s} {source.command}")
        return 0
    if args.command == "measure":
        extra = tuple(shlex.split(args.script_args))
        for name in _names(" ".join(args.names), args.all, False):
            measure(SOURCES[name], script_args=extra)
        return 0
    if args.command == "render":
        changes = render_tree(load_results(), write=not args.check, skip_missing=not args.check)
        if args.check:
            return report(changes, "from the committed results files")
        for change in changes:
            print(f"rewrote {change.path}: {change.name}")
        return 0
    return check(_names(args.names, False, args.deterministic), keep=args.keep)


if __name__ == "__main__":
    try:
        sys.exit(main())
    except (KeyError, ValueError) as exc:  # a marker without a renderer or results file
        print(f"error: {exc.args[0] if exc.args else exc}", file=sys.stderr)
        sys.exit(2)
