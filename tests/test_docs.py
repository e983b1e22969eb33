"""The README's commands, .ci/run and the generated docs agree with the code."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from quadsim.schema import load_scenario
from quadsim.schema.reference import reference_markdown

ROOT = Path(__file__).resolve().parents[1]


def _quickstart_commands() -> list[str]:
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Quickstart", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"```(?:bash|sh)?\n(.*?)```", section, re.S)
    assert block, "README quickstart has no code block"
    return [
        line.strip()
        for line in block.group(1).splitlines()
        if line.strip() and not line.strip().startswith("#")
    ]


def test_quickstart_is_two_commands_install_run_and_install_test():
    commands = _quickstart_commands()
    assert len(commands) == 2, commands
    run, test = commands
    assert "pip install" in run and "quadsim run scenarios/paper_square.yaml" in run
    assert "pip install" in test and "[test]" in test and "pytest" in test


def test_ci_runs_the_readme_test_command_verbatim():
    test_command = _quickstart_commands()[1]
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    marker = ci.index("# quickstart-test:")
    assert ci[marker + 1].strip() == test_command
    assert any(line.startswith("ruff check") for line in ci)


def test_scenario_reference_is_generated_from_the_schema():
    committed = (ROOT / "docs" / "scenario_reference.md").read_text()
    assert committed == reference_markdown(), (
        "docs/scenario_reference.md is stale; regenerate it with "
        "python -c 'from quadsim.schema.reference import reference_markdown as r; "
        'open("docs/scenario_reference.md", "w").write(r())\''
    )


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").rglob("*.yaml")), ids=str)
def test_shipped_scenarios_validate(path: Path):
    if (
        "sweeps" in path.parts
        or "studies" in path.parts
        or (path.parent.name == "ci" and path.name.startswith("baseline"))
    ):
        pytest.skip("sweep, study and baseline files have their own schema")
    load_scenario(path)
