"""A diverged run is reported by the CLI, and fails it on request."""

from __future__ import annotations

import pandas as pd
import pytest
from typer.testing import CliRunner

from quadsim.cli.app import app

# A 1 m step in x needs a few degrees of tilt; a 1 degree envelope is left within 0.1 s.
SCENARIO = """\
name: tilt_envelope
duration: 0.3
dt: 0.005
vehicle: paper_2kg
trajectory:
  type: hover
  position: [0.0, 0.0, 2.0]
  step: {time: 0.05, position: [1.0, 0.0, 2.0], transition_time: 0.1}
controllers: [fbl_paper, fosmc_paper]
envelope: {tilt_deg: 1.0}
"""


@pytest.fixture
def scenario(tmp_path):
    path = tmp_path / "tilt.yaml"
    path.write_text(SCENARIO)
    return path


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.mark.parametrize("fail, code", [(False, 0), (True, 1)])
def test_run_lists_diverged_lanes_and_fails_on_request(scenario, tmp_path, fail, code):
    out = tmp_path / "o"
    result = invoke("run", scenario, "-o", out, "-q", *(["--fail-on-divergence"] if fail else []))
    assert result.exit_code == code, result.output
    (folder,) = list(out.iterdir())  # results are written either way
    summary = pd.read_parquet(folder / "summary.parquet")
    assert summary["diverged"].all()
    text = " ".join(result.output.split())
    assert "diverged: 2 of 2 run(s)" in text
    for row in summary.itertuples():
        assert f"tilt_envelope / {row.controller} at t = {row.t_diverged:.4g} s" in text
        assert 0.05 < row.t_diverged < 0.3


def test_sweep_lists_only_the_diverged_points(scenario, tmp_path):
    out = tmp_path / "o"
    args = ["sweep", scenario, "-o", out, "-q", "-p", "envelope.tilt_deg=1,89"]
    result = invoke(*args)
    assert result.exit_code == 0, result.output
    text = " ".join(result.output.split())
    assert "diverged: 2 of 4 run(s)" in text
    assert "point 0 (envelope.tilt_deg=1) / fbl at t = " in text
    assert "point 0 (envelope.tilt_deg=1) / fosmc at t = " in text
    assert "point 1 (" not in text
    again = invoke(*args, "--fail-on-divergence")  # resumes (nothing to run) and fails
    assert again.exit_code == 1, again.output
    healthy = invoke("sweep", scenario, "-o", out, "-q", "-p", "envelope.tilt_deg=89,90",
                     "--fail-on-divergence")  # fmt: skip
    assert healthy.exit_code == 0, healthy.output
    assert "diverged:" not in healthy.output
