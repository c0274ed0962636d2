"""Comparison plots of closed-loop runs (matplotlib, no pyplot state).

Every ``plot_*`` function draws into the ``ax`` it is given and returns it; its data is a
tidy table from :mod:`analysis.tables` (:func:`~analysis.tables.step_table` or
:func:`~analysis.tables.run_table`), its colours come from one ``hue`` column (default
the controller ``label``) so that a controller keeps its colour across figures.

* :func:`plot_paths` — XY paths and the reference (paper Figs. 5-8, left);
* :func:`plot_errors` — ``e_p(t)`` or ``e_R(t)``; several runs per group (Monte Carlo)
  show the median and a 10-90 % band (paper Fig. 6);
* :func:`plot_inputs` — ``μ(t)`` or ``ω(t)`` against the reference input, limits drawn;
* :func:`plot_controller_time` — box plot of the controller's wall time per step for
  every controller (paper Fig. 9);
* :func:`plot_ablation` — bars of a run metric (mean ± std) per group.

Figure helpers (``figure_*``) build a :class:`matplotlib.figure.Figure` (Agg canvas) and
:func:`save_figure` writes it as PNG and SVG.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

from analysis.tables import METRIC_INFO
from gmpc.errors import ValidationError
from gmpc.robots import get_robot
from problems.constraints import obstacles_of, parse

__all__ = [
    "palette",
    "plot_paths",
    "plot_band",
    "plot_errors",
    "plot_inputs",
    "plot_controller_time",
    "plot_ablation",
    "new_figure",
    "save_figure",
    "figure_paths",
    "figure_errors",
    "figure_inputs",
    "figure_controller_time",
    "figure_ablation",
    "experiment_figures",
    "FIGURE_KINDS",
]

#: Figure kinds :func:`experiment_figures` knows.
FIGURE_KINDS = ("paths", "errors", "inputs", "controller_time", "ablation", "obstacles",
                "clearance")

_SIGNALS = {
    "e_p": ("$e_p$ [m]", None),
    "e_R": ("$e_R$ [rad]", None),
    "mu": ("$\\mu$ [m/s]", "mu_ref"),
    "omega": ("$\\omega$ [rad/s]", "omega_ref"),
}


def _need(df: pd.DataFrame, cols: Sequence[str], what: str) -> None:
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise ValidationError(what, f"table lacks column(s) {missing}; pass a "
                                    "step_table / run_table from analysis.tables")
    if df.empty:
        raise ValidationError(what, "table is empty; nothing to plot")


def _order(df: pd.DataFrame, hue: str, order: Sequence[str] | None) -> list[Any]:
    present = list(pd.unique(df[hue]))
    if order is None:
        if "variant" in df.columns and df["variant"].notna().all():
            first = df.groupby(hue, sort=False)["variant"].min()
            return sorted(present, key=lambda h: (first[h], present.index(h)))
        return present
    return [h for h in order if h in present] + [h for h in present if h not in order]


def palette(groups: Sequence[Any]) -> dict[Any, Any]:
    """A colour per group, in order (``tab10``, then ``tab20`` beyond ten groups)."""
    import matplotlib

    cmap = matplotlib.colormaps["tab10" if len(groups) <= 10 else "tab20"]
    return {g: cmap(i % cmap.N) for i, g in enumerate(groups)}


def _reference_runs(steps: pd.DataFrame) -> pd.DataFrame:
    """Steps of one run per reference name (the longest): the references to draw."""
    lengths = steps.groupby("run_id", sort=False).agg(reference=("reference", "first"),
                                                      n=("k", "size"))
    keep = lengths.sort_values("n", ascending=False, kind="stable").drop_duplicates(
        "reference").index
    return steps[steps["run_id"].isin(set(keep))]


def plot_paths(ax: Axes, steps: pd.DataFrame, hue: str = "label",
               order: Sequence[str] | None = None, reference: bool = True,
               starts: bool = True) -> Axes:
    """XY paths of every run, coloured by ``hue``, with the reference path.

    Args:
        ax: Axes to draw into.
        steps: A :func:`~analysis.tables.step_table`.
        hue: Grouping column for colours and the legend.
        order: Group order (default: experiment order, else first appearance).
        reference: Draw the reference path (dashed black).
        starts: Mark each run's start point.

    Returns:
        ``ax`` (equal aspect, x and y in m).

    """
    _need(steps, ["run_id", "x", "y", "x_ref", "y_ref", hue], "steps")
    groups = _order(steps, hue, order)
    colors = palette(groups)
    if reference:
        for i, (_, r) in enumerate(_reference_runs(steps).groupby("run_id", sort=False)):
            ax.plot(r["x_ref"], r["y_ref"], "k--", lw=1.2, zorder=3,
                    label="reference" if i == 0 else None)
    for g in groups:
        sub = steps[steps[hue] == g]
        runs = list(sub.groupby("run_id", sort=False))
        many = len(runs) > 5
        for j, (_, r) in enumerate(runs):
            ax.plot(r["x"], r["y"], color=colors[g], lw=0.8 if many else 1.5,
                    alpha=0.45 if many else 0.9, rasterized=many,
                    label=str(g) if j == 0 else None)
            if starts:
                ax.plot(r["x"].iloc[0], r["y"].iloc[0], "o", mfc="none", mec="k", ms=4,
                        mew=0.8, label="start" if (g == groups[0] and j == 0) else None)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3)
    return ax


def plot_band(ax: Axes, steps: pd.DataFrame, column: str, hue: str = "label",
              order: Sequence[str] | None = None, band: tuple[float, float] = (10.0, 90.0),
              scale: float = 1.0) -> Axes:
    """``column`` over time per group: the run itself, or the median and a percentile band.

    Args:
        ax: Axes to draw into.
        steps: A :func:`~analysis.tables.step_table`.
        column: Per-step column to plot (e.g. ``e_p``).
        hue: Grouping column.
        order: Group order.
        band: Lower and upper percentiles of the band for groups of several runs.
        scale: Factor applied to the values.

    Returns:
        ``ax`` (time in s on x).

    """
    _need(steps, ["run_id", "t", column, hue], "steps")
    groups = _order(steps, hue, order)
    colors = palette(groups)
    for g in groups:
        sub = steps[steps[hue] == g]
        wide = sub.pivot_table(index="t", columns="run_id", values=column, aggfunc="first")
        t, v = wide.index.to_numpy(float), wide.to_numpy(float) * scale
        if v.shape[1] == 1:
            ax.plot(t, v[:, 0], color=colors[g], lw=1.5, label=str(g))
            continue
        lo, med, hi = np.nanpercentile(v, [band[0], 50.0, band[1]], axis=1)
        ax.fill_between(t, lo, hi, color=colors[g], alpha=0.25, lw=0)
        ax.plot(t, med, color=colors[g], lw=1.5,
                label=f"{g} (median, {band[0]:g}-{band[1]:g} %, n={v.shape[1]})")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(_SIGNALS.get(column, (column, None))[0])
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    return ax


def plot_errors(ax: Axes, steps: pd.DataFrame, error: str = "e_p", hue: str = "label",
                order: Sequence[str] | None = None, band: tuple[float, float] = (10.0, 90.0),
                log: bool = False) -> Axes:
    """Tracking error ``e_p(t)`` (m) or ``e_R(t)`` (rad) per group (see :func:`plot_band`).

    Args:
        ax: Axes to draw into.
        steps: A :func:`~analysis.tables.step_table`.
        error: ``e_p`` or ``e_R``.
        hue: Grouping column.
        order: Group order.
        band: Percentiles of the Monte Carlo band.
        log: Logarithmic y axis.

    Returns:
        ``ax``.

    """
    if error not in ("e_p", "e_R"):
        raise ValidationError("error", f"unknown {error!r}; valid: e_p, e_R")
    plot_band(ax, steps, error, hue, order, band)
    if log:
        ax.set_yscale("log")
    return ax


def plot_inputs(ax: Axes, steps: pd.DataFrame, channel: str = "mu", hue: str = "label",
                order: Sequence[str] | None = None, band: tuple[float, float] = (10.0, 90.0),
                reference: bool = True, limits: bool = True) -> Axes:
    """Applied input ``μ(t)`` (m/s) or ``ω(t)`` (rad/s) per group, reference and limits.

    The reference input is dashed black, the robot's input limits dotted red.

    Args:
        ax: Axes to draw into.
        steps: A :func:`~analysis.tables.step_table`.
        channel: ``mu`` or ``omega``.
        hue: Grouping column.
        order: Group order.
        band: Percentiles of the Monte Carlo band.
        reference: Draw the reference input.
        limits: Draw the robots' limits.

    Returns:
        ``ax``.

    """
    if channel not in ("mu", "omega"):
        raise ValidationError("channel", f"unknown {channel!r}; valid: mu, omega")
    plot_band(ax, steps, channel, hue, order, band)
    ref_col = _SIGNALS[channel][1]
    if reference:
        for i, (_, r) in enumerate(_reference_runs(steps).groupby("run_id", sort=False)):
            ax.plot(r["t"], r[ref_col], "k--", lw=1.0, label="reference" if i == 0 else None)
    if limits and "robot" in steps.columns:
        for i, name in enumerate(pd.unique(steps["robot"])):
            robot = get_robot(str(name))
            lo, hi = ((robot.mu_min, robot.mu_max) if channel == "mu"
                      else (robot.omega_min, robot.omega_max))
            for j, v in enumerate((lo, hi)):
                ax.axhline(v, color="tab:red", ls=":", lw=1.0,
                           label=f"{name} limits" if j == 0 and i == 0 else None)
    ax.legend(fontsize="small")
    return ax


def plot_controller_time(ax: Axes, steps: pd.DataFrame, hue: str = "label",
                         order: Sequence[str] | None = None, log: bool = True) -> Axes:
    """Box plot of the per-step controller wall time (ms) per group (paper Fig. 9).

    Boxes span the quartiles, whiskers 1.5 IQR, fliers beyond; the median is printed
    above each box.

    Args:
        ax: Axes to draw into.
        steps: A :func:`~analysis.tables.step_table`.
        hue: Grouping column.
        order: Group order.
        log: Logarithmic time axis.

    Returns:
        ``ax``.

    """
    _need(steps, ["controller_time_s", hue], "steps")
    groups = _order(steps, hue, order)
    colors = palette(groups)
    data = [steps.loc[steps[hue] == g, "controller_time_s"].to_numpy(float) * 1e3
            for g in groups]
    box = ax.boxplot(data, tick_labels=[str(g) for g in groups], patch_artist=True,
                     flierprops={"markersize": 2, "alpha": 0.4})
    for patch, g in zip(box["boxes"], groups, strict=True):
        patch.set_facecolor(colors[g])
        patch.set_alpha(0.6)
    for i, d in enumerate(data, start=1):
        ax.annotate(f"median {np.median(d):.3g} ms", (i, np.max(d)), ha="center", va="bottom",
                    fontsize="small", xytext=(0, 2), textcoords="offset points")
    if log:
        ax.set_yscale("log")
        plain = FuncFormatter(lambda v, _: f"{v:g}")
        ax.yaxis.set_major_formatter(plain)
        ax.yaxis.set_minor_formatter(FuncFormatter(
            lambda v, _: f"{v:g}" if f"{v:.0e}"[0] in "25" else ""))
    ax.set_ylabel("controller time per step [ms]")
    ax.tick_params(axis="x", labelrotation=20)
    ax.grid(alpha=0.3, axis="y")
    return ax


def plot_ablation(ax: Axes, runs: pd.DataFrame, metric: str = "e_p_rmse", by: str = "label",
                  hue: str | None = None, order: Sequence[Any] | None = None,
                  log: bool = False) -> Axes:
    """Bars of a run metric, mean ± std over the runs of each group (seeds, other factors).

    Args:
        ax: Axes to draw into.
        runs: A :func:`~analysis.tables.run_table`; errored runs, and runs without a
            ``by`` (or ``hue``) value (e.g. feedback laws have no horizon), are left out.
        metric: Run metric (a :data:`~analysis.tables.METRIC_COLUMNS` name).
        by: Column for the bar positions.
        hue: Optional column for grouped bars within a position.
        order: Order of the ``by`` values.
        log: Logarithmic y axis.

    Returns:
        ``ax``.

    """
    _need(runs, [metric, by, "status"] + ([hue] if hue else []), "runs")
    ok = runs[(runs["status"] == "ok") & runs[by].notna()]
    if hue:
        ok = ok[ok[hue].notna()]
    if ok.empty:
        raise ValidationError("runs", f"no successful run with a {by!r} value; nothing to plot")
    xs = _order(ok, by, order)
    hs = _order(ok, hue, None) if hue else [None]
    colors = palette(hs)
    width = 0.8 / len(hs)
    header, scale = METRIC_INFO.get(metric, (metric, 1.0))
    for j, h in enumerate(hs):
        sub = ok if h is None else ok[ok[hue] == h]
        stats = sub.groupby(by, sort=False)[metric].agg(["mean", "std"])
        mean = np.array([stats["mean"].get(x, np.nan) for x in xs], float) * scale
        std = np.nan_to_num(np.array([stats["std"].get(x, np.nan) for x in xs], float) * scale)
        pos = np.arange(len(xs)) - 0.4 + width * (j + 0.5)
        ax.bar(pos, mean, width, yerr=std, capsize=2, color=colors[h],
               label=None if h is None else f"{hue}={h}")
    ax.set_xticks(np.arange(len(xs)), [str(x) for x in xs])
    ax.tick_params(axis="x", labelrotation=20)
    ax.set_xlabel(by)
    ax.set_ylabel(header)
    if log:
        ax.set_yscale("log")
    if hue:
        ax.legend(fontsize="small")
    ax.grid(alpha=0.3, axis="y")
    return ax


# ---------------------------------------------------------------------- figures
def new_figure(nrows: int = 1, ncols: int = 1, size: tuple[float, float] = (6.0, 4.0),
               **kwargs: Any) -> tuple[Figure, Any]:
    """A Figure on an Agg canvas (no pyplot) and its axes; ``size`` per subplot (inch)."""
    fig = Figure(figsize=(size[0] * ncols, size[1] * nrows), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, squeeze=False, **kwargs)


def save_figure(fig: Figure, stem: str | Path, dpi: int = 120) -> list[Path]:
    """Write ``stem.png`` and ``stem.svg`` (folders created); returns both paths."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    fig.savefig(paths[0], dpi=dpi)
    fig.savefig(paths[1])
    return paths


def _title(fig: Figure, title: str, width: int) -> None:
    if title:
        fig.suptitle(textwrap.fill(title, width), fontsize="medium")


def figure_paths(steps: pd.DataFrame, title: str = "", **kwargs: Any) -> Figure:
    """XY paths (:func:`plot_paths`) in one figure."""
    fig, ax = new_figure(size=(6.0, 5.0))
    plot_paths(ax[0, 0], steps, **kwargs)
    _title(fig, title, 60)
    return fig


def plot_obstacles(ax: Axes, obstacles: Sequence[Any], t: float = 0.0) -> Axes:
    """Circular obstacles at time ``t`` (s): the disc (grey) and radius + margin (dashed).

    Args:
        ax: Axes to draw into.
        obstacles: :class:`problems.constraints.Obstacle` declarations (or their tables).
        t: Time of the drawn positions (moving obstacles).

    Returns:
        ``ax``.
    """
    from matplotlib.patches import Circle


    for j, ob in enumerate(obstacles_of(parse(list(obstacles)))):
        c = ob.centre_at(t)
        ax.add_patch(Circle((c[0], c[1]), ob.radius, color="0.5", alpha=0.6, zorder=2,
                            label="obstacle" if j == 0 else None))
        if ob.margin > 0:
            ax.add_patch(Circle((c[0], c[1]), ob.keep_out, fill=False, ls="--", lw=0.8,
                                color="0.3", zorder=2))
    return ax


def figure_obstacles(steps: pd.DataFrame, obstacles: Sequence[Any], title: str = "",
                     **kwargs: Any) -> Figure:
    """Paths with the obstacles: the whole run, and a close-up of each obstacle."""
    obs = obstacles_of(parse(list(obstacles)))
    fig, ax = new_figure(1, 1 + len(obs), size=(5.0, 4.5))
    plot_paths(ax[0, 0], steps, **kwargs)
    plot_obstacles(ax[0, 0], obs)
    for j, ob in enumerate(obs):
        a = ax[0, 1 + j]
        plot_paths(a, steps, starts=False, **kwargs)
        plot_obstacles(a, obs)
        w = 4 * ob.keep_out
        a.set_xlim(ob.centre[0] - w, ob.centre[0] + w)
        a.set_ylim(ob.centre[1] - w, ob.centre[1] + w)
        a.set_title(f"obstacle {j}", fontsize="small")
        a.legend().remove()
    _title(fig, title, 100)
    return fig


def figure_clearance(steps: pd.DataFrame, title: str = "", hue: str = "label") -> Figure:
    """Clearance to the nearest obstacle over time (m; below 0 = collision)."""
    _need(steps, ["t", "clearance", hue], "steps")
    fig, ax = new_figure(size=(7.0, 4.0))
    a = ax[0, 0]
    groups = _order(steps, hue, None)
    colors = palette(groups)
    for g in groups:
        for j, (_, r) in enumerate(steps[steps[hue] == g].groupby("run_id", sort=False)):
            a.plot(r["t"], r["clearance"], color=colors[g], lw=1.2,
                   label=str(g) if j == 0 else None)
    a.axhline(0.0, color="k", lw=0.8)
    a.set_xlabel("t [s]")
    a.set_ylabel("clearance [m]")
    a.set_ylim(-0.05, 0.25)
    a.legend(fontsize="small")
    a.grid(alpha=0.3)
    _title(fig, title, 80)
    return fig


def figure_errors(steps: pd.DataFrame, title: str = "", log: bool = False,
                  **kwargs: Any) -> Figure:
    """``e_p(t)`` and ``e_R(t)`` (:func:`plot_errors`) side by side."""
    fig, ax = new_figure(1, 2)
    plot_errors(ax[0, 0], steps, "e_p", log=log, **kwargs)
    plot_errors(ax[0, 1], steps, "e_R", log=log, **kwargs)
    _title(fig, title, 120)
    return fig


def figure_inputs(steps: pd.DataFrame, title: str = "", **kwargs: Any) -> Figure:
    """``μ(t)`` and ``ω(t)`` (:func:`plot_inputs`) side by side."""
    fig, ax = new_figure(1, 2)
    plot_inputs(ax[0, 0], steps, "mu", **kwargs)
    plot_inputs(ax[0, 1], steps, "omega", **kwargs)
    _title(fig, title, 120)
    return fig


def figure_controller_time(steps: pd.DataFrame, title: str = "", **kwargs: Any) -> Figure:
    """Controller-time box plots (:func:`plot_controller_time`)."""
    n = steps["label"].nunique() if "label" in steps else 4
    fig, ax = new_figure(size=(max(5.0, 1.3 * n), 4.0))
    plot_controller_time(ax[0, 0], steps, **kwargs)
    _title(fig, title, int(12 * max(5.0, 1.3 * n)))
    return fig


def figure_ablation(runs: pd.DataFrame, axes: Sequence[str],
                    metrics: Sequence[str] = ("e_p_rmse",), hue: str | None = None,
                    title: str = "", log: bool = False) -> Figure:
    """A grid of :func:`plot_ablation` panels: a column per factor, a row per metric.

    Main effects: each bar of the panel for factor ``axes[j]`` averages over every other
    factor and the seeds. Bars are grouped by ``hue`` if given.
    """
    axes = list(axes) or ["label"]
    metrics = [metrics] if isinstance(metrics, str) else list(metrics)
    fig, ax = new_figure(len(metrics), len(axes), size=(4.5, 3.6))
    for row, metric in zip(ax, metrics, strict=True):
        for a, name in zip(row, axes, strict=True):
            plot_ablation(a, runs, metric, by=name, hue=hue if hue != name else None, log=log)
    _title(fig, title, 50 * len(axes))
    return fig


def experiment_figures(steps: pd.DataFrame, runs: pd.DataFrame, out: str | Path,
                       kinds: Sequence[str] = FIGURE_KINDS[:4], title: str = "",
                       ablation_axes: Sequence[str] = (),
                       ablation_metrics: Sequence[str] = ("e_p_rmse",),
                       ablation_hue: str | None = None, log_errors: bool = False,
                       obstacles: Sequence[Any] = ()) -> dict[str, list[Path]]:
    """Draw and save the standard figures of an experiment into ``out``.

    Args:
        steps: Its :func:`~analysis.tables.step_table`.
        runs: Its :func:`~analysis.tables.run_table`.
        out: Folder for ``<kind>.png`` and ``<kind>.svg``.
        kinds: Which of :data:`FIGURE_KINDS` to draw.
        title: Figure title prefix.
        ablation_axes: Factors of the ablation figure (default: the label).
        ablation_metrics: Metrics of the ablation figure (one row each).
        ablation_hue: Grouping of the ablation bars.
        log_errors: Logarithmic error axes.
        obstacles: The plant's obstacles (``obstacles`` figure; ``clearance`` reads the
            steps' ``clearance`` column).

    Returns:
        Kind -> written files (PNG, SVG).

    """
    import matplotlib

    unknown = [k for k in kinds if k not in FIGURE_KINDS]
    if unknown:
        raise ValidationError("figures", f"unknown {unknown}; valid: {', '.join(FIGURE_KINDS)}")
    out = Path(out)
    written: dict[str, list[Path]] = {}
    with matplotlib.rc_context({"svg.fonttype": "none", "path.simplify": True}):
        for kind in kinds:
            if kind != "ablation" and steps.empty:
                continue
            if kind == "paths":
                fig = figure_paths(steps, f"{title}: paths")
            elif kind == "errors":
                fig = figure_errors(steps, f"{title}: tracking errors", log=log_errors)
            elif kind == "inputs":
                fig = figure_inputs(steps, f"{title}: inputs")
            elif kind == "controller_time":
                fig = figure_controller_time(steps, f"{title}: controller time")
            elif kind == "obstacles":
                fig = figure_obstacles(steps, obstacles, f"{title}: paths and obstacles")
            elif kind == "clearance":
                if "clearance" not in steps:
                    continue
                fig = figure_clearance(steps, f"{title}: clearance")
            else:
                if not (runs["status"] == "ok").any():
                    continue
                fig = figure_ablation(runs, ablation_axes, ablation_metrics, ablation_hue,
                                      f"{title}: ablation")
            written[kind] = save_figure(fig, out / kind)
    return written
