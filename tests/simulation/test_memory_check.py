"""What a lane costs, and a run that cannot fit in memory is refused before anything is
allocated."""

from __future__ import annotations

import pytest
from support import make_scenario
from typer.testing import CliRunner

from quadsim.cli.app import app
from quadsim.controllers import controller_types
from quadsim.foundation.errors import ScenarioError
from quadsim.fractional.factory import memory_per_sample
from quadsim.simulation import batch as simulation
from quadsim.simulation import memory
from quadsim.simulation.records import series_doubles


def test_without_series_a_lane_does_not_grow_with_the_run():
    short, long = make_scenario(duration=1.0), make_scenario(duration=8.0)
    # FBL holds nothing per sample; FOSMC with soe holds a fixed number of modes.
    assert memory.bytes_per_lane(short, "fbl", None) == memory.bytes_per_lane(long, "fbl", None)
    soe = {"fractional": {"method": "soe"}}
    assert memory.bytes_per_lane(make_scenario(duration=1.0, **soe), "fosmc", None) == (
        memory.bytes_per_lane(make_scenario(duration=8.0, **soe), "fosmc", None)
    )
    # Exact GL (partitioned): the operators' histories alone grow, by their own cost (four
    # channels' history and far field, and the weight spectra of the lane's order).
    per_channel, per_order = memory_per_sample("partitioned", 1)
    per_sample = controller_types()["fosmc"].n_fractional * (4 * per_channel + per_order)
    assert per_sample == 2 * (4 * 16 + 32)
    grown = memory.bytes_per_lane(long, "fosmc", None) - memory.bytes_per_lane(short, "fosmc", None)
    assert grown == pytest.approx(per_sample * (long.n_steps - short.n_steps))


def test_a_time_series_costs_its_kept_samples():
    quiet = make_scenario(duration=2.0, output={"timeseries": False})
    written = make_scenario(duration=2.0, output={"timeseries": True, "decimation": 10})
    kept = written.n_steps // 10 + 1
    extra = memory.bytes_per_lane(written, "fbl") - memory.bytes_per_lane(quiet, "fbl")
    # the series (with the input extremes) and the table made of it
    doubles = series_doubles(3, rotors=False, sensors=False, extremes=True)
    assert extra == 8 * kept * (2 * doubles + memory.TABLE_DOUBLES)
    # the full-rate records: every sample, no table
    full = memory.bytes_per_lane(quiet, "fbl", "full") - memory.bytes_per_lane(quiet, "fbl", None)
    doubles = series_doubles(3, rotors=False, sensors=False, extremes=False)
    assert full == 8 * (quiet.n_steps + 1) * doubles
    # a sweep's series every 5 samples, and its own table
    sweep = memory.bytes_per_lane(quiet, "fbl", 5) - memory.bytes_per_lane(quiet, "fbl", None)
    assert sweep == 8 * (quiet.n_steps // 5 + 1) * (doubles + memory.SWEEP_TABLE_DOUBLES)


def test_oversized_run_is_refused_naming_duration(monkeypatch):
    scenario = make_scenario(duration=2.0)
    need = memory.batch_bytes([scenario])
    monkeypatch.setattr(memory, "SMALL_SHARE", 0.0)  # check even this small a run
    monkeypatch.setattr(memory, "_available_memory", lambda: int(need))  # 80 % < need
    with pytest.raises(ScenarioError, match="duration") as error:
        simulation.BatchSimulation([scenario])
    assert "GiB" in str(error.value) and "--max-memory" in str(error.value)


def test_full_rate_records_are_checked_for_what_they_keep(monkeypatch):
    # Room for the run without series, not for its full-rate records.
    scenario = make_scenario(duration=2.0, output={"timeseries": False})
    room = memory.batch_bytes([scenario], "full") / 0.9
    assert memory.batch_bytes([scenario]) < 0.8 * room
    monkeypatch.setattr(memory, "SMALL_SHARE", 0.0)
    monkeypatch.setattr(memory, "_available_memory", lambda: int(room))
    sim = simulation.BatchSimulation([scenario])
    with pytest.raises(ScenarioError, match="full-rate records"):
        sim.run()


def test_cli_refuses_it_with_exit_2_and_writes_nothing(monkeypatch, tmp_path):
    monkeypatch.setattr(memory, "SMALL_SHARE", 0.0)
    monkeypatch.setattr(memory, "_available_memory", lambda: 1024)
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


def test_a_small_batch_is_not_checked_against_the_memory_available(monkeypatch):
    # Reading /proc/meminfo costs a tenth of a one-lane run; a batch below 1 % of the
    # physical memory fits wherever quadsim runs at all.
    def unread() -> int:
        raise AssertionError("read the memory available")

    monkeypatch.setattr(memory, "_available_memory", unread)
    scenario = make_scenario(duration=0.2)
    assert memory.batch_bytes([scenario]) < memory.SMALL_SHARE * memory.physical_memory()
    simulation.BatchSimulation([scenario])


def test_a_batch_costed_from_its_read_fields_costs_what_its_runs_cost_one_by_one():
    runs = [
        make_scenario(),
        make_scenario(controllers=["fbl_paper", "fosmc_paper"]),
        make_scenario(output={"timeseries": True, "decimation": 4}),
        make_scenario(vehicle="os4", rotors={"enabled": True}, output={"timeseries": True}),
        make_scenario(sensors={"noise_std": {"position": 0.01}}, output={"timeseries": True}),
        make_scenario(wind={"turbulence": {"intensity": "light"}}),
        make_scenario(trajectory={"type": "hover", "position": [0.0, 0.0, 3.0]}),
        make_scenario(),
        # as the rotor and sensor runs, without them
        make_scenario(vehicle="os4", output={"timeseries": True}),
        make_scenario(output={"timeseries": True}),
    ]
    fields = [[getattr(r, f) for r in runs] for f in ("controllers", "rotors", "sensors")]
    outputs, winds = [r.output for r in runs], [r.wind for r in runs]
    keys = [memory.trajectory_json(r.trajectory) for r in runs]
    for some in (runs, runs[:1], runs[2:5], runs[::-1], [runs[8], runs[3]], runs[9:3:-5]):
        chosen = [runs.index(r) for r in some]
        read = [[column[i] for i in chosen] for column in (*fields, outputs, winds, keys)]
        assert memory.batch_runs_bytes(some, *read) == memory.batch_bytes(some)
