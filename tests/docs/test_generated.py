"""Every generated block of README.md and docs/ equals what its results file gives, and a
drifted number fails the check (the CI docs step, ``python -m tools.gendocs check``)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tools.gendocs import __main__ as cli  # noqa: E402
from tools.gendocs import markers, sources, tables  # noqa: E402

README = """# demo

<!-- generated: paper_square.fbl_row -->
<!-- /generated: paper_square.fbl_row -->

FBL settles <!-- value: paper_square.fbl_offset -->?<!-- /value --> m low.
"""


@pytest.fixture
def demo_block(monkeypatch):
    """A block of the paper square's FBL row, registered for the test only."""

    def render(results):
        fbl = results["paper_square"]["figures"]["controllers"]["fbl"]
        return tables.table(
            ["controller", "z ss error [m]"], [["fbl", tables.num(fbl["z_ss_error_abs"], 2)]]
        )

    monkeypatch.setitem(
        tables.BLOCKS,
        "paper_square.fbl_row",
        tables.Block("paper_square.fbl_row", ("paper_square",), render),
    )


def _tree(tmp_path: Path, offset: float) -> tuple[Path, Path]:
    root = tmp_path / "repo"
    (root / "docs" / "results").mkdir(parents=True)
    (root / "README.md").write_text(README)
    record = {
        "name": "paper_square",
        "command": "quadsim run scenarios/paper_square.yaml",
        "figures": {"controllers": {"fbl": {"type": "fbl", "z_ss_error_abs": offset}}},
    }
    (root / "docs" / "results" / "paper_square.json").write_text(json.dumps(record))
    return root, root / "docs" / "results"


def test_render_writes_blocks_and_the_front_page_then_check_is_clean(tmp_path, demo_block):
    root, results = _tree(tmp_path, 0.0980001)
    changes = markers.render_tree(sources.load_results(results), root)
    assert {c.name for c in changes} == {"paper_square.fbl_row", "paper_square.fbl_offset",
                                         "README.md copy"}  # fmt: skip
    text = (root / "README.md").read_text()
    assert (
        "| fbl | 0.098 |" in text
        and "settles <!-- value: paper_square.fbl_offset -->0.098<" in text
    )
    assert (root / "docs" / "index.md").read_text().endswith(text)
    assert markers.render_tree(sources.load_results(results), root, write=False) == []


def test_check_fails_on_a_deliberately_changed_number(tmp_path, demo_block, monkeypatch, capsys):
    # The committed docs say 0.098 m; the code now gives 0.12 m: CI must fail and say where.
    root, results = _tree(tmp_path, 0.0980001)
    markers.render_tree(sources.load_results(results), root)

    def drifted(source, into, log=print, checking=False):
        record = json.loads((results / "paper_square.json").read_text())
        record["figures"]["controllers"]["fbl"]["z_ss_error_abs"] = 0.12
        return record

    monkeypatch.setattr(cli, "measure", drifted)
    monkeypatch.setitem(cli.SOURCES, "paper_square", sources.SOURCES["paper_square"])
    assert cli.check(["paper_square"], root=root, results_dir=results) == 1
    err = capsys.readouterr().err
    assert "README.md: paper_square.fbl_row would change" in err
    assert "-| fbl | 0.098 |" in err and "+| fbl | 0.12 |" in err
    assert "paper_square.fbl_offset" in err
    # The same figures as committed pass.
    monkeypatch.setattr(
        cli,
        "measure",
        lambda source, into, log=print, checking=False: json.loads(
            (results / "paper_square.json").read_text()
        ),
    )
    assert cli.check(["paper_square"], root=root, results_dir=results) == 0


def test_a_hand_edit_inside_a_block_is_caught(tmp_path, demo_block):
    root, results = _tree(tmp_path, 0.0980001)
    markers.render_tree(sources.load_results(results), root)
    readme = root / "README.md"
    readme.write_text(readme.read_text().replace("| fbl | 0.098 |", "| fbl | 0.077 |"))
    changes = markers.render_tree(sources.load_results(results), root, write=False)
    assert [c.name for c in changes][0] == "paper_square.fbl_row"


def test_timing_blocks_render_from_the_committed_results(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setitem(
        tables.BLOCKS,
        "demo.timing",
        tables.Block(
            "demo.timing", ("demo",), lambda r: calls.append(r["demo"]) or "t", timing=True
        ),
    )
    text = "<!-- generated: demo.timing -->\nt\n<!-- /generated: demo.timing -->\n"
    _, changes = markers.render_text(text, {"demo": "fresh"}, "x.md", timings={"demo": "committed"})
    assert calls == ["committed"] and changes == []


def test_unknown_or_unclosed_markers_are_errors():
    with pytest.raises(KeyError, match="no generator"):
        markers.render_text("<!-- generated: nope -->\n<!-- /generated: nope -->", {}, "x.md")
    with pytest.raises(ValueError, match="no matching closing"):
        markers.render_text("<!-- generated: sweep.short_names -->\n| a |\n", {}, "x.md")


@pytest.mark.parametrize(
    ("value", "sig", "text"),
    [(0.0980001, 2, "0.098"), (7.0e-5, 2, "7.0e-5"), (1846.2, 3, "1846"), (15800.0, 3, "1.58e4"),
     (0.0, 3, "0"), (None, 3, "–"), (13.824, 4, "13.82"), (-0.0599, 3, "-0.0599")],
)  # fmt: skip
def test_number_format(value, sig, text):
    assert tables.num(value, sig) == text


def test_the_committed_docs_are_what_the_committed_results_give():
    changes = markers.render_tree(sources.load_results(), write=False)
    assert not changes, "\n".join(c.describe() for c in changes) + (
        "\nregenerate with: python -m tools.gendocs render"
    )


def test_every_results_file_names_its_command_and_commit():
    for name, record in sources.load_results().items():
        assert name in sources.SOURCES, f"docs/results/{name}.json has no source"
        source = sources.SOURCES[name]
        # Its command, with the script arguments given to ``measure --script-args`` after it;
        # a deterministic source is measured exactly as the check re-runs it.
        command = record["command"]
        assert command == source.command or (
            not source.deterministic
            and source.kind == "script"
            and command.startswith(source.command + " ")
        ), (name, command)
        assert record["commit"] and record["date"] and record["machine"]["cores"]


def test_every_deterministic_source_the_readme_quotes_is_rechecked():
    # The list: paper square, beta table, Monte Carlo interval, tuned comparison,
    # memory realisation; all at full size (no reduced arguments).
    checked = {n for n, s in sources.SOURCES.items() if s.deterministic}
    assert {"paper_square", "beta_sensitivity", "monte_carlo_mass_wind", "tuned_comparison",
            "memory_realisation", "beta_mass_map"} <= checked  # fmt: skip
    assert all(not sources.SOURCES[n].args for n in checked)


def test_the_front_page_is_the_readme():
    readme = (ROOT / "README.md").read_text()
    assert (ROOT / "docs" / "index.md").read_text() == markers.front_page(readme)
    assert "](docs/" not in markers.front_page(readme)


def test_ci_checks_the_docs_after_the_gate():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    gate = next(i for i, line in enumerate(ci) if "gate.sh" in line and not line.startswith("#"))
    steps = [line for line in ci[gate:] if not line.startswith("#")]
    assert any("python -m tools.gendocs render --check" in s for s in steps)
    assert any("python -m tools.gendocs check --deterministic" in s for s in steps)
    assert any("mkdocs build --strict" in s for s in steps)
