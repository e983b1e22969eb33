"""A run whose records cannot fit in memory is refused before anything is allocated."""

from __future__ import annotations

import pytest
from support import make_scenario
from typer.testing import CliRunner

from quadsim.cli.app import app
from quadsim.foundation.errors import ScenarioError
from quadsim.simulation import batch as simulation


def test_bytes_per_lane_counts_records_and_operators():
    scenario = make_scenario(duration=1.0)
    samples = scenario.n_steps + 1
    fbl = simulation.bytes_per_lane(scenario, "fbl")
    fosmc = simulation.bytes_per_lane(scenario, "fosmc")
    assert fbl == 8 * samples * simulation.RECORD_DOUBLES
    # four sliding variables recorded, two four-channel exact operators held
    assert fosmc > fbl + 8 * samples * 4 + 2 * 4 * 16 * samples
    longer = make_scenario(duration=2.0)
    assert simulation.bytes_per_lane(longer, "fosmc") == pytest.approx(
        fosmc * (longer.n_steps + 1) / samples, rel=1e-6
    )


def test_oversized_run_is_refused_naming_duration(monkeypatch):
    scenario = make_scenario(duration=2.0)
    need = sum(simulation.bytes_per_lane(scenario, c.type) for c in scenario.controllers)
    monkeypatch.setattr(simulation, "_available_memory", lambda: int(need))  # 80 % < need
    with pytest.raises(ScenarioError, match="duration") as error:
        simulation.BatchSimulation([scenario])
    assert "GiB" in str(error.value) and "--max-memory" in str(error.value)


def test_cli_refuses_it_with_exit_2_and_writes_nothing(monkeypatch, tmp_path):
    monkeypatch.setattr(simulation, "_available_memory", lambda: 1024)
    scenario = tmp_path / "s.yaml"
    scenario.write_text(
        "name: big\nduration: 1.0\ndt: 0.002\nvehicle: paper_2kg\n"
        "trajectory: {type: hover, position: [0, 0, 1]}\ncontrollers: [fbl_paper]\n"
    )
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["run", str(scenario), "--out", str(out), "--quiet"])
    assert result.exit_code == 2, result.output
    assert "duration" in result.output and "Traceback" not in result.output
    assert not out.exists() or not any(out.iterdir())
