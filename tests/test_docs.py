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


def test_ci_runs_both_readme_commands_verbatim_and_in_order():
    run_command, test_command = _quickstart_commands()
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    run_at, test_at = ci.index("# quickstart-run:"), ci.index("# quickstart-test:")
    assert run_at < test_at
    assert ci[run_at + 1].strip() == run_command
    assert ci[test_at + 1].strip() == test_command
    assert any(line.startswith("ruff check") for line in ci)
    assert any("quadsim --version" in line and "cd /tmp" in line for line in ci)


def test_scenario_reference_is_generated_from_the_schema():
    committed = (ROOT / "docs" / "scenario_reference.md").read_text()
    assert committed == reference_markdown(), (
        "docs/scenario_reference.md is stale; regenerate it with "
        "python -c 'from quadsim.schema.reference import reference_markdown as r; "
        'open("docs/scenario_reference.md", "w").write(r())\''
    )


def _top_keys(path: Path) -> set[str]:
    import yaml

    data = yaml.safe_load(path.read_text())
    return set(data) if isinstance(data, dict) else set()


def _is_sweep(path: Path) -> bool:
    """Sweep files have a ``sweep:`` block (or ``params``)."""
    return bool({"sweep", "params"} & _top_keys(path))


def _is_tune_study(path: Path) -> bool:
    """Tuning studies (quadsim tune) have a ``tune:`` block or a list of ``tunes``."""
    return bool({"tune", "tunes", "controllers_to_tune", "study"} & _top_keys(path))


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").rglob("*.yaml")), ids=str)
def test_shipped_scenarios_validate(path: Path):
    if (
        _is_sweep(path)
        or _is_tune_study(path)
        or (path.parent.name == "ci" and path.name.startswith("baseline"))
    ):
        pytest.skip("sweep, tuning-study and baseline files have their own schema")
    load_scenario(path)


@pytest.mark.parametrize(
    "path",
    sorted(
        p
        for p in [
            *(ROOT / "scenarios" / "sweeps").glob("*.yaml"),
            *(ROOT / "scenarios" / "studies").glob("*.yaml"),
        ]
        if _is_sweep(p)
    ),
    ids=str,
)
def test_shipped_sweeps_and_studies_expand(path: Path):
    from quadsim.experiments.sweep import expand, load_sweep

    # Expansion validates every point with the schema (and the paired comparisons).
    plan = expand(*load_sweep(path))
    assert plan.n_points >= 1 and plan.spec.name == path.stem


def test_shipped_studies_are_the_ones_the_readme_describes():
    from quadsim.experiments.sweep import expand, load_sweep

    mc = expand(*load_sweep(ROOT / "scenarios/studies/monte_carlo_mass_wind.yaml"))
    assert mc.n_points == 1000 and mc.spec.sample_seeds
    assert mc.base.vehicle.mass == 2.0 and mc.base.wind.turbulence.model == "dryden"
    assert [c.name for c in mc.base.controllers] == ["fbl", "fosmc", "robust_fosmc"]
    masses = mc.points["param_mass"]
    assert 1.5 <= masses.min() and masses.max() <= 5.0
    assert mc.points["param_seed"].tolist() == list(range(1000))  # one wind per draw
    grid = expand(*load_sweep(ROOT / "scenarios/studies/beta_mass_map.yaml"))
    assert grid.points["param_beta"].nunique() >= 20 and grid.points["param_mass"].nunique() >= 20


def test_readme_is_a_front_page_a_newcomer_reads():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 200
    # The site is built with --strict: the README (docs/index.md) links only into docs/ or out.
    for target in re.findall(r"\]\(([^)]+)\)", readme):
        assert target.startswith(("docs/", "http://", "https://", "#")), target
        path = target.split("#")[0]
        assert not path.startswith("docs/") or (ROOT / path).exists(), target


def test_sweep_short_names_table_matches_the_registry():
    from quadsim.controllers import controller_types
    from quadsim.schema.targets import _FIELD_ALIASES

    readme = (ROOT / "docs" / "sweeps.md").read_text()
    block = readme.split("<!-- sweep-short-names", 1)[1].split("<!-- /sweep-short-names -->")[0]
    listed = {}
    for row in block.splitlines():
        match = re.match(r"\| `([^`]+)` \| (.*) \|$", row)
        if match:
            listed[match.group(1)] = match.group(2)
    expected: dict[str, str] = {}
    types: dict[str, list[str]] = {}
    for type_name, cls in controller_types().items():
        if not cls.__module__.startswith("quadsim."):
            continue  # installed plugins add their own short names
        for short, field in cls.sweep_names.items():
            types.setdefault(short, []).append(type_name)
            expected[short] = field
    for short, field in expected.items():
        kinds = ", ".join(f"`{t}`" for t in types[short])
        assert listed.pop(short) == f"`{field}` of every {kinds} controller", short
    for short, path in _FIELD_ALIASES.items():
        assert listed.pop(short) == f"`{path}`", short
    assert not listed, f"docs/sweeps.md lists short names the code does not have: {sorted(listed)}"


def _option_rows() -> list[tuple[list[str], str, str, str]]:
    """(commands, option, allowed, source) of the table in docs/command_line.md."""
    text = (ROOT / "docs" / "command_line.md").read_text()
    rows = []
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and cells[1].startswith("`--"):
            commands, option, allowed, source = cells
            rows.append(([c.strip() for c in commands.split(",")], option.strip("`"), allowed,
                         source.strip("`")))  # fmt: skip
    return rows


def test_command_line_doc_states_the_librarys_ranges():
    import importlib

    import typer.main

    from quadsim.cli.app import app
    from quadsim.foundation.ranges import Choices, Range

    rows = _option_rows()
    assert len(rows) >= 19
    commands = typer.main.get_command(app).commands
    for names, option, allowed, source in rows:
        module, _, attribute = source.partition(":")
        owner = importlib.import_module(module)
        if "." in attribute:  # Model.field: the field's bounds or Literal values
            model, field = attribute.split(".")
            annotation = str(getattr(owner, model).model_fields[field].annotation)
            kind = Choices if "Literal" in annotation else Range
            limits = kind.of_field(getattr(owner, model), field)
        else:
            limits = getattr(owner, attribute)
        assert allowed.startswith(limits.describe()), (option, allowed, limits.describe())
        for name in names:
            assert option in {p.opts[0] for p in commands[name].params}, (name, option)
