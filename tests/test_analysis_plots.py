"""Plots draw something (pixel statistics of the saved PNGs) and the figure fixes hold
(asserted on the Axes: log floor, titles, legend order, log ablation, limits, zoom)."""

import numpy as np
import pytest
from matplotlib.image import imread

from analysis import plots, style
from analysis.experiment import Experiment, run_experiment
from analysis.tables import METRIC_INFO, step_table
from gmpc.cli import main
from gmpc.errors import ValidationError

MC = {
    "name": "mc",
    "seeds": 3,
    "reference": {"kind": "circle", "mu": 0.15, "omega": 0.2, "duration": 1.0},
    "start": {"x": {"uniform": [-0.1, 0.0]}, "y": {"uniform": [-0.1, 0.0]}},
    "controllers": [{"label": "GMPC", "controller": "gmpc", "solver": "daqp"},
                    {"label": "FBC", "controller": "fbc"}],
    "sweep": {"horizon": [4, 8]},
}


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("mc")
    return run_experiment(Experiment.from_dict(MC), out, progress=False)


@pytest.fixture(scope="module")
def run_dirs(tmp_path_factory):
    """Two `gmpc run` folders: GMPC with predicted horizons (off the reference), and GMPC
    with another horizon starting on the reference (errors at round-off, 1e-16)."""
    base = tmp_path_factory.mktemp("runs")
    common = ["run", "--reference", "circle", "--steps", "100"]
    assert main([*common, "--x0", "-0.1,-0.1,0.3", "--record-predictions",
                 "--out", str(base / "near")]) == 0
    assert main([*common, "--horizon", "5", "--out", str(base / "exact")]) == 0
    return base / "near", base / "exact"


def colored_fraction(png) -> float:
    """Fraction of pixels with a clear hue (data lines, bands, bars; axes are grey)."""
    img = imread(png)[..., :3]
    return float(np.mean(img.max(axis=-1) - img.min(axis=-1) > 0.25))


def pixel_std(png) -> float:
    return float(imread(png)[..., :3].std())


def n_colors(png) -> int:
    """Distinct clear hues (colours quantised to 1/8, greys left out) of >= 20 pixels."""
    img = imread(png)[..., :3].reshape(-1, 3)
    img = img[img.max(axis=-1) - img.min(axis=-1) > 0.25]
    _, counts = np.unique((img * 7).round().astype(int), axis=0, return_counts=True)
    return int(np.sum(counts >= 20))


def test_empty_axes_have_no_colored_pixels(tmp_path):
    fig, ax = plots.new_figure()
    ax[0, 0].set_xlabel("t [s]")
    png, svg = plots.save_figure(fig, tmp_path / "empty")
    assert colored_fraction(png) == 0.0 and n_colors(png) == 0
    assert svg.stat().st_size > 0


@pytest.mark.parametrize("kind", ["paths", "errors", "inputs", "controller_time", "ablation"])
def test_experiment_figures_are_drawn(result, kind):
    png, svg = result.figures[kind]
    assert png.suffix == ".png" and svg.suffix == ".svg"
    # boxes of tight controller times are thin: less colour there, never none
    assert colored_fraction(png) > (2e-4 if kind == "controller_time" else 1e-3), kind
    assert pixel_std(png) > 0.1 and n_colors(png) >= (1 if kind == "ablation" else 2)
    assert "<svg" in svg.read_text()[:400]
    h, w = imread(png).shape[:2]
    # drawn at the printed size: a 3.5 in column (or the 7.16 in text width) at 200 dpi
    assert w in (round(style.COLUMN_WIDTH * style.DPI), round(style.TEXT_WIDTH * style.DPI))
    assert h >= 300


def test_plot_functions_return_their_axes(result, tmp_path):
    steps, runs = result.steps, result.runs
    fig, ax = plots.new_figure(2, 3, size=(14.0, 7.0))
    assert plots.plot_paths(ax[0, 0], steps) is ax[0, 0]
    assert plots.plot_errors(ax[0, 1], steps, "e_R", log=True) is ax[0, 1]
    assert plots.plot_inputs(ax[0, 2], steps, "omega") is ax[0, 2]
    assert plots.plot_controller_time(ax[1, 0], steps) is ax[1, 0]
    assert plots.plot_ablation(ax[1, 1], runs, "e_p_rmse", by="horizon",
                               hue="label") is ax[1, 1]
    assert plots.plot_band(ax[1, 2], steps, "mu_cmd", band=(25, 75)) is ax[1, 2]
    # Monte Carlo groups: one median line per variant (3 seeds each).
    labels = [t.get_text() for t in ax[0, 1].get_legend().get_texts()]
    assert labels == [f"{v} (median, 10-90 %, n=3)" for v in result.experiment.labels]
    assert len(ax[0, 1].collections) == 3  # three 10-90 % bands
    # a path per run, the reference, and one line of start markers (9 points)
    lines = ax[0, 0].get_lines()
    assert len(lines) == 9 + 1 + 1
    assert len(lines[-1].get_xdata()) == 9 and lines[-1].get_marker() == "o"
    # Input limits of the robot are drawn at +-2.84 rad/s.
    ys = sorted({ln.get_ydata()[0] for ln in ax[0, 2].get_lines() if ln.get_linestyle() == ":"})
    assert ys == [-2.84, 2.84]
    bars = [p.get_height() for p in ax[1, 1].patches]
    ok = runs[runs.status == "ok"]
    for label, h in zip(["GMPC horizon=4", "GMPC horizon=8"], bars[:1] + bars[3:],
                        strict=True):
        assert h == pytest.approx(ok.loc[ok.label == label, "e_p_rmse"].mean())
    png, _ = plots.save_figure(fig, tmp_path / "all")
    assert colored_fraction(png) > 0.003


def test_legend_lists_the_controllers_first_then_reference_and_start(result):
    fig, ax = plots.new_figure()
    plots.plot_paths(ax[0, 0], result.steps)
    labels = [t.get_text() for t in ax[0, 0].get_legend().get_texts()]
    assert labels == [*result.experiment.labels, "reference", "start"]
    # a figure legend in columns reads row by row in the same order
    fig = plots.figure_paths(result.steps)
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert sorted(texts) == sorted(labels)
    ncol = fig.legends[0]._ncols
    assert [texts[k] for k in np.argsort(plots._row_major(len(texts), ncol))] == labels
    assert plots._row_major(5, 3) == [0, 3, 1, 4, 2]  # columns (0, 3), (1, 4), (2)


def test_log_error_axes_are_floored(run_dirs):
    steps = step_table(plots.load_run_folders(run_dirs))
    assert steps["e_R"].min() < 1e-12  # the exact run sits at round-off
    fig, ax = plots.new_figure()
    plots.plot_errors(ax[0, 0], steps, "e_R", log=True)
    a = ax[0, 0]
    assert a.get_yscale() == "log"
    assert a.get_ylim()[0] == pytest.approx(style.LOG_FLOOR / 3)
    assert min(np.min(ln.get_ydata()) for ln in a.get_lines()) == pytest.approx(
        style.LOG_FLOOR)
    assert a.get_ylim()[1] == pytest.approx(2 * steps["e_R"].max())
    # linear axes are not clipped
    fig, ax = plots.new_figure()
    plots.plot_errors(ax[0, 0], steps, "e_R")
    assert min(np.min(ln.get_ydata()) for ln in ax[0, 0].get_lines()) < 1e-12


def test_titles_have_no_quick_and_one_colon(tmp_path):
    assert plots.figure_title("Fig. 5: naive vs improved (quick)", "Paths") == \
        "Paths — Fig. 5: naive vs improved"
    exp = Experiment.from_dict({
        "name": "t", "title": "Circle: GMPC", "seeds": 1,
        "reference": {"kind": "circle", "duration": 1.0},
        "controllers": [{"label": "GMPC", "controller": "gmpc", "solver": "daqp"}],
        "quick": {"reference": {"duration": 0.5}}})
    res = run_experiment(exp, tmp_path / "q", quick=True, progress=False)
    assert res.experiment.title == "Circle: GMPC (quick)"
    for kind, (_, svg) in res.figures.items():
        text = svg.read_text()
        assert "(quick)" not in text and "Circle: GMPC" in text, kind
        assert "::" not in text and ": paths" not in text


def test_controller_time_medians_are_tick_labels_not_annotations(result):
    fig, ax = plots.new_figure()
    plots.plot_controller_time(ax[0, 0], result.steps)
    a = ax[0, 0]
    assert len(a.texts) == 0  # nothing floats among the fliers or under the title
    ticks = [t.get_text() for t in a.get_xticklabels()]
    for label, tick in zip(result.experiment.labels, ticks, strict=True):
        med = result.steps.loc[result.steps.label == label, "controller_time_s"].median()
        assert tick == f"{label}\n{med * 1e3:.3g} ms"


def test_ablation_bars_on_a_log_axis(result):
    fig = plots.figure_ablation(result.runs, ["horizon"], ["e_p_rmse", "tv_omega"])
    assert [a.get_yscale() for a in fig.axes] == ["log", "log"]
    fig, ax = plots.new_figure()
    plots.plot_ablation(ax[0, 0], result.runs, "e_p_rmse", by="horizon", log=False)
    assert ax[0, 0].get_yscale() == "linear"


def test_saturated_column_has_its_unit():
    header, scale = METRIC_INFO["saturation_fraction"]
    assert header == "saturated [% of steps]" and scale == 100.0


def test_inputs_figure_zooms_on_the_first_second_and_draws_declared_limits(result):
    steps = result.steps
    assert len(plots.figure_inputs(steps).axes) == 2  # a 1 s run: nothing to zoom on
    fig = plots.figure_inputs(steps, zoom=0.5)
    assert len(fig.axes) == 4  # (mu, omega) x (whole run, first 0.5 s)
    whole, zoom = fig.axes[0], fig.axes[1]
    assert zoom.get_title() == "first 0.5 s" and zoom.get_xlim()[1] < 0.55
    assert whole.get_xlim()[1] >= steps.t.max()
    # the spec's box and a declared rate limit: two more rows, limits at the declared values
    lim = plots.InputLimits((-0.1, -1.0), (0.1, 1.0), max_rate=(5.0, 30.0))
    fig = plots.figure_inputs(steps, limits={r: lim for r in steps.run_id.unique()}, zoom=0.5)
    assert len(fig.axes) == 8

    def dotted(a):
        return sorted({ln.get_ydata()[0] for ln in a.get_lines() if ln.get_linestyle() == ":"})

    assert dotted(fig.axes[0]) == [-0.1, 0.1] and dotted(fig.axes[2]) == [-1.0, 1.0]
    assert dotted(fig.axes[4]) == [-5.0, 5.0] and dotted(fig.axes[6]) == [-30.0, 30.0]
    assert fig.axes[4].get_ylabel().startswith("$d\\mu/dt$")


def test_input_limits_come_from_the_spec(run_dirs):
    recs = plots.load_run_folders(run_dirs)
    lims = plots.input_limits(recs)
    assert set(lims) == {r.meta["run_id"] for r in recs}
    assert lims[recs[0].meta["run_id"]] == plots.InputLimits((-0.22, -2.84), (0.22, 2.84))
    meta = {"robot": "turtlebot3", "spec": {"u_min": [-0.1, -1.0], "u_max": [0.2, 1.0],
                                            "constraints": [{"kind": "rate_limit",
                                                             "max_rate": [5.0, 30.0]}]}}
    assert plots.InputLimits.of(meta) == plots.InputLimits((-0.1, -1.0), (0.2, 1.0),
                                                          (5.0, 30.0))


def test_controller_colours_are_fixed():
    c = style.colors(["FBC", "GMPC", "my variant"])
    assert c["GMPC"] == pytest.approx((0.1216, 0.4667, 0.7059, 1.0), abs=1e-3)
    assert c["FBC"] != c["GMPC"] and c["my variant"] not in (c["FBC"], c["GMPC"])
    assert style.colors(["GMPC"])["GMPC"] == c["GMPC"]


def test_gmpc_plot_one_series_per_run_folder(run_dirs, tmp_path, capsys):
    near, exact = run_dirs
    assert main(["plot", str(near), str(exact), "--out", str(tmp_path / "f")]) == 0
    out = capsys.readouterr()
    assert "warning" not in out.err
    for kind in ("paths", "errors", "inputs", "controller_time", "predictions_near"):
        png = tmp_path / "f" / f"{kind}.png"
        assert png.is_file() and (tmp_path / "f" / f"{kind}.svg").is_file(), kind
        thin = kind == "controller_time"  # boxes of tight times are thin
        assert colored_fraction(png) > (2e-4 if thin else 2e-3) and n_colors(png) >= 2, kind
    assert not (tmp_path / "f" / "predictions_exact.png").exists()  # none recorded
    svg = (tmp_path / "f" / "paths.svg").read_text()
    assert ">near<" in svg and ">exact<" in svg  # labelled by folder name


def test_gmpc_plot_warns_when_grouping_pools_different_settings(run_dirs, tmp_path, capsys):
    assert main(["plot", *map(str, run_dirs), "--group-by", "controller",
                 "--out", str(tmp_path / "g")]) == 0
    err = capsys.readouterr().err
    assert "gmpc: warning: group controller=gmpc/improved pools 2 runs" in err
    assert "spec.horizon" in err
    recs = plots.load_run_folders(run_dirs[:1] * 1)
    assert plots.pooled_differences(recs, step_table(recs), "controller") == []


def test_gmpc_plot_rejects_bad_input(run_dirs, tmp_path, capsys):
    assert main(["plot", str(run_dirs[0]), "--group-by", "colour",
                 "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gmpc: error: --group-by: unknown column 'colour'; valid: run_id")
    assert main(["plot", str(tmp_path / "missing"), "--out", str(tmp_path / "x")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["plot", str(run_dirs[0]), "--figures", "paths,video",
                 "--out", str(tmp_path / "x")]) == 2
    assert "unknown ['video']" in capsys.readouterr().err


def test_plots_validate_inputs(result):
    fig, ax = plots.new_figure()
    with pytest.raises(ValidationError, match="e_q"):
        plots.plot_errors(ax[0, 0], result.steps, "e_q")
    with pytest.raises(ValidationError, match="empty"):
        plots.plot_paths(ax[0, 0], result.steps.iloc[:0])
    with pytest.raises(ValidationError, match="lacks column"):
        plots.plot_ablation(ax[0, 0], result.runs, "e_p_rmse", by="nonexistent")


def test_paths_figure_draws_obstacles(result):
    ob = {"kind": "obstacle", "centre": [0.3, 0.1], "radius": 0.05, "margin": 0.01}
    fig = plots.figure_paths(result.steps, obstacles=[ob])
    ax = fig.axes[0]
    discs = ax.patches  # each in the keep-out's own frame, placed by its transform
    placed = [(p.get_transform() - ax.transData).transform([p.center])[0] for p in discs]
    np.testing.assert_allclose([(*c, p.radius) for c, p in zip(placed, discs, strict=True)],
                               [(0.3, 0.1, 0.05), (0.3, 0.1, 0.06)])
    assert [t.get_text() for t in fig.legends[0].get_texts()][-1] == "obstacle"


def test_plot_band_warns_when_a_group_pools_runs_with_different_settings():
    import warnings

    import pandas as pd
    from matplotlib.figure import Figure

    t = np.arange(5) * 0.02
    rows = []
    for run, horizon, seed in (("a", 10, 0), ("b", 10, 1), ("c", 20, 2)):
        rows += [{"run_id": run, "t": tk, "e_p": 0.01 * (1 + k), "label": "GMPC",
                  "horizon": horizon, "seed": seed, "solver": "daqp"}
                 for k, tk in enumerate(t)]
    steps = pd.DataFrame(rows)
    ax = Figure().add_subplot()
    with pytest.warns(UserWarning, match=r"label=GMPC pools 3 runs whose horizon differ"):
        plots.plot_band(ax, steps, "e_p")
    same = steps[steps.run_id != "c"]  # a Monte Carlo group: only the seeds differ
    assert plots.pooled_columns(same, "label") == []
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plots.plot_band(Figure().add_subplot(), same, "e_p")
    # grouped by the differing column itself: nothing pooled across settings
    assert plots.pooled_columns(steps, "horizon") == []
