"""Plots draw something: pixel statistics of the saved PNGs, not just files."""

import numpy as np
import pytest
from matplotlib.image import imread

from analysis import plots
from analysis.experiment import Experiment, run_experiment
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


def colored_fraction(png) -> float:
    """Fraction of pixels with a clear hue (data lines, bands, bars; axes are grey)."""
    img = imread(png)[..., :3]
    return float(np.mean(img.max(axis=-1) - img.min(axis=-1) > 0.25))


def pixel_std(png) -> float:
    return float(imread(png)[..., :3].std())


def test_empty_axes_have_no_colored_pixels(tmp_path):
    fig, ax = plots.new_figure()
    ax[0, 0].set_xlabel("t [s]")
    png, svg = plots.save_figure(fig, tmp_path / "empty")
    assert colored_fraction(png) == 0.0 and pixel_std(png) < 0.1
    assert svg.stat().st_size > 0


@pytest.mark.parametrize("kind", ["paths", "errors", "inputs", "controller_time", "ablation"])
def test_experiment_figures_are_drawn(result, kind):
    png, svg = result.figures[kind]
    assert png.suffix == ".png" and svg.suffix == ".svg"
    assert colored_fraction(png) > 0.001, kind
    assert pixel_std(png) > 0.1
    assert "<svg" in svg.read_text()[:400]
    h, w = imread(png).shape[:2]
    assert h >= 300 and w >= 400


def test_plot_functions_return_their_axes(result, tmp_path):
    steps, runs = result.steps, result.runs
    fig, ax = plots.new_figure(2, 3)
    assert plots.plot_paths(ax[0, 0], steps) is ax[0, 0]
    assert plots.plot_errors(ax[0, 1], steps, "e_R", log=True) is ax[0, 1]
    assert plots.plot_inputs(ax[0, 2], steps, "omega") is ax[0, 2]
    assert plots.plot_controller_time(ax[1, 0], steps) is ax[1, 0]
    assert plots.plot_ablation(ax[1, 1], runs, "e_p_rmse", by="horizon",
                               hue="label") is ax[1, 1]
    assert plots.plot_band(ax[1, 2], steps, "mu_cmd", band=(25, 75)) is ax[1, 2]
    # Monte Carlo groups: one median line per variant (3 seeds each) plus the reference.
    labels = [t.get_text() for t in ax[0, 1].get_legend().get_texts()]
    assert labels == [f"{v} (median, 10-90 %, n=3)" for v in result.experiment.labels]
    assert len(ax[0, 1].collections) == 3  # three 10-90 % bands
    assert len(ax[0, 0].get_lines()) == 1 + 9 * 2  # reference + (path, start) per run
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


def test_plots_validate_inputs(result):
    fig, ax = plots.new_figure()
    with pytest.raises(ValidationError, match="e_q"):
        plots.plot_errors(ax[0, 0], result.steps, "e_q")
    with pytest.raises(ValidationError, match="empty"):
        plots.plot_paths(ax[0, 0], result.steps.iloc[:0])
    with pytest.raises(ValidationError, match="lacks column"):
        plots.plot_ablation(ax[0, 0], result.runs, "e_p_rmse", by="nonexistent")
