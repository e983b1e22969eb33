"""Docs and comments say what is, not what was: no narrated history, no issue numbers."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _checker():
    spec = importlib.util.spec_from_file_location(
        "history_phrases", ROOT / "tools/history_phrases.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("history_phrases", module)
    spec.loader.exec_module(module)
    return module


def test_the_checker_finds_each_kind_of_phrase(tmp_path):
    sample = tmp_path / "sample.py"
    sample.write_text(
        "# Fixed in issue 11.\n"
        "# It was 16 with the 64-sample chunks of the first pass.\n"
        "# Without it the loop was 1.5x slower.\n"
        "# The numpy loop this compiled loop replaced.\n"
        "# The value was 3 before the change.\n"
        "# Plain present tense: the loop runs every lane.\n"
    )
    hits = _checker().hits([sample], root=tmp_path)
    assert [h.split(":")[1] for h in hits] == ["1", "2", "3", "4", "5"], hits


def test_an_explained_change_in_the_docs_is_allowed_between_markers(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(
        "<!-- history: why a table moved -->\nThe table was measured before the merge.\n"
        "<!-- /history -->\nPreviously it said otherwise.\n"
    )
    assert [h.split(":")[1] for h in _checker().hits([page], root=tmp_path)] == ["4"]


def test_readme_and_docs_narrate_no_history():
    hits = _checker().hits([ROOT / "README.md", ROOT / "docs"])
    assert not hits, "\n".join(hits)


def test_code_and_tests_narrate_no_history():
    hits = _checker().hits([ROOT / d for d in ("quadsim", "tests", "benchmarks", "tools")])
    assert not hits, "\n".join(hits)
