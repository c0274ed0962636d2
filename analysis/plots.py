"""Comparison plots of closed-loop runs (matplotlib, no pyplot state).

Every ``plot_*`` function draws into the ``ax`` it is given and returns it; its data is a
tidy table from :mod:`analysis.tables` (:func:`~analysis.tables.step_table` or
:func:`~analysis.tables.run_table`), its colours come from one ``hue`` column (default
the controller ``label``) so that a controller keeps its colour across figures
(:func:`analysis.style.colors`).

* :func:`plot_paths` — XY paths and the reference (paper Figs. 5-8, left);
* :func:`plot_errors` — ``e_p(t)`` or ``e_R(t)``; several runs per group (Monte Carlo)
  show the median and a 10-90 % band (paper Fig. 6); a log axis is floored at
  :data:`analysis.style.LOG_FLOOR`;
* :func:`plot_inputs` — ``μ(t)`` or ``ω(t)`` against the reference input, box limits drawn;
  :func:`plot_input_rates` — ``du/dt`` against declared rate limits;
* :func:`plot_controller_time` — box plot of the controller's wall time per step for
  every controller (paper Fig. 9), the medians printed under the boxes;
* :func:`plot_ablation` — bars of a run metric (mean ± std) per group, log axis;
* :func:`plot_predictions` — predicted horizons of one run at a few steps.

Figure helpers (``figure_*``) build a :class:`matplotlib.figure.Figure` (Agg canvas) in
the style of :mod:`analysis.style` (sized for a 3.5 in column) and :func:`save_figure`
writes it as PNG and SVG. :func:`run_figures` draws the figures of any run folders
(``gmpc plot``), :func:`experiment_figures` those of an experiment.
"""

from __future__ import annotations

import dataclasses
import json
import math
import textwrap
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

from analysis import style
from analysis.figure_kinds import FIGURE_KINDS, RUN_FIGURE_KINDS
from analysis.tables import METRIC_INFO, RunFailure, load_runs, step_table
from gmpc.columns import DESCRIPTORS
from gmpc.errors import ValidationError
from gmpc.horizons import Predictions
from gmpc.kinds import keep_outs_of as obstacles_of
from gmpc.kinds import parse
from gmpc.record import RunRecord
from gmpc.robots import get_robot

__all__ = [
    "palette",
    "InputLimits",
    "input_limits",
    "check_drawable",
    "plot_paths",
    "plot_band",
    "plot_errors",
    "plot_inputs",
    "plot_input_rates",
    "plot_controller_time",
    "plot_ablation",
    "plot_obstacles",
    "plot_predictions",
    "new_figure",
    "save_figure",
    "figure_title",
    "figure_paths",
    "figure_errors",
    "figure_inputs",
    "figure_controller_time",
    "figure_ablation",
    "figure_obstacles",
    "figure_clearance",
    "figure_predictions",
    "experiment_figures",
    "load_run_folders",
    "pooled_differences",
    "pooled_columns",
    "run_figures",
    "FIGURE_KINDS",
    "RUN_FIGURE_KINDS",
    "ZOOM_S",
]

#: Length (s) of the start of the run shown enlarged beside the inputs.
ZOOM_S = 1.0

_SIGNALS = {
    "e_p": ("$e_p$ [m]", None),
    "e_R": ("$e_R$ [rad]", None),
    "mu": ("$\\mu$ [m/s]", "mu_ref"),
    "omega": ("$\\omega$ [rad/s]", "omega_ref"),
    "dmu_dt": ("$d\\mu/dt$ [m/s²]", None),
    "domega_dt": ("$d\\omega/dt$ [rad/s²]", None),
}
#: Legend entries that are not data groups, in their legend order (after the groups).
_DECOR = ("reference", "start", "obstacle", "limits", "rate limits")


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
    """A colour per group (:func:`analysis.style.colors`)."""
    return style.colors(groups)


def _handles(axes: Iterable[Axes]) -> tuple[list[Artist], list[str]]:
    """Unique legend entries of ``axes``: the data groups first, then the decorations.

    Decorations (reference, start, obstacle, limits) come after every group, in the order
    of :data:`_DECOR`, so that they never sit between two controllers.
    """
    seen: dict[str, Artist] = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(lab, h)

    def rank(lab: str) -> tuple[int, int]:
        for i, d in enumerate(_DECOR):
            if lab == d or lab.endswith(f" {d}"):
                return (1, i)
        return (0, 0)

    labels = sorted(seen, key=rank)  # stable: groups keep their drawing order
    return [seen[lab] for lab in labels], labels


def _legend(ax: Axes) -> None:
    handles, labels = _handles([ax])
    if handles:
        ax.legend(handles, labels)


def _figure_legend(fig: Figure, axes: Iterable[Axes], ncol: int = 3) -> None:
    """One legend under the panels of ``fig`` (entries of every axes, groups first)."""
    axes = list(axes)
    for a in axes:
        leg = a.get_legend()
        if leg is not None:
            leg.remove()
    handles, labels = _handles(axes)
    if handles:
        # a column wide holds about 55 characters of legend text per row
        width = max(len(lab) for lab in labels) + 4
        ncol = max(1, min(len(labels), ncol, int(14 * fig.get_figwidth()) // width))
        perm = _row_major(len(labels), ncol)
        fig.legend([handles[k] for k in perm], [labels[k] for k in perm],
                   loc="outside lower center", ncol=ncol)


def _row_major(n: int, ncol: int) -> list[int]:
    """Order of ``n`` legend entries that reads row by row in ``ncol`` columns.

    Matplotlib fills a legend column by column, the first ``n % ncol`` columns one entry
    longer; entry ``perm[i]`` goes to slot ``i``.
    """
    nrows, large = divmod(n, ncol)
    rows_per_col = [nrows + 1] * large + [nrows] * (ncol - large)
    start = np.cumsum([0] + rows_per_col[:-1])
    slots = [(i, j) for i in range(max(rows_per_col, default=0)) for j in range(ncol)
             if i < rows_per_col[j]]  # reading order
    perm = [0] * n
    for k, (i, j) in enumerate(slots):
        perm[int(start[j]) + i] = k
    return perm


# ---------------------------------------------------------------------- limits
@dataclass(frozen=True)
class InputLimits:
    """The input limits a controller was given.

    Attributes:
        u_min: Lower box bound ``(μ, ω)`` (m/s, rad/s).
        u_max: Upper box bound ``(μ, ω)``.
        max_rate: Rate limit ``(Δμ_max, Δω_max)`` (m/s², rad/s²) of a declared
            ``rate_limit`` constraint, or ``None``.

    """

    u_min: tuple[float, float]
    u_max: tuple[float, float]
    max_rate: tuple[float, float] | None = None

    @classmethod
    def of(cls, meta: Mapping[str, Any]) -> InputLimits | None:
        """The limits in a run's metadata: the spec's box and rate limit, else the robot's.

        Args:
            meta: :attr:`gmpc.record.RunRecord.meta`.

        Returns:
            The limits, or ``None`` if neither a spec box nor a known robot is recorded.

        """
        spec = meta.get("spec") if isinstance(meta.get("spec"), Mapping) else {}
        assert isinstance(spec, Mapping)
        rate = None
        for d in parse(spec.get("constraints") or ()):
            if d.kind == "rate_limit":
                rate = tuple(float(v) for v in d.max_rate)  # type: ignore[attr-defined]
        lo, hi = spec.get("u_min"), spec.get("u_max")
        if lo is None or hi is None:
            try:
                robot = get_robot(str(meta.get("robot") or spec.get("robot")))
            except ValidationError:
                return None
            lo = (robot.mu_min, robot.omega_min) if lo is None else lo
            hi = (robot.mu_max, robot.omega_max) if hi is None else hi
        return cls((float(lo[0]), float(lo[1])), (float(hi[0]), float(hi[1])),
                   rate)  # type: ignore[arg-type]


def input_limits(records: Iterable[RunRecord | RunFailure]) -> dict[str, InputLimits]:
    """Run id -> :class:`InputLimits` of every record that has them (failures skipped).

    The run ids are those of :func:`~analysis.tables.step_table` for the same records.
    """
    out: dict[str, InputLimits] = {}
    for i, rec in enumerate(records):
        if isinstance(rec, RunFailure):
            continue
        lim = InputLimits.of(rec.meta)
        if lim is not None:
            out[str(rec.meta.get("run_id") or f"run{i:04d}")] = lim
    return out


def _robot_limits(steps: pd.DataFrame) -> dict[str, InputLimits]:
    """Limits per run from the steps' ``robot`` column (no spec known)."""
    if "robot" not in steps.columns:
        return {}
    out = {}
    for run_id, name in steps.groupby("run_id", sort=False)["robot"].first().items():
        lim = InputLimits.of({"robot": name})
        if lim is not None:
            out[str(run_id)] = lim
    return out


def _group_limits(steps: pd.DataFrame, hue: str, groups: Sequence[Any],
                  limits: Mapping[str, InputLimits]) -> dict[Any, set[InputLimits]]:
    runs = steps.groupby("run_id", sort=False)[hue].first()
    out: dict[Any, set[InputLimits]] = {g: set() for g in groups}
    for run_id, g in runs.items():
        lim = limits.get(str(run_id))
        if lim is not None and g in out:
            out[g].add(lim)
    return out


def _draw_limit_lines(ax: Axes, per_group: Mapping[Any, set[InputLimits]],
                      values: Callable[[InputLimits], Sequence[float]], label: str) -> None:
    """Horizontal limit lines: once if every group has the same, else per group colour."""
    distinct = {lim for s in per_group.values() for lim in s}
    lines = {v for lim in distinct for v in values(lim) if math.isfinite(v)}
    if not lines:
        return
    groups = list(per_group)
    colors = palette(groups)
    same = len({frozenset(values(lim)) for lim in distinct}) == 1
    if same:
        for j, v in enumerate(sorted(set(values(next(iter(distinct)))))):
            ax.axhline(v, **style.LIMIT_STYLE, label=label if j == 0 else None)
        return
    for g in groups:
        vals = sorted({v for lim in per_group[g] for v in values(lim) if math.isfinite(v)})
        for j, v in enumerate(vals):
            ax.axhline(v, color=colors[g], ls=":", lw=0.9,
                       label=f"{g} {label}" if j == 0 else None)


# ---------------------------------------------------------------------- panels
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

    The legend lists the groups first, then ``reference`` and ``start``.

    Args:
        ax: Axes to draw into.
        steps: A :func:`~analysis.tables.step_table`.
        hue: Grouping column for colours and the legend.
        order: Group order (default: experiment order, else first appearance).
        reference: Draw the reference path (dashed black).
        starts: Mark each run's start point (open circle).

    Returns:
        ``ax`` (equal aspect, x and y in m).

    """
    _need(steps, ["run_id", "x", "y", "x_ref", "y_ref", hue], "steps")
    groups = _order(steps, hue, order)
    colors = palette(groups)
    for g in groups:
        sub = steps[steps[hue] == g]
        runs = list(sub.groupby("run_id", sort=False))
        many = len(runs) > 5
        for j, (_, r) in enumerate(runs):
            ax.plot(r["x"], r["y"], color=colors[g], lw=0.6 if many else 1.1,
                    alpha=0.45 if many else 0.9, rasterized=many,
                    label=str(g) if j == 0 else None)
    if reference:
        for i, (_, r) in enumerate(_reference_runs(steps).groupby("run_id", sort=False)):
            ax.plot(r["x_ref"], r["y_ref"], **style.REFERENCE_STYLE, zorder=3,
                    label="reference" if i == 0 else None)
    if starts:
        first = steps.groupby("run_id", sort=False)[["x", "y"]].first()
        ax.plot(first["x"], first["y"], **style.START_STYLE, zorder=4, label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    _legend(ax)
    ax.grid(True)
    return ax


def plot_band(ax: Axes, steps: pd.DataFrame, column: str, hue: str = "label",
              order: Sequence[str] | None = None, band: tuple[float, float] = (10.0, 90.0),
              scale: float = 1.0, floor: float | None = None) -> Axes:
    """``column`` over time per group: the run itself, or the median and a percentile band.

    Args:
        ax: Axes to draw into.
        steps: A :func:`~analysis.tables.step_table`.
        column: Per-step column to plot (e.g. ``e_p``).
        hue: Grouping column.
        order: Group order.
        band: Lower and upper percentiles of the band for groups of several runs.
        scale: Factor applied to the values.
        floor: Values below it are drawn at it (log axes).

    Returns:
        ``ax`` (time in s on x).

    """
    _need(steps, ["run_id", "t", column, hue], "steps")
    groups = _order(steps, hue, order)
    colors = palette(groups)
    for msg in pooled_columns(steps, hue):
        warnings.warn(msg, UserWarning, stacklevel=2)
    for g in groups:
        sub = steps[steps[hue] == g]
        wide = sub.pivot_table(index="t", columns="run_id", values=column, aggfunc="first",
                               dropna=False)
        t, v = wide.index.to_numpy(float), wide.to_numpy(float) * scale
        keep = ~np.all(np.isnan(v), axis=1)  # e.g. the first step of a rate
        t, v = t[keep], v[keep]
        if floor is not None:
            v = np.maximum(v, floor)
        if v.shape[1] == 1:
            ax.plot(t, v[:, 0], color=colors[g], label=str(g))
            continue
        lo, med, hi = np.nanpercentile(v, [band[0], 50.0, band[1]], axis=1)
        ax.fill_between(t, lo, hi, color=colors[g], alpha=0.25, lw=0)
        ax.plot(t, med, color=colors[g],
                label=f"{g} (median, {band[0]:g}-{band[1]:g} %, n={v.shape[1]})")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(_SIGNALS.get(column, (column, None))[0])
    ax.grid(True)
    _legend(ax)
    return ax


def plot_errors(ax: Axes, steps: pd.DataFrame, error: str = "e_p", hue: str = "label",
                order: Sequence[str] | None = None, band: tuple[float, float] = (10.0, 90.0),
                log: bool = False, floor: float = style.LOG_FLOOR) -> Axes:
    """Tracking error ``e_p(t)`` (m) or ``e_R(t)`` (rad) per group (see :func:`plot_band`).

    Args:
        ax: Axes to draw into.
        steps: A :func:`~analysis.tables.step_table`.
        error: ``e_p`` or ``e_R``.
        hue: Grouping column.
        order: Group order.
        band: Percentiles of the Monte Carlo band.
        log: Logarithmic y axis, from ``floor`` up: round-off errors (1e-16 on the exact
            plant) are drawn at the floor instead of filling the panel.
        floor: Lowest value of the log axis (m or rad; default 1e-8).

    Returns:
        ``ax``.

    """
    if error not in ("e_p", "e_R"):
        raise ValidationError("error", f"unknown {error!r}; valid: e_p, e_R")
    plot_band(ax, steps, error, hue, order, band, floor=floor if log else None)
    if log:
        ax.set_yscale("log")
        top = float(np.nanmax(steps[error].to_numpy(float))) if len(steps) else 1.0
        # a little room under the floor: a run floored there stays visible over the spine
        ax.set_ylim(floor / 3.0, max(top * 2.0, floor * 10.0))
    return ax


def plot_inputs(ax: Axes, steps: pd.DataFrame, channel: str = "mu", hue: str = "label",
                order: Sequence[str] | None = None, band: tuple[float, float] = (10.0, 90.0),
                reference: bool = True, limits: bool | Mapping[str, InputLimits] = True,
                t_max: float | None = None) -> Axes:
    """Applied input ``μ(t)`` (m/s) or ``ω(t)`` (rad/s) per group, reference and limits.

    The reference input is dashed black, the box limits dotted red (one pair when every
    group has the same limits, else a pair per group in its colour).

    Args:
        ax: Axes to draw into.
        steps: A :func:`~analysis.tables.step_table`.
        channel: ``mu`` or ``omega``.
        hue: Grouping column.
        order: Group order.
        band: Percentiles of the Monte Carlo band.
        reference: Draw the reference input.
        limits: ``True``: the robots' limits (from the ``robot`` column); a mapping run
            id -> :class:`InputLimits` (:func:`input_limits`): the controllers' own box;
            ``False``: none.
        t_max: Draw only ``t <= t_max`` (s), e.g. the first second.

    Returns:
        ``ax``.

    """
    if channel not in ("mu", "omega"):
        raise ValidationError("channel", f"unknown {channel!r}; valid: mu, omega")
    if t_max is not None:
        steps = steps[steps["t"] <= t_max]
    plot_band(ax, steps, channel, hue, order, band)
    ref_col = _SIGNALS[channel][1]
    if reference:
        for i, (_, r) in enumerate(_reference_runs(steps).groupby("run_id", sort=False)):
            ax.plot(r["t"], r[ref_col], **style.REFERENCE_STYLE,
                    label="reference" if i == 0 else None)
    if limits is not False:
        lims = _robot_limits(steps) if limits is True else dict(limits)  # type: ignore[arg-type]
        j = 0 if channel == "mu" else 1
        groups = _order(steps, hue, order)
        _draw_limit_lines(ax, _group_limits(steps, hue, groups, lims),
                          lambda lim: (lim.u_min[j], lim.u_max[j]), "limits")
    _legend(ax)
    return ax


def _with_rates(steps: pd.DataFrame) -> pd.DataFrame:
    """``steps`` with ``dmu_dt`` and ``domega_dt``: backward differences of the inputs."""
    out = steps.copy()
    g = out.groupby("run_id", sort=False)
    dt = g["t"].diff()
    for c in ("mu", "omega"):
        out[f"d{c}_dt"] = g[c].diff() / dt
    return out


def plot_input_rates(ax: Axes, steps: pd.DataFrame, channel: str = "mu", hue: str = "label",
                     order: Sequence[str] | None = None,
                     limits: Mapping[str, InputLimits] | None = None,
                     t_max: float | None = None) -> Axes:
    """Rate of the applied input, ``(u_k - u_{k-1}) / dt`` (m/s², rad/s²), and rate limits.

    Args:
        ax: Axes to draw into.
        steps: A :func:`~analysis.tables.step_table`.
        channel: ``mu`` or ``omega``.
        hue: Grouping column.
        order: Group order.
        limits: Run id -> :class:`InputLimits`; declared rate limits are drawn dotted red.
        t_max: Draw only ``t <= t_max`` (s).

    Returns:
        ``ax``.

    """
    if channel not in ("mu", "omega"):
        raise ValidationError("channel", f"unknown {channel!r}; valid: mu, omega")
    rates = _with_rates(steps)
    if t_max is not None:
        rates = rates[rates["t"] <= t_max]
    plot_band(ax, rates, f"d{channel}_dt", hue, order)
    if limits:
        j = 0 if channel == "mu" else 1
        groups = _order(rates, hue, order)
        per_group = {g: {lim for lim in s if lim.max_rate is not None}
                     for g, s in _group_limits(rates, hue, groups, limits).items()}
        _draw_limit_lines(ax, per_group, lambda lim: (-lim.max_rate[j], lim.max_rate[j])
                          if lim.max_rate else (), "rate limits")
    _legend(ax)
    return ax


def plot_controller_time(ax: Axes, steps: pd.DataFrame, hue: str = "label",
                         order: Sequence[str] | None = None, log: bool = True) -> Axes:
    """Box plot of the per-step controller wall time (ms) per group (paper Fig. 9).

    Boxes span the quartiles, whiskers 1.5 IQR, fliers beyond; the median is printed
    under each box's name (the tick label), where neither fliers nor a title can cover it.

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
    ticks = [f"{g}\n{np.median(d):.3g} ms" for g, d in zip(groups, data, strict=True)]
    box = ax.boxplot(data, tick_labels=ticks, patch_artist=True, widths=0.6,
                     medianprops={"color": "k", "lw": 1.0},
                     flierprops={"markersize": 1.5, "alpha": 0.4, "mew": 0.4})
    for patch, fliers, g in zip(box["boxes"], box["fliers"], groups, strict=True):
        patch.set_facecolor(colors[g])
        patch.set_alpha(0.6)
        fliers.set_markeredgecolor(colors[g])
    if log:
        ax.set_yscale("log")
        plain = FuncFormatter(lambda v, _: f"{v:g}")
        ax.yaxis.set_major_formatter(plain)
        ax.yaxis.set_minor_formatter(FuncFormatter(
            lambda v, _: f"{v:g}" if f"{v:.0e}"[0] in "25" else ""))
    ax.set_ylabel("controller time per step [ms]")
    ax.set_xlabel("controller (median per step)")
    ax.grid(True, axis="y")
    return ax


def plot_ablation(ax: Axes, runs: pd.DataFrame, metric: str = "e_p_rmse", by: str = "label",
                  hue: str | None = None, order: Sequence[Any] | None = None,
                  log: bool = True) -> Axes:
    """Bars of a run metric, mean ± std over the runs of each group (seeds, other factors).

    Args:
        ax: Axes to draw into.
        runs: A :func:`~analysis.tables.run_table`; errored runs, and runs without a
            ``by`` (or ``hue``) value (e.g. feedback laws have no horizon), are left out.
        metric: Run metric (a :data:`~analysis.tables.METRIC_COLUMNS` name).
        by: Column for the bar positions.
        hue: Optional column for grouped bars within a position.
        order: Order of the ``by`` values.
        log: Logarithmic y axis (default: errors of ablations differ by decades).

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
        # on a log axis the lower error bar stops at the bar's tenth, never below zero
        lower = np.minimum(std, 0.9 * mean) if log else std
        ax.bar(pos, mean, width, yerr=np.vstack([lower, std]), capsize=1.5,
               color=colors[h], error_kw={"lw": 0.6},
               label=None if h is None else f"{hue}={h}")
    ax.set_xticks(np.arange(len(xs)), [str(x) for x in xs])
    ax.tick_params(axis="x", labelrotation=20)
    ax.set_xlabel(by)
    ax.set_ylabel(header)
    if log:
        ax.set_yscale("log")
    if hue:
        _legend(ax)
    ax.grid(True, axis="y")
    return ax


def plot_obstacles(ax: Axes, obstacles: Sequence[Any], t: float = 0.0) -> Axes:
    """Keep-outs at time ``t`` (s): the shape (grey) and the shape grown by its margin (dashed).

    Args:
        ax: Axes to draw into.
        obstacles: :class:`gmpc.kinds.Obstacle` declarations (or their tables).
        t: Time of the drawn positions (moving obstacles).

    Returns:
        ``ax``.

    """
    for j, ob in enumerate(obstacles_of(parse(list(obstacles)))):
        patches = ob.patches(color="0.5", alpha=0.6, zorder=2,
                             label="obstacle" if j == 0 else None)
        for p in patches:
            ax.add_patch(p)
        ob.place_patches(ax, patches, t)
        o, r = ob.offset_at(t), ob.shape.extent + ob.margin
        ax.update_datalim([(o[0] - r, o[1] - r), (o[0] + r, o[1] + r)])
    return ax


def plot_predictions(ax: Axes, record: RunRecord, predictions: Predictions | None = None,
                     at: Sequence[int] | int = 6) -> Axes:
    """The reference, the executed path and the predicted horizons at a few steps.

    Args:
        ax: Axes to draw into.
        record: The run.
        predictions: Its recorded horizons (:class:`gmpc.horizons.Predictions`; default
            ``record.predictions``); steps without a prediction (NaN rows) are skipped.
        at: Steps whose horizon is drawn, or how many, spread evenly over the run.

    Returns:
        ``ax`` (x, y in m); the horizons are coloured by time (viridis), their first pose
        marked.

    """
    pred = predictions if predictions is not None else record.predictions
    if pred is None:
        raise ValidationError("predictions", "the run was recorded without predictions; "
                                             "rerun it with --record-predictions")
    xp = np.asarray(pred.x_pred, dtype=float)
    valid = np.flatnonzero(pred.available)
    if not len(valid):
        raise ValidationError("predictions", "no step has a prediction")
    if isinstance(at, int):
        ks = valid[np.unique(np.linspace(0, len(valid) - 1, max(at, 1)).round().astype(int))]
    else:
        ks = np.asarray([k for k in at if k in set(valid.tolist())], dtype=int)
    ax.plot(record.pose_ref[:, 0], record.pose_ref[:, 1], **style.REFERENCE_STYLE,
            label="reference")
    ax.plot(record.pose[:, 0], record.pose[:, 1], color="0.55", lw=1.0, label="executed")
    cmap = matplotlib.colormaps["viridis"]
    t = np.asarray(pred.t, dtype=float)
    span = max(float(t[ks[-1]] - t[ks[0]]), 1e-12)
    for i, k in enumerate(ks):
        c = cmap(0.8 * float(t[k] - t[ks[0]]) / span)
        ax.plot(xp[k, :, 0], xp[k, :, 1], "-", marker=".", ms=2.5, color=c, lw=1.0,
                label="predicted horizon" if i == 0 else None)
        ax.plot(xp[k, 0, 0], xp[k, 0, 1], "o", ms=3, color=c)
        ax.annotate(f"{t[k]:.1f} s", (xp[k, 0, 0], xp[k, 0, 1]), xytext=(-4, -4),
                    textcoords="offset points", ha="right", va="top",
                    fontsize=style.FONT_SIZE - 2, color=c)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True)
    _legend(ax)
    return ax


# ---------------------------------------------------------------------- figures
def new_figure(nrows: int = 1, ncols: int = 1, size: tuple[float, float] | None = None,
               **kwargs: Any) -> tuple[Figure, Any]:
    """A Figure on an Agg canvas (no pyplot) and its axes (a 2-D array).

    Args:
        nrows: Rows of panels.
        ncols: Columns of panels.
        size: Size of the whole figure (in); default :func:`analysis.style.figsize`.
        **kwargs: Passed to :meth:`~matplotlib.figure.Figure.subplots`.

    """
    fig = Figure(figsize=size or style.figsize(ncols, 2.4 * nrows), layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, squeeze=False, **kwargs)


def save_figure(fig: Figure, stem: str | Path, dpi: int = style.DPI) -> list[Path]:
    """Write ``stem.png`` (``dpi``) and ``stem.svg`` (folders created); returns both paths."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    with style.rc():
        fig.savefig(paths[0], dpi=dpi)
        fig.savefig(paths[1])
    return paths


def figure_title(title: str, what: str = "") -> str:
    """A figure title: ``what`` (e.g. ``"Paths"``), then the experiment's title.

    ``" (quick)"`` (quick mode is said in the report, not in a paper's figure) is dropped
    and the two parts are joined by an em dash, so that no title has two colons.
    """
    title = title.replace(" (quick)", "").strip().rstrip(":")
    what = what.strip().rstrip(":")
    if what and title:
        return f"{what} — {title}"
    return what or title


def _title(fig: Figure, title: str) -> None:
    if title:
        width = fig.get_figwidth()
        fig.suptitle(textwrap.fill(title, int(13.5 * width)), fontsize=style.FONT_SIZE + 1)


def figure_paths(steps: pd.DataFrame, title: str = "", obstacles: Sequence[Any] = (),
                 **kwargs: Any) -> Figure:
    """XY paths (:func:`plot_paths`) in one figure a column wide; legend underneath.

    ``obstacles`` (declarations, see :func:`plot_obstacles`) are drawn at ``t = 0``.
    """
    with style.rc():
        fig, ax = new_figure(size=(style.COLUMN_WIDTH, 3.4))
        plot_paths(ax[0, 0], steps, **kwargs)
        if obstacles:
            plot_obstacles(ax[0, 0], obstacles)
        _figure_legend(fig, [ax[0, 0]])
        _title(fig, title)
    return fig


def figure_obstacles(steps: pd.DataFrame, obstacles: Sequence[Any], title: str = "",
                     **kwargs: Any) -> Figure:
    """Paths with the obstacles: the whole run, and a close-up of each obstacle."""
    obs = obstacles_of(parse(list(obstacles)))
    with style.rc():
        n = 1 + len(obs)
        fig, ax = new_figure(1, n, size=style.figsize(n, 2.8))
        plot_paths(ax[0, 0], steps, **kwargs)
        plot_obstacles(ax[0, 0], obs)
        for j, ob in enumerate(obs):
            a = ax[0, 1 + j]
            plot_paths(a, steps, starts=False, **kwargs)
            plot_obstacles(a, obs)
            w = 4 * (ob.shape.extent + ob.margin)
            a.set_xlim(ob.origin[0] - w, ob.origin[0] + w)
            a.set_ylim(ob.origin[1] - w, ob.origin[1] + w)
            a.set_title(f"obstacle {j}")
        _figure_legend(fig, ax[0], ncol=4)
        _title(fig, title)
    return fig


def figure_clearance(steps: pd.DataFrame, title: str = "", hue: str = "label") -> Figure:
    """Clearance to the nearest obstacle over time (m; below 0 = collision)."""
    _need(steps, ["t", "clearance", hue], "steps")
    with style.rc():
        fig, ax = new_figure(size=(style.COLUMN_WIDTH, 2.8))
        a = ax[0, 0]
        groups = _order(steps, hue, None)
        colors = palette(groups)
        for g in groups:
            for j, (_, r) in enumerate(steps[steps[hue] == g].groupby("run_id", sort=False)):
                a.plot(r["t"], r["clearance"], color=colors[g],
                       label=str(g) if j == 0 else None)
        a.axhline(0.0, color="k", lw=0.8)
        a.set_xlabel("t [s]")
        a.set_ylabel("clearance [m]")
        a.set_ylim(-0.05, 0.25)
        a.grid(True)
        _figure_legend(fig, [a])
        _title(fig, title)
    return fig


def figure_errors(steps: pd.DataFrame, title: str = "", log: bool = False,
                  **kwargs: Any) -> Figure:
    """``e_p(t)`` above ``e_R(t)`` (:func:`plot_errors`), a column wide, one legend."""
    with style.rc():
        fig, ax = new_figure(2, 1, size=(style.COLUMN_WIDTH, 3.8), sharex=True)
        plot_errors(ax[0, 0], steps, "e_p", log=log, **kwargs)
        plot_errors(ax[1, 0], steps, "e_R", log=log, **kwargs)
        ax[0, 0].set_xlabel("")
        _figure_legend(fig, ax[:, 0], ncol=2)
        _title(fig, title)
    return fig


def figure_inputs(steps: pd.DataFrame, title: str = "",
                  limits: Mapping[str, InputLimits] | None = None, zoom: float = ZOOM_S,
                  **kwargs: Any) -> Figure:
    """``μ(t)`` and ``ω(t)`` over the run and over its first ``zoom`` seconds.

    Rows: ``μ``, ``ω`` and, when a controller declares a rate limit, ``dμ/dt`` and
    ``dω/dt`` with the limits; columns: the whole run, its first ``zoom`` s (where the
    inputs saturate while the start error is worked off).

    Args:
        steps: A :func:`~analysis.tables.step_table`.
        title: Figure title.
        limits: Run id -> :class:`InputLimits` (:func:`input_limits`); default: the robots'.
        zoom: Length of the enlarged start (s); 0 = no second column.
        **kwargs: Passed to :func:`plot_inputs` (``hue``, ``order``, ``band``).

    """
    rate = bool(limits) and any(lim.max_rate is not None for lim in (limits or {}).values())
    rows = ["mu", "omega"] + (["dmu_dt", "domega_dt"] if rate else [])
    t_end = float(steps["t"].max()) if len(steps) else 0.0
    zoom = zoom if 0 < zoom < t_end else 0.0
    ncols = 2 if zoom else 1
    with style.rc():
        fig, ax = new_figure(len(rows), ncols, size=(style.COLUMN_WIDTH, 1.55 * len(rows) + 0.7),
                             gridspec_kw={"width_ratios": [2.2, 1.0]} if zoom else None)
        for i, row in enumerate(rows):
            for j in range(ncols):
                a, t_max = ax[i, j], (zoom if j == 1 else None)
                if row in ("mu", "omega"):
                    plot_inputs(a, steps, row, limits=True if limits is None else limits,
                                t_max=t_max, **kwargs)
                else:
                    plot_input_rates(a, steps, row[1:-3], hue=kwargs.get("hue", "label"),
                                     order=kwargs.get("order"), limits=limits, t_max=t_max)
                if i < len(rows) - 1:
                    a.set_xlabel("")
                if j == 1:
                    a.set_ylabel("")
                    a.sharey(ax[i, 0])
        if zoom:
            ax[0, 1].set_title(f"first {zoom:g} s")
            ax[0, 0].set_title("whole run")
        _figure_legend(fig, ax.ravel(), ncol=3)
        _title(fig, title)
    return fig


def figure_controller_time(steps: pd.DataFrame, title: str = "", **kwargs: Any) -> Figure:
    """Controller-time box plots (:func:`plot_controller_time`).

    A column wide up to five controllers, the text width beyond.
    """
    hue = kwargs.get("hue", "label")
    n = steps[hue].nunique() if hue in steps else 4
    with style.rc():
        fig, ax = new_figure(size=(style.COLUMN_WIDTH if n <= 5 else style.TEXT_WIDTH, 2.8))
        plot_controller_time(ax[0, 0], steps, **kwargs)
        if n > 3:
            ax[0, 0].tick_params(axis="x", labelrotation=25)
        _title(fig, title)
    return fig


def figure_ablation(runs: pd.DataFrame, axes: Sequence[str],
                    metrics: Sequence[str] = ("e_p_rmse",), hue: str | None = None,
                    title: str = "", log: bool = True) -> Figure:
    """A grid of :func:`plot_ablation` panels: a column per factor, a row per metric.

    Main effects: each bar of the panel for factor ``axes[j]`` averages over every other
    factor and the seeds. Bars are grouped by ``hue`` if given; the y axes are
    logarithmic by default.
    """
    axes = list(axes) or ["label"]
    metrics = [metrics] if isinstance(metrics, str) else list(metrics)
    with style.rc():
        fig, ax = new_figure(len(metrics), len(axes),
                             size=style.figsize(len(axes), 2.4 * len(metrics) + 0.3))
        for row, metric in zip(ax, metrics, strict=True):
            for a, name in zip(row, axes, strict=True):
                plot_ablation(a, runs, metric, by=name, hue=hue if hue != name else None,
                              log=log)
        if hue:
            _figure_legend(fig, ax.ravel(), ncol=4)
        _title(fig, title)
    return fig


def figure_predictions(record: RunRecord, predictions: Predictions | None = None,
                       title: str = "", at: Sequence[int] | int = 6) -> Figure:
    """The predicted horizons of one run at a few steps over its path (a column wide)."""
    with style.rc():
        fig, ax = new_figure(size=(style.COLUMN_WIDTH, 3.4))
        plot_predictions(ax[0, 0], record, predictions, at)
        _figure_legend(fig, [ax[0, 0]])
        _title(fig, title)
    return fig


def experiment_figures(steps: pd.DataFrame, runs: pd.DataFrame, out: str | Path,
                       kinds: Sequence[str] = FIGURE_KINDS[:4], title: str = "",
                       ablation_axes: Sequence[str] = (),
                       ablation_metrics: Sequence[str] = ("e_p_rmse",),
                       ablation_hue: str | None = None, log_errors: bool = False,
                       obstacles: Sequence[Any] = (),
                       limits: Mapping[str, InputLimits] | None = None
                       ) -> dict[str, list[Path]]:
    """Draw and save the standard figures of an experiment into ``out``.

    Args:
        steps: Its :func:`~analysis.tables.step_table`.
        runs: Its :func:`~analysis.tables.run_table`.
        out: Folder for ``<kind>.png`` and ``<kind>.svg``.
        kinds: Which of :data:`FIGURE_KINDS` to draw.
        title: The experiment's title (``" (quick)"`` is dropped, see :func:`figure_title`).
        ablation_axes: Factors of the ablation figure (default: the label).
        ablation_metrics: Metrics of the ablation figure (one row each).
        ablation_hue: Grouping of the ablation bars.
        log_errors: Logarithmic error axes (floored at :data:`analysis.style.LOG_FLOOR`).
        obstacles: The plant's obstacles (``obstacles`` figure; ``clearance`` reads the
            steps' ``clearance`` column).
        limits: Run id -> :class:`InputLimits` of the controllers (:func:`input_limits`):
            the inputs figure draws their box and, when declared, their rate limits;
            default: the robots' box.

    Returns:
        Kind -> written files (PNG, SVG).

    """
    unknown = [k for k in kinds if k not in FIGURE_KINDS]
    if unknown:
        raise ValidationError("figures", f"unknown {unknown}; valid: {', '.join(FIGURE_KINDS)}")
    out = Path(out)
    written: dict[str, list[Path]] = {}
    for kind in kinds:
        if kind != "ablation" and steps.empty:
            continue
        if kind == "paths":
            fig = figure_paths(steps, figure_title(title, "Paths"))
        elif kind == "errors":
            fig = figure_errors(steps, figure_title(title, "Tracking errors"), log=log_errors)
        elif kind == "inputs":
            fig = figure_inputs(steps, figure_title(title, "Inputs"), limits=limits)
        elif kind == "controller_time":
            fig = figure_controller_time(steps, figure_title(title, "Controller time"))
        elif kind == "obstacles":
            fig = figure_obstacles(steps, obstacles, figure_title(title, "Paths and obstacles"))
        elif kind == "clearance":
            if "clearance" not in steps:
                continue
            fig = figure_clearance(steps, figure_title(title, "Clearance"))
        else:
            if not (runs["status"] == "ok").any():
                continue
            fig = figure_ablation(runs, ablation_axes, ablation_metrics, ablation_hue,
                                  figure_title(title, "Ablation"))
        written[kind] = save_figure(fig, out / kind)
    return written


# ---------------------------------------------------------------------- run folders
#: Metadata that may differ between the runs of one group (a Monte Carlo's seeds).
_POOL_FREE = {"run_id", "seed", "start", "final_pose", "build_time_s", "task_hash", "label",
              "variant", "folder", "contact_steps"}


def _flat(d: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    out: dict[str, str] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flat(v, f"{key}."))
        else:
            out[key] = json.dumps(v, sort_keys=True, default=str)
    return out


def load_run_folders(paths: Sequence[str | Path]) -> list[RunRecord]:
    """Runs of run folders, labelled by folder name (``meta["label"]``, ``meta["run_id"]``).

    A run folder (``steps.csv`` + ``meta.json``, e.g. from ``gmpc run``) is labelled by
    its folder name (with its parent's name when two folders share one); an experiment
    folder contributes all its runs under their own labels. Failed runs are skipped.

    Raises:
        ValidationError: A path holds no run, two paths hold the same run folder (the
            same folder twice, or an experiment folder and one of its runs), or a run
            cannot be drawn (non-finite poses, a label with a NUL character).

    """
    items: list[tuple[Path, RunRecord, bool]] = []
    given: dict[Path, str] = {}  # run folder (resolved) -> the argument that holds it
    for p in paths:
        path = Path(p)
        if not path.exists():
            raise ValidationError("RUN_DIR", f"{str(p)!r} does not exist")
        for folder in _run_folders_of(path):
            if folder in given:
                raise ValidationError("RUN_DIR", f"{str(p)!r} and {given[folder]!r} hold the "
                                                 f"same run folder {str(folder)!r}: give each "
                                                 "run once (it would be pooled twice)")
            given[folder] = str(p)
        recs = [r for r in load_runs(path) if isinstance(r, RunRecord)]
        single = (path / "steps.csv").is_file()
        items += [(path, r, single) for r in recs]
    if not items:
        raise ValidationError("RUN_DIR", "no successful run in the given folders")
    names = [p.resolve().name for p, _, _ in items]
    out = []
    for i, (path, rec, single) in enumerate(items):
        meta = dict(rec.meta)
        if single:
            name = names[i]
            if names.count(name) > 1:
                name = f"{path.resolve().parent.name}/{name}"
            meta["label"], meta["run_id"] = name, f"{i:03d}:{name}"
        else:
            meta["run_id"] = f"{i:03d}:{meta.get('run_id', i)}"
        meta["folder"] = str(path)
        rec = dataclasses.replace(rec, meta=meta)
        check_drawable(rec, str(path))
        out.append(rec)
    return out


def _run_folders_of(path: Path) -> set[Path]:
    """The run folders (resolved) that :func:`analysis.tables.load_runs` reads under ``path``."""
    if (path / "steps.csv").is_file() or (path / "error.json").is_file():
        return {path.resolve()}
    base = path / "runs" if (path / "runs").is_dir() else path
    if not base.is_dir():
        return set()
    return {d.resolve() for d in base.iterdir() if d.is_dir() and not d.name.startswith(".")}


def check_drawable(record: RunRecord, where: str) -> None:
    """Refuse a run that cannot be drawn (rather than empty axes or a crash).

    Args:
        record: The run.
        where: Its folder (or a name): the field of the error.

    Raises:
        ValidationError: Non-finite poses or reference poses (the first bad step and the
            count), or a label, controller or run id holding a NUL character.

    """
    for key in ("label", "controller", "run_id"):
        if "\0" in str(record.meta.get(key, "")):
            raise ValidationError(where, f"the run's {key} {str(record.meta[key])!r} holds a "
                                         "NUL character; labels must be printable text")
    for name, arr in (("pose", record.pose), ("pose_ref", record.pose_ref)):
        bad = ~np.all(np.isfinite(np.asarray(arr, dtype=float)[:, :2]), axis=1)
        if bad.any():
            raise ValidationError(where, f"{name} (x, y) is not finite at step "
                                         f"{int(np.argmax(bad))} ({int(bad.sum())} of "
                                         f"{len(bad)} steps): a run with non-finite poses "
                                         "cannot be drawn")


#: Step-table columns that may differ between the runs of one band (a Monte Carlo group).
_BAND_FREE = {"run_id", "seed", "label", "variant", "experiment"}


def pooled_columns(steps: pd.DataFrame, hue: str) -> list[str]:
    """Warnings for groups of a step table whose runs differ in a descriptor column.

    The step-table form of :func:`pooled_differences` (which reads the full run metadata):
    the descriptor columns of :data:`gmpc.columns.DESCRIPTORS` present in ``steps``
    (controller, formulation, horizon, solver, robot, plant, reference, ...), the seed
    and the run's own identifiers excepted.

    Returns:
        One message per group whose runs differ, naming the columns.

    """
    cols = [c for c in DESCRIPTORS if c in steps.columns and c not in _BAND_FREE and c != hue]
    if not cols:
        return []
    per_run = steps.groupby("run_id", sort=False)[[hue, *cols]].first()
    msgs = []
    for g, sub in per_run.groupby(hue, sort=False):
        if len(sub) < 2:
            continue
        diff = [c for c in cols if sub[c].astype(str).nunique() > 1]
        if diff:
            msgs.append(f"group {hue}={g!s} pools {len(sub)} runs whose {', '.join(diff)} "
                        "differ; its band mixes different settings")
    return msgs


def pooled_differences(records: Sequence[RunRecord], steps: pd.DataFrame,
                       hue: str) -> list[str]:
    """Warnings for groups that pool runs with different settings.

    Settings are the run metadata (spec, controller, robot, plant, reference and its
    parameters), seeds and start poses excepted (they differ between the runs of a Monte
    Carlo group).

    Returns:
        One message per such group, naming the differing settings.

    """
    groups = steps.groupby("run_id", sort=False)[hue].first()
    by_group: dict[Any, list[dict[str, str]]] = {}
    for i, rec in enumerate(records):
        rid = str(rec.meta.get("run_id") or f"run{i:04d}")
        if rid not in groups.index:
            continue
        flat = {k: v for k, v in _flat(rec.meta).items() if k.split(".")[0] not in _POOL_FREE}
        by_group.setdefault(groups[rid], []).append(flat)
    msgs = []
    for g, flats in by_group.items():
        keys = sorted({k for f in flats for k in f})
        diff = [k for k in keys if len({f.get(k) for f in flats}) > 1]
        if diff:
            shown = ", ".join(diff[:6]) + (", ..." if len(diff) > 6 else "")
            msgs.append(f"group {hue}={g!s} pools {len(flats)} runs whose settings differ "
                        f"({shown}); its band mixes different experiments")
    return msgs


def run_figures(paths: Sequence[str | Path], out: str | Path, group_by: str | None = None,
                kinds: Sequence[str] = RUN_FIGURE_KINDS, title: str = "",
                log_errors: bool | None = None) -> dict[str, list[Path]]:
    """Figures of any run folders (``gmpc plot``): one series per folder, or grouped.

    Args:
        paths: Run folders (``gmpc run --out``, an experiment's ``runs/<id>``) or
            experiment folders.
        out: Folder for ``<kind>.png|svg`` (``predictions_<label>`` per run that
            recorded its horizons).
        group_by: A step-table column (e.g. ``controller``, ``horizon``) to pool runs by
            (median and band); default: one series per folder. Groups whose runs differ
            in other settings give a :class:`UserWarning`.
        kinds: Which of :data:`RUN_FIGURE_KINDS` to draw.
        title: Figure title.
        log_errors: Logarithmic error axes; default: when an error spans more than three
            decades.

    Returns:
        Kind -> written files.

    Raises:
        ValidationError: Unknown kind or ``group_by`` column, no run, a run given twice,
            or a run that cannot be drawn (:func:`load_run_folders`).

    """
    unknown = [k for k in kinds if k not in RUN_FIGURE_KINDS]
    if unknown:
        raise ValidationError("kinds", f"unknown {unknown}; valid: {', '.join(RUN_FIGURE_KINDS)}")
    if "\0" in title:
        raise ValidationError("--title", "holds a NUL character; give printable text")
    records = load_run_folders(paths)
    steps = step_table(records)
    hue = group_by or "label"
    if hue not in steps.columns:
        raise ValidationError("--group-by", f"unknown column {hue!r}; valid: "
                                            f"{', '.join(map(str, steps.columns))}")
    if steps[hue].isna().any():
        steps[hue] = steps[hue].astype(object).where(steps[hue].notna(), "-")
    for msg in pooled_differences(records, steps, hue):
        warnings.warn(msg, UserWarning, stacklevel=2)
    if log_errors is None:
        e = steps[["e_p", "e_R"]].to_numpy(float)
        e = e[np.isfinite(e) & (e > 0)]
        log_errors = bool(e.size) and float(e.max() / max(e.min(), style.LOG_FLOOR)) > 1e3
    out = Path(out)
    kw: dict[str, Any] = {"hue": hue}
    written: dict[str, list[Path]] = {}
    for kind in kinds:
        if kind == "paths":
            obs = {ob for rec in records for ob in obstacles_of(rec.constraints)}
            fig = figure_paths(steps, figure_title(title, "Paths"),
                               obstacles=sorted(obs, key=repr), **kw)
        elif kind == "errors":
            fig = figure_errors(steps, figure_title(title, "Tracking errors"), log=log_errors,
                                **kw)
        elif kind == "inputs":
            fig = figure_inputs(steps, figure_title(title, "Inputs"),
                                limits=input_limits(records), **kw)
        elif kind == "controller_time":
            fig = figure_controller_time(steps, figure_title(title, "Controller time"), **kw)
        else:
            for rec in records:
                pred = rec.predictions
                if pred is None or not pred.available.any():
                    continue
                name = str(rec.meta["label"]).replace("/", "_").replace(":", "_")
                fig = figure_predictions(rec, pred, figure_title(
                    title, f"Predicted horizons, {rec.meta['label']}"))
                written[f"predictions_{name}"] = save_figure(fig, out / f"predictions_{name}")
            continue
        written[kind] = save_figure(fig, out / kind)
    return written
