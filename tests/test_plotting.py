"""Tests of the figures and the HTML report: files are valid images and show the Parquet data."""

from __future__ import annotations

import base64
import re

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

pytest.importorskip("matplotlib")

from quadsim.cli import app  # noqa: E402
from quadsim.plotting import load_run, make_figures, sweep_figure  # noqa: E402

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
runner = CliRunner()


def _scenario(mass: float, name: str) -> dict:
    return {
        "name": name,
        "duration": 1.0,
        "dt": 0.002,
        "vehicle": "paper_2kg",
        "plant": {"mass": mass},
        "trajectory": {
            "type": "hover",
            "position": [0.0, 0.0, 2.0],
            "step": {"time": 0.2, "position": [0.5, 0.3, 2.5], "transition_time": 0.5},
        },
        "controllers": ["fbl_paper", "fosmc_paper"],
        "output": {"decimation": 5},
    }


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """Exact (2 kg) and uncertain (4 kg) mass, 1 s each, written as ``quadsim run`` does."""
    from quadsim.io import write_run
    from quadsim.schema import scenario_from_dict
    from quadsim.simulation import simulate

    out = tmp_path_factory.mktemp("results")
    folders = []
    for mass, name in ((2.0, "exact"), (4.0, "uncertain")):
        folders.append(write_run(simulate(scenario_from_dict(_scenario(mass, name))), out))
    return folders


def test_position_lines_equal_parquet_data(two_runs):
    runs = [load_run(f) for f in two_runs]
    figures = make_figures(runs)
    assert set(figures) == {
        "position_z",
        "position_x",
        "position_y",
        "path_3d",
        "path_top",
        "inputs",
    }
    for run in runs:
        ts = pd.read_parquet(run.folder / "timeseries.parquet")
        for controller in ("fbl", "fosmc"):
            lane = ts[ts.controller == controller].sort_values("t")
            for axis in "xyz":
                lines = {
                    ln.get_gid(): ln
                    for ax in figures[f"position_{axis}"].axes
                    for ln in ax.get_lines()
                }
                line = lines[f"{run.name}/{controller}/{axis}"]
                np.testing.assert_array_equal(line.get_xdata(), lane["t"].to_numpy())
                np.testing.assert_array_equal(line.get_ydata(), lane[axis].to_numpy())
            inputs = {ln.get_gid(): ln for ax in figures["inputs"].axes for ln in ax.get_lines()}
            bands = {c.get_gid(): c for ax in figures["inputs"].axes for c in ax.collections}
            for signal in ("u1", "u_phi", "u_theta", "u_psi"):
                np.testing.assert_array_equal(
                    inputs[f"{run.name}/{controller}/{signal}"].get_ydata(), lane[signal]
                )
                # the shaded range is the table's min/max: its outline runs along the maxima
                # and back along the minima (fill_between closes the polygon at both ends)
                outline = bands[f"{run.name}/{controller}/{signal}/range"].get_paths()[0]
                y = outline.vertices[:, 1]
                assert np.isin(lane[f"{signal}_max"], y).all()
                assert np.isin(lane[f"{signal}_min"], y).all()
                assert y.max() == lane[f"{signal}_max"].max()
                assert y.min() == lane[f"{signal}_min"].min()
            path = {ln.get_gid(): ln for ln in figures["path_3d"].axes[0].get_lines()}
            xs, ys, zs = path[f"{run.name}/{controller}/path"].get_data_3d()
            np.testing.assert_array_equal(np.c_[xs, ys, zs], lane[["x", "y", "z"]].to_numpy())
    # One panel per controller, each titled as in the paper, with units on the axes.
    z_axes = figures["position_z"].axes
    assert [ax.get_title() for ax in z_axes] == ["Position Z of FBL", "Position Z of FOSMC"]
    assert z_axes[0].get_ylabel() == "z [m]" and z_axes[0].get_xlabel() == "time t [s]"
    labels = [t.get_text() for t in z_axes[0].get_legend().get_texts()]
    assert labels == ["reference", "z m = 2 kg (exact)", "z m = 4 kg (design 2 kg)"]


def test_plot_command_writes_valid_png_and_svg(two_runs, tmp_path):
    out = tmp_path / "figs"
    args = ["plot", *map(str, two_runs), "--out", str(out), "--format", "png,svg"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    names = {"position_z", "position_x", "position_y", "path_3d", "path_top", "inputs"}
    assert {p.name for p in out.iterdir()} == {f"{n}.{e}" for n in names for e in ("png", "svg")}
    for name in names:
        png = (out / f"{name}.png").read_bytes()
        assert png.startswith(PNG_MAGIC)
        assert 5_000 < len(png) < 200_000
        # IHDR: width and height at dpi 100 equal the figure size in inches x 100.
        width, height = int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")
        assert 300 <= width <= 1200 and 300 <= height <= 900
        svg = (out / f"{name}.svg").read_text()
        assert (
            svg.lstrip().startswith("<?xml") and "<svg" in svg and svg.rstrip().endswith("</svg>")
        )


def test_bad_format_and_folder_exit_2(two_runs, tmp_path):
    bad = runner.invoke(app, ["plot", str(two_runs[0]), "-o", str(tmp_path), "-f", "gif"])
    assert bad.exit_code == 2 and "gif" in bad.output and "png" in bad.output
    missing = runner.invoke(app, ["plot", str(tmp_path / "none"), "-o", str(tmp_path)])
    assert missing.exit_code == 2 and "summary.parquet" in missing.output


def test_sweep_figure_median_and_band():
    # Three replicates per parameter value: the line is the median, the band min..max.
    rows = []
    for mass in (2.0, 3.0, 4.0):
        for rep, noise in enumerate((-0.1, 0.0, 0.3)):
            for controller, slope in (("fbl", 1.0), ("fosmc", 0.1)):
                rows.append(
                    {
                        "scenario": "s",
                        "controller": controller,
                        "param_mass": mass,
                        "param_seed": rep,
                        "status": "ok",
                        "z_ss_error_pct": slope * (mass - 2.0) + noise,
                    }
                )
    rows.append(
        {
            "scenario": "s",
            "controller": "fbl",
            "param_mass": 4.0,
            "param_seed": 9,
            "status": "failed",
            "z_ss_error_pct": 1e9,
        }
    )
    fig = sweep_figure(pd.DataFrame(rows), "z_ss_error_pct", "param_mass")
    ax = fig.axes[0]
    lines = {ln.get_gid(): ln for ln in ax.get_lines()}
    np.testing.assert_allclose(lines["fbl/z_ss_error_pct/median"].get_ydata(), [0.0, 1.0, 2.0])
    np.testing.assert_allclose(lines["fosmc/z_ss_error_pct/median"].get_ydata(), [0.0, 0.1, 0.2])
    band = ax.collections[0].get_paths()[0].vertices
    # The band of fbl spans median - 0.1 .. median + 0.3 at every parameter value.
    assert band[:, 1].min() == pytest.approx(-0.1) and band[:, 1].max() == pytest.approx(2.3)
    assert ax.get_xlabel() == "mass [kg]" and ax.get_ylabel() == "z_ss_error_pct [%]"


def test_report_is_self_contained(two_runs, tmp_path):
    out = tmp_path / "report.html"
    result = runner.invoke(app, ["report", *map(str, two_runs), "--out", str(out)])
    assert result.exit_code == 0, result.output
    text = out.read_text()
    images = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', text)
    assert len(images) == 6
    assert all(base64.b64decode(img).startswith(PNG_MAGIC) for img in images)
    assert not re.search(r'(src|href)="(?!data:)', text)  # nothing loaded from elsewhere
    assert "z_ss_error_pct" in text and "git_commit" in text and "paper_2kg" in text
