"""Tests of the figures and the HTML report: valid files that show the Parquet tables' data."""

from __future__ import annotations

import base64
import re

import numpy as np
import pandas as pd
import pytest
from matplotlib.colors import LogNorm, to_hex
from typer.testing import CliRunner

pytest.importorskip("matplotlib")

from support import make_scenario  # noqa: E402

from quadsim.cli.app import app  # noqa: E402
from quadsim.results.plotting import controller_color, load_run, make_figures, sweep_figure

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
runner = CliRunner()
RUN_FIGURES = ("position_z", "position_x", "position_y", "tracking_error", "path_3d")
RUN_FIGURES += ("path_top", "inputs")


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
    from quadsim.results.folders import write_run
    from quadsim.schema import scenario_from_dict
    from quadsim.simulation.batch import simulate

    out = tmp_path_factory.mktemp("results")
    folders = []
    for mass, name in ((2.0, "exact"), (4.0, "uncertain")):
        folders.append(write_run(simulate(scenario_from_dict(_scenario(mass, name))), out))
    return folders


def _gids(fig, kind="lines"):
    out = {}
    for ax in fig.axes:
        for artist in ax.get_lines() if kind == "lines" else ax.collections:
            if artist.get_gid():
                out[artist.get_gid()] = artist
    return out


def test_run_figures_show_the_parquet_data_with_one_colour_per_controller(two_runs):
    runs = [load_run(f) for f in two_runs]
    figures = make_figures(runs)
    # File names carry the study: the scenario names.
    assert set(figures) == {f"exact_vs_uncertain_{n}" for n in RUN_FIGURES}
    fig = lambda n: figures[f"exact_vs_uncertain_{n}"]  # noqa: E731
    for run in runs:
        ts = pd.read_parquet(run.folder / "timeseries.parquet")
        for controller in ("fbl", "fosmc"):
            lane = ts[ts.controller == controller].sort_values("t")
            for axis in "xyz":
                line = _gids(fig(f"position_{axis}"))[f"{run.name}/{controller}/{axis}"]
                np.testing.assert_array_equal(line.get_xdata(), lane["t"].to_numpy())
                np.testing.assert_array_equal(line.get_ydata(), lane[axis].to_numpy())
                assert to_hex(line.get_color()) == controller_color(controller).lower()
                error = _gids(fig("tracking_error"))[f"{run.name}/{controller}/e_{axis}"]
                np.testing.assert_array_equal(error.get_ydata(), np.abs(lane[f"e_{axis}"]))
                assert to_hex(error.get_color()) == controller_color(controller).lower()
            inputs = _gids(fig("inputs"))
            bands = _gids(fig("inputs"), "collections")
            for signal in ("u1", "u_phi", "u_theta", "u_psi"):
                line = inputs[f"{run.name}/{controller}/{signal}"]
                # The line is the centre of each window's range, the band the range.
                centre = 0.5 * (lane[f"{signal}_min"] + lane[f"{signal}_max"])
                np.testing.assert_array_equal(line.get_ydata(), centre.to_numpy())
                band = bands[f"{run.name}/{controller}/{signal}/range"]
                # The band is behind every line, so it hides no signal.
                assert band.get_zorder() < line.get_zorder()
                # fill_between's outline runs along the maxima and back along the minima.
                y = band.get_paths()[0].vertices[:, 1]
                assert np.isin(lane[f"{signal}_max"], y).all()
                assert np.isin(lane[f"{signal}_min"], y).all()
            path = _gids(fig("path_3d"))[f"{run.name}/{controller}/path"]
            xs, ys, zs = path.get_data_3d()
            np.testing.assert_array_equal(np.c_[xs, ys, zs], lane[["x", "y", "z"]].to_numpy())
    # Controllers and runs share one axes; units on the axes; legend outside the data.
    z = fig("position_z")
    assert len(z.axes) == 1 and len(z.axes[0].get_lines()) == 1 + 2 * 2
    assert z.axes[0].get_ylabel() == "z [m]" and z.axes[0].get_xlabel() == "time t [s]"
    assert z.axes[0].get_legend() is None and len(z.legends) == 1
    labels = [t.get_text() for t in z.legends[0].get_texts()]
    assert labels == ["reference", "fbl", "fosmc", "m = 2 kg (exact)", "m = 4 kg (design 2 kg)"]
    # The exact plant's altitude error is ~1e-12 m and the 4 kg one ~0.1 m: log scale.
    errors = fig("tracking_error").axes
    assert errors[2].get_yscale() == "log" and errors[2].get_ylabel() == "|e_z| [m], log"


def test_plot_command_writes_valid_png_and_svg(two_runs, tmp_path):
    out = tmp_path / "figs"
    args = ["plot", *map(str, two_runs), "--out", str(out), "--format", "png,svg"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    names = {f"exact_vs_uncertain_{n}" for n in RUN_FIGURES}
    assert {p.name for p in out.iterdir()} == {f"{n}.{e}" for n in names for e in ("png", "svg")}
    for name in names:
        png = (out / f"{name}.png").read_bytes()
        assert png.startswith(PNG_MAGIC)
        assert 5_000 < len(png) < 250_000
        # IHDR: width and height at dpi 100 equal the figure size in inches x 100.
        width, height = int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")
        assert 300 <= width <= 1200 and 300 <= height <= 900
        svg = (out / f"{name}.svg").read_text()
        assert (
            svg.lstrip().startswith("<?xml") and "<svg" in svg and svg.rstrip().endswith("</svg>")
        )
    named = runner.invoke(
        app, ["plot", str(two_runs[0]), "-o", str(tmp_path / "n"), "--name", "fig3"]
    )
    assert named.exit_code == 0 and (tmp_path / "n" / "fig3_inputs.png").is_file()


def test_the_library_takes_one_format_as_a_string(two_runs, tmp_path):
    """``formats="svg"`` is the format svg, for plot_results and save_figures alike (a string
    is a sequence of its letters, which are no formats)."""
    from quadsim.results.plotting import plot_results, save_figures

    paths = plot_results([two_runs[0]], tmp_path / "one", formats="svg")
    assert paths and {p.suffix for p in paths} == {".svg"}
    assert sorted(p.name for p in (tmp_path / "one").iterdir()) == sorted(p.name for p in paths)
    figures = make_figures([load_run(two_runs[0])])
    saved = save_figures(figures, tmp_path / "two", "pdf")
    assert [p.name for p in saved] == [f"{name}.pdf" for name in figures]
    assert all(p.read_bytes().startswith(b"%PDF") for p in saved)


def test_bad_format_metric_and_folder_exit_2(two_runs, tmp_path):
    bad = runner.invoke(app, ["plot", str(two_runs[0]), "-o", str(tmp_path), "-f", "gif"])
    assert bad.exit_code == 2 and "gif" in bad.output and "png" in bad.output
    missing = runner.invoke(app, ["plot", str(tmp_path / "none"), "-o", str(tmp_path)])
    assert missing.exit_code == 2 and "summary.parquet" in missing.output


def test_sweep_figure_median_and_band():
    # Three rows per parameter value: the line is the median, the band min..max.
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
    fig = sweep_figure(pd.DataFrame(rows), "z_ss_error_pct", "param_mass", make_scenario())
    ax = fig.axes[0]
    lines = {ln.get_gid(): ln for ln in ax.get_lines()}
    np.testing.assert_allclose(lines["fbl/z_ss_error_pct/median"].get_ydata(), [0.0, 1.0, 2.0])
    np.testing.assert_allclose(lines["fosmc/z_ss_error_pct/median"].get_ydata(), [0.0, 0.1, 0.2])
    band = ax.collections[0].get_paths()[0].vertices
    # The band of fbl spans median - 0.1 .. median + 0.3 at every parameter value.
    assert band[:, 1].min() == pytest.approx(-0.1) and band[:, 1].max() == pytest.approx(2.3)
    assert ax.get_xlabel() == "mass [kg]" and ax.get_ylabel() == "z_ss_error_pct [%]"


# -- sweeps: drawn from summary, statistics and paired.parquet ----------------------------------


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory):
    """A 1-D sweep with replicates, a 2-D grid and a Monte Carlo, short and in calm air."""
    from support import SWEEP_BASE as BASE

    from quadsim.experiments.sweep import SweepSpec, expand
    from quadsim.experiments.sweep_run import run_sweep
    from quadsim.schema import scenario_from_dict

    out = tmp_path_factory.mktemp("sweeps")
    base = scenario_from_dict(
        {**BASE, "wind": {"constant": [1.0, 0.0, 0.0], "turbulence": {"intensity": "severe"}}}
    )
    specs = {
        "line": SweepSpec(name="line", params={"mass": "2,3,4"}, replicates=3),
        "grid": SweepSpec(name="grid", params={"beta": "0.2,0.5,0.8", "mass": "1.5,2,4,6"}),
        "mc": SweepSpec(
            name="mc", params={"mass": "uniform(1.5,5)"}, samples=12, sample_seeds=True
        ),
    }
    return {key: run_sweep(expand(spec, base), out).folder for key, spec in specs.items()}


def test_trend_figure_is_the_mean_and_interval_of_statistics(sweeps):
    run = load_run(sweeps["line"])
    figures = make_figures([run], metrics=["z_rmse", "u1_chattering"])
    assert set(figures) == {"line_z_rmse_vs_mass", "line_u1_chattering_vs_mass"}
    stats = pd.read_parquet(sweeps["line"] / "statistics.parquet")
    summary = pd.read_parquet(sweeps["line"] / "summary.parquet")
    ax = figures["line_z_rmse_vs_mass"].axes[0]
    for controller in ("fbl", "fosmc"):
        line = _gids(figures["line_z_rmse_vs_mass"])[f"{controller}/z_rmse/mean"]
        # The drawn mean is the mean over the three replicates in summary.parquet.
        expected = summary[summary.controller == controller].groupby("param_mass")["z_rmse"]
        np.testing.assert_allclose(line.get_ydata(), expected.mean().to_numpy(), rtol=1e-12)
        band = _gids(figures["line_z_rmse_vs_mass"], "collections")[f"{controller}/z_rmse/ci"]
        rows = stats[(stats.controller == controller) & (stats.metric == "z_rmse")]
        y = band.get_paths()[0].vertices[:, 1]
        assert np.isin(rows["ci_low"], y).all() and np.isin(rows["ci_high"], y).all()
    assert ax.get_xlabel() == "mass [kg]" and ax.get_ylabel().startswith("z_rmse [m]")
    assert "mean of 3 runs, 95 % t interval" in ax.get_title()


def test_map_cells_are_the_summary_values_on_one_shared_scale(sweeps):
    run = load_run(sweeps["grid"])
    figures = make_figures([run], metrics=["z_ss_error_abs"])
    fig = figures["grid_map_z_ss_error_abs"]
    summary = pd.read_parquet(sweeps["grid"] / "summary.parquet")
    meshes = _gids(fig, "collections")
    norms = set()
    for controller in ("fbl", "fosmc"):
        mesh = meshes[f"{controller}/z_ss_error_abs/map"]
        expected = summary[summary.controller == controller].pivot_table(
            index="param_beta", columns="param_mass", values="z_ss_error_abs"
        )
        np.testing.assert_array_equal(mesh.get_array().reshape(3, 4), expected.to_numpy())
        norms.add(id(mesh.norm))
    assert len(norms) == 1  # one colour scale for both panels
    values = summary["z_ss_error_abs"].to_numpy()
    log = values.max() / values.min() >= 100
    assert isinstance(next(iter(meshes.values())).norm, LogNorm) == log
    label = fig.axes[-1].get_ylabel()
    scale = "log" if log else "linear"
    assert "z_ss_error_abs [m]" in label and f"{scale} scale shared by all panels" in label
    assert fig.axes[0].get_ylabel() == "beta [-]" and fig.axes[0].get_xlabel() == "mass [kg]"


def test_map_colour_scale_is_logarithmic_over_decades(tmp_path):
    from quadsim.experiments.statistics import describe
    from quadsim.results.plotting import RunData, map_figure

    rows = [
        {"point": i, "param_beta": b, "param_mass": m, "controller": c, "diverged": False,
         "z_rmse": (1e-5 if c == "fosmc" else 1e-1) * m * (1 + b)}
        for i, (b, m) in enumerate((b, m) for b in (0.2, 0.5) for m in (2.0, 3.0, 4.0))
        for c in ("fbl", "fosmc")
    ]  # fmt: skip
    summary = pd.DataFrame(rows)
    stats = describe(summary, ["param_beta", "param_mass"], ["z_rmse"])
    stats.loc[0, "mean"] = np.nan  # a cell without a value
    run = RunData(tmp_path, "s", "s", summary, None, {}, {}, stats, None)
    fig = map_figure(run, "z_rmse", "param_beta", "param_mass")
    mesh = _gids(fig, "collections")["fbl/z_rmse/map"]
    assert isinstance(mesh.norm, LogNorm)
    assert mesh.norm.vmin == pytest.approx(2e-5 * 1.2) and mesh.norm.vmax == pytest.approx(0.6)
    assert (
        np.ma.is_masked(mesh.get_array()[0])
        and "1 cells without a value" in fig.axes[0].get_title()
    )


def test_monte_carlo_distribution_and_paired_intervals(sweeps):
    run = load_run(sweeps["mc"])
    figures = make_figures([run], metrics=["z_rmse"])
    assert set(figures) == {"mc_distribution_z_rmse", "mc_z_rmse_vs_mass", "mc_paired"}
    summary = pd.read_parquet(sweeps["mc"] / "summary.parquet")
    paired = pd.read_parquet(sweeps["mc"] / "paired.parquet")
    box = figures["mc_distribution_z_rmse"]
    lines = _gids(box)
    for controller in ("fbl", "fosmc"):
        values = summary.loc[summary.controller == controller, "z_rmse"].to_numpy()
        log = box.axes[0].get_ylabel().startswith("log10")
        shown = np.log10(values) if log else values
        median = lines[f"{controller}/z_rmse/median"].get_ydata()
        np.testing.assert_allclose(median, np.median(shown), rtol=1e-12)
        mean = lines[f"{controller}/z_rmse/mean"].get_ydata()
        np.testing.assert_allclose(mean, np.mean(shown), rtol=1e-12)
    assert "fbl: n = 12" in box.axes[0].get_title()
    intervals = _gids(figures["mc_paired"])
    row = paired[(paired.pair == "fosmc-fbl") & (paired.metric == "z_rmse")].iloc[0]
    drawn = intervals["fosmc-fbl/z_rmse/mean"]
    np.testing.assert_allclose(np.asarray(drawn.get_xdata(), float), [row["mean_diff"]])
    ci = _gids(figures["mc_paired"], "collections")["fosmc-fbl/z_rmse/ci"].get_segments()[0]
    np.testing.assert_allclose(ci[:, 0], [row["ci_low"], row["ci_high"]], rtol=1e-12)
    scatter = _gids(figures["mc_z_rmse_vs_mass"], "collections")["fosmc/z_rmse/param_mass"]
    rows = summary[summary.controller == "fosmc"]
    np.testing.assert_array_equal(scatter.get_offsets(), rows[["param_mass", "z_rmse"]])


def test_plot_metrics_option_chooses_the_figures(sweeps, tmp_path):
    out = tmp_path / "f"
    result = runner.invoke(
        app, ["plot", str(sweeps["grid"]), "-o", str(out), "-m", "u1_chattering"]
    )
    assert result.exit_code == 0, result.output
    assert {p.name for p in out.iterdir()} == {"grid_map_u1_chattering.png"}
    every = runner.invoke(
        app, ["plot", str(sweeps["line"]), "-o", str(tmp_path / "a"), "-m", "all"]
    )
    assert every.exit_code == 0
    assert len(list((tmp_path / "a").iterdir())) > 30
    bad = runner.invoke(app, ["plot", str(sweeps["grid"]), "-o", str(out), "-m", "z_nonsense"])
    assert bad.exit_code == 2 and "z_nonsense" in bad.output and "z_rmse" in bad.output


def test_colours_are_stable_per_controller():
    assert controller_color("fbl") == "#0072B2" and controller_color("fosmc") == "#D55E00"
    assert controller_color("fosmc_b03", "fosmc") == "#D55E00"  # its type's colour
    assert controller_color("fosmc_b03") == controller_color("fosmc_b03")
    assert controller_color("fosmc_b03") not in (controller_color("fbl"), "#D55E00")


# -- report -----------------------------------------------------------------------------------


def test_report_is_self_contained(two_runs, tmp_path):
    out = tmp_path / "report.html"
    result = runner.invoke(app, ["report", *map(str, two_runs), "--out", str(out)])
    assert result.exit_code == 0, result.output
    text = out.read_text()
    images = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', text)
    assert len(images) == len(RUN_FIGURES)
    assert all(base64.b64decode(img).startswith(PNG_MAGIC) for img in images)
    assert not re.search(r'(src|href)="(?!data:)', text)  # nothing loaded from elsewhere
    assert "git_commit" in text and "paper_2kg" in text
    # Units, every headline metric, the backend and the wall time.
    for label in ("z_ss_error_pct [%]", "z_settling_time [s]", "u_psi_chattering [N m/s]"):
        assert label in text
    assert "<td>backend</td><td>numba</td>" in text or "<td>backend</td><td>numpy</td>" in text
    assert "wall time [s]" in text


def test_sweep_report_has_its_name_statistics_and_pairs(sweeps, tmp_path):
    out = tmp_path / "r.html"
    result = runner.invoke(app, ["report", str(sweeps["mc"]), "--out", str(out), "-m", "z_rmse"])
    assert result.exit_code == 0, result.output
    text = out.read_text()
    assert "<title>quadsim report: mc</title>" in text  # the sweep's name, not the base's
    assert "Statistics over repeats" in text and "Paired comparisons" in text
    assert "fosmc - fbl" in text and "95 % CI low" in text and "p (Wilcoxon)" in text
    assert "compute time of all chunks [s]" in text
