"""Tidy tables from closed-loop runs: one row per step, one row per run, group summaries.

Inputs are :class:`~gmpc.record.RunRecord` objects, :class:`RunFailure` objects (a run
that raised), or folders: a run folder written by :meth:`RunRecord.save` (or by an
experiment, see :mod:`analysis.experiment`), or an experiment folder holding ``runs/*``.

* :func:`step_table` — one row per control step, columns :data:`STEP_COLUMNS` (plus one
  column per sweep axis).
* :func:`run_table` — one row per run, columns :data:`RUN_COLUMNS` (plus sweep axes);
  failed runs have ``status = "error"``, their message in ``error`` and NaN metrics.
* :func:`summarize` — mean and sample standard deviation (``ddof = 1``) of the run
  metrics per group (default: per controller label, i.e. across seeds);
  :func:`summary_markdown` renders it as a Markdown table of ``mean ± std``.

Wall-clock columns (:data:`TIMING_COLUMNS`) differ between repeated runs; compare tables
for identity with :func:`deterministic` which drops them.

Example:
    >>> runs = run_table([record])                                  # doctest: +SKIP
    >>> summarize(runs, by=["label"])[["label", "e_p_rmse_mean"]]   # doctest: +SKIP

"""

from __future__ import annotations

import io
import json
import logging
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from analysis.decay import decay_rate
from gmpc import columns
from gmpc import metrics as mt
from gmpc.columns import parquet_metadata
from gmpc.errors import MissingExtraError, ValidationError, require_extra
from gmpc.fsio import (
    TornFolderError,
    check_replaceable,
    dumps,
    read_verified,
    write_folder,
)
from gmpc.record import EXACT_FLOATS, RunRecord

__all__ = [
    "RunFailure",
    "RunItem",
    "STEP_COLUMNS",
    "RUN_COLUMNS",
    "DESCRIPTOR_COLUMNS",
    "METRIC_COLUMNS",
    "TIMING_COLUMNS",
    "SUMMARY_METRICS",
    "means",
    "METRIC_INFO",
    "load_runs",
    "load_tables",
    "read_record",
    "step_table",
    "run_metrics",
    "run_table",
    "summarize",
    "summary_markdown",
    "markdown_table",
    "deterministic",
    "table_format",
    "write_table",
    "read_table",
]

_log = logging.getLogger(__name__)
_warned_csv = False

#: Columns naming what a run is; the first columns of both tables.
DESCRIPTOR_COLUMNS = tuple(columns.DESCRIPTORS)
#: Per-step columns of :func:`step_table`: the descriptors, then the run record's
#: (:data:`gmpc.columns.STEP`; ``controller_time_s`` is the controller call's wall time).
STEP_COLUMNS = DESCRIPTOR_COLUMNS + tuple(columns.STEP)
#: Per-run metrics of :func:`run_table`.
METRIC_COLUMNS = (
    "steps", "duration_s",
    "e_p_rmse", "e_p_ss", "e_p_max", "e_R_rmse", "e_R_ss", "e_R_max",
    "t_conv_e_p_s", "t_conv_e_R_s", "e_p_decay_rate",
    "effort_mu", "effort_omega", "tv_mu", "tv_omega",
    "saturation_fraction", "failures", "inaccurate",
    "controller_time_median_s", "controller_time_p95_s", "controller_time_max_s",
    "build_time_s",
) + (
    # declared constraints measured in the plant (NaN for a run without them)
    "clearance_min", "collision_steps", "constraint_violation_max",
    "constraint_violation_count", "slack_max", "rate_limit_active_fraction",
)
#: Per-run columns of :func:`run_table`.
RUN_COLUMNS = DESCRIPTOR_COLUMNS + ("status", "error") + METRIC_COLUMNS
#: Wall-clock columns: not reproducible, excluded from identity checks.
TIMING_COLUMNS = (
    "controller_time_s", "solver_time_s", "controller_time_median_s", "controller_time_p95_s",
    "controller_time_max_s", "build_time_s",
)
#: Metrics shown in Markdown summaries by default.
SUMMARY_METRICS = (
    "e_p_rmse", "e_p_ss", "e_p_max", "e_R_rmse", "e_R_ss", "e_R_max", "t_conv_e_p_s",
    "tv_omega", "saturation_fraction", "failures", "inaccurate", "controller_time_median_s",
    "controller_time_p95_s",
)
#: Metric -> (Markdown header, display scale). Times in ms in Markdown.
METRIC_INFO: dict[str, tuple[str, float]] = {
    "steps": ("steps", 1.0),
    "duration_s": ("duration [s]", 1.0),
    "e_p_rmse": ("e_p RMSE [m]", 1.0),
    "e_p_ss": ("e_p ss [m]", 1.0),
    "e_p_max": ("e_p max [m]", 1.0),
    "e_R_rmse": ("e_R RMSE [rad]", 1.0),
    "e_R_ss": ("e_R ss [rad]", 1.0),
    "e_R_max": ("e_R max [rad]", 1.0),
    "t_conv_e_p_s": ("t conv e_p [s]", 1.0),
    "t_conv_e_R_s": ("t conv e_R [s]", 1.0),
    "e_p_decay_rate": ("e_p decay rate [1/s]", 1.0),
    "effort_mu": ("∫μ² [m²/s]", 1.0),
    "effort_omega": ("∫ω² [rad²/s]", 1.0),
    "tv_mu": ("TV μ [m/s]", 1.0),
    "tv_omega": ("TV ω [rad/s]", 1.0),
    "saturation_fraction": ("saturated [% of steps]", 100.0),
    "failures": ("solver failures", 1.0),
    "inaccurate": ("inaccurate solves", 1.0),
    "controller_time_median_s": ("ctrl median [ms]", 1e3),
    "controller_time_p95_s": ("ctrl p95 [ms]", 1e3),
    "controller_time_max_s": ("ctrl max [ms]", 1e3),
    "build_time_s": ("build [ms]", 1e3),
    "clearance_min": ("min clearance [m]", 1.0),
    "collision_steps": ("collision steps", 1.0),
    "constraint_violation_max": ("max violation", 1.0),
    "constraint_violation_count": ("violating steps", 1.0),
    "slack_max": ("max slack", 1.0),
    "rate_limit_active_fraction": ("rate limit active", 1.0),
}

_PLANT_KINDS = {"KinematicPlant": "kinematic", "MujocoPlant": "mujoco"}
_INT_COLUMNS = ("variant", "horizon", "seed")


@dataclass(frozen=True)
class RunFailure:
    """A run that raised an exception instead of returning a record.

    Attributes:
        meta: What the run was (the keys a record's ``meta`` has: ``run_id``, ``label``,
            ``seed``, ``spec``, ``robot``, ``reference``, ``dt``, ...).
        error: One-line error message (``ExceptionType: message``).
        traceback: Full traceback text.

    """

    meta: dict[str, Any] = field(default_factory=dict)
    error: str = ""
    traceback: str = ""

    def save(self, out: str | Path, extra: dict[str, str] | None = None, *,
             force: bool = False) -> Path:
        """Write the folder ``out`` as a whole.

        Files: ``error.json`` (meta, error, traceback; strict JSON), ``manifest.json`` and
        ``extra`` files (name -> text). Same whole-or-nothing rule as
        :meth:`gmpc.record.RunRecord.save` (a folder holding files gmpc did not write is
        refused unless ``force``).
        """
        check_replaceable(out, "out", force=force)
        text = dumps({"meta": self.meta, "error": self.error, "traceback": self.traceback})
        return write_folder(out, {"error.json": text, **(extra or {})})

    @classmethod
    def load(cls, path: str | Path) -> RunFailure:
        """Reload from a folder written by :meth:`save` (a verified read, as a record's).

        Raises:
            gmpc.fsio.TornFolderError: The folder does not match its manifest.
            ValidationError: ``error.json`` is not a JSON object (the field is its path).

        """
        where = Path(path) / "error.json"
        _, files = read_verified(path, ("error.json",), what="run folder")
        try:
            data = json.loads(files["error.json"].decode("utf-8"))
        except KeyError as exc:
            raise ValidationError(str(where), "is not in the folder's manifest") from exc
        except (UnicodeDecodeError, ValueError) as exc:
            raise ValidationError(str(where), f"is not JSON ({exc})") from exc
        if not isinstance(data, dict) or not isinstance(data.get("meta", {}), dict):
            raise ValidationError(str(where), "is not a gmpc failure record (a JSON object "
                                              "with meta, error, traceback)")
        return cls(meta=data.get("meta", {}), error=str(data.get("error", "")),
                   traceback=str(data.get("traceback", "")))


RunItem = RunRecord | RunFailure | str | Path


def read_record(path: str | Path) -> RunRecord:
    """Reload a saved run folder (:meth:`gmpc.record.RunRecord.load`, NaN-safe)."""
    return RunRecord.load(path)


def _is_run_folder(p: Path) -> bool:
    return (p / "meta.json").is_file() and (p / "steps.csv").is_file() or (
        p / "error.json").is_file()


def load_runs(path: str | Path) -> list[RunRecord | RunFailure]:
    """Runs stored under ``path``, sorted by folder name.

    ``path`` is one run folder, or a folder whose ``runs/`` (or whose direct subfolders)
    are run folders. Hidden folders (unfinished writes) are ignored.

    Raises:
        ValidationError: ``path`` holds no run.

    """
    p = Path(path)
    if _is_run_folder(p):
        folders = [p]
    else:
        base = p / "runs" if (p / "runs").is_dir() else p
        folders = sorted(d for d in base.iterdir() if d.is_dir() and not d.name.startswith(".")
                         and _is_run_folder(d)) if base.is_dir() else []
    if not folders:
        raise ValidationError("path", f"{str(path)!r} holds no run folder (steps.csv + "
                                      "meta.json or error.json)")
    out: list[RunRecord | RunFailure] = []
    for d in folders:
        if (d / "error.json").is_file() and not (d / "steps.csv").is_file():
            out.append(RunFailure.load(d))
        else:
            out.append(read_record(d))
    return out


def load_tables(out: str | Path) -> dict[str, pd.DataFrame]:
    """The tables an experiment wrote into ``out``, after checking its manifest.

    Returns:
        ``{"runs": runs.parquet, "steps": steps.parquet, "summary": summary.csv}``.

    Raises:
        gmpc.fsio.TornFolderError: The tables are incomplete or come from two different
            writes (an interrupted or concurrent run): rerun the experiment (finished runs
            are reused).

    """
    out = Path(out)
    names = ("runs.parquet", "steps.parquet", "summary.csv")
    # the bytes parsed are the bytes checked against one manifest: a republish racing
    # this read is retried, never returned as a mix (gmpc.fsio.read_verified)
    _, files = read_verified(out, names, what="experiment tables in")
    missing = [n for n in names if n not in files]
    if missing:
        raise TornFolderError(f"experiment tables in {str(out)!r}: {', '.join(missing)} not "
                              "in its manifest (written without the parquet extra?)")
    return {"runs": pd.read_parquet(io.BytesIO(files["runs.parquet"])),
            "steps": pd.read_parquet(io.BytesIO(files["steps.parquet"])),
            "summary": pd.read_csv(io.BytesIO(files["summary.csv"]))}


def _expand(items: Iterable[RunItem] | RunItem) -> list[RunRecord | RunFailure]:
    if isinstance(items, (RunRecord, RunFailure, str, Path)):
        items = [items]
    out: list[RunRecord | RunFailure] = []
    for it in items:
        if isinstance(it, (RunRecord, RunFailure)):
            out.append(it)
        elif isinstance(it, (str, Path)):
            out.extend(load_runs(it))
        else:
            raise ValidationError("runs", f"expected RunRecord, RunFailure or a folder, got "
                                          f"{type(it).__name__}")
    return out


def _describe(meta: dict[str, Any], index: int) -> dict[str, Any]:
    """Descriptor columns (and sweep axes) of one run from its metadata."""
    spec = meta.get("spec") or {}
    controller = str(meta.get("controller") or spec.get("formulation") or "-")
    head, _, tail = controller.partition("/")
    plant = str(meta.get("plant_kind") or _PLANT_KINDS.get(str(meta.get("plant")),
                                                           meta.get("plant", "-")))
    row: dict[str, Any] = {
        "run_id": str(meta.get("run_id") or f"run{index:04d}"),
        "experiment": str(meta.get("experiment", "")),
        "label": str(meta.get("label") or controller),
        "variant": meta.get("variant"),
        "controller": controller,
        "formulation": str(spec.get("formulation") or head),
        "scheme": str(spec.get("scheme") or tail or "-"),
        "integrator": str(spec.get("integrator") or "-"),
        "horizon": spec.get("horizon"),
        "dt": float(meta.get("dt", spec.get("dt", math.nan))),
        "backend": str(meta.get("backend") or spec.get("backend") or "-"),
        "solver": str(meta.get("solver") or spec.get("solver") or "-"),
        "robot": str(meta.get("robot", "-")),
        "plant": plant,
        "reference": str(meta.get("reference", "-")),
        "seed": meta.get("seed"),
    }
    for axis, value in (meta.get("params") or {}).items():
        if axis not in row:
            row[axis] = value
    return row


def _fix_dtypes(df: pd.DataFrame) -> pd.DataFrame:
    for col in _INT_COLUMNS:
        if col in df:
            df[col] = pd.array([None if v is None or (isinstance(v, float) and math.isnan(v))
                                else int(v) for v in df[col]], dtype="Int64")
    return df


def _sorted(df: pd.DataFrame, keys: Sequence[str]) -> pd.DataFrame:
    return df.sort_values(list(keys), kind="stable").reset_index(drop=True)


def step_table(runs: Iterable[RunItem] | RunItem) -> pd.DataFrame:
    """One row per control step of every successful run, sorted by ``(run_id, k)``.

    Args:
        runs: Records, failures (contribute no rows) or folders (see :func:`load_runs`).

    Returns:
        DataFrame with :data:`STEP_COLUMNS` (and one column per sweep axis). Positions in
        m, angles in rad, inputs in m/s and rad/s, times in s.

    """
    frames = []
    for i, item in enumerate(_expand(runs)):
        if isinstance(item, RunFailure):
            continue
        desc = _describe(item.meta, i)
        f = item.to_frame()
        for j, (col, val) in enumerate(desc.items()):
            f.insert(j, col, [val] * len(f))
        frames.append(f)
    if not frames:
        return pd.DataFrame({c: pd.Series(dtype=object) for c in STEP_COLUMNS})
    df = pd.concat(frames, ignore_index=True)
    extra = [c for c in df.columns if c not in STEP_COLUMNS]
    df = _fix_dtypes(df[list(DESCRIPTOR_COLUMNS) + extra + list(STEP_COLUMNS[len(
        DESCRIPTOR_COLUMNS):])])
    return _sorted(df, ["run_id", "k"])


def run_metrics(record: RunRecord, *, ss_last: float = 2.0, converge_e_p: float = 0.01,
                converge_e_R: float = 0.05) -> dict[str, float]:
    """The :data:`METRIC_COLUMNS` of one record.

    Args:
        record: The run.
        ss_last: Steady-state window: mean over the last ``ss_last`` s.
        converge_e_p: ``t_conv_e_p_s`` is the time after which ``e_p < converge_e_p`` (m)
            for the rest of the run (NaN if it never settles), see
            :func:`gmpc.metrics.time_to_converge`.
        converge_e_R: Same for ``e_R`` (rad).

    Returns:
        Metric name -> value. ``e_p_decay_rate`` (1/s) is the fitted exponential rate
        of :func:`analysis.decay.decay_rate` (from 5 s on, above 1e-10 m). Effort
        ``Σ u² dt`` per channel; ``tv_*`` total variation
        ``Σ |u_{k+1} - u_k|`` of the applied input; ``failures`` counts steps with a
        solver fallback (an iteration- or time-capped solve is one), ``inaccurate`` steps
        applied with status ``optimal_inaccurate`` (neither a success nor a failure);
        controller times are wall times of the controller call.

    """
    dt, e_p, e_R, u = record.dt, record.e_p, record.e_R, record.u
    base = record.summary(ss_last)  # the record's own metrics, computed in one place
    return {
        "steps": record.steps,
        "duration_s": record.steps * dt,
        **{k: base[k] for k in ("e_p_rmse", "e_p_ss", "e_p_max", "e_R_rmse", "e_R_ss",
                                "e_R_max")},
        "t_conv_e_p_s": float(mt.time_to_converge(e_p, dt, converge_e_p)),
        "t_conv_e_R_s": float(mt.time_to_converge(e_R, dt, converge_e_R)),
        "e_p_decay_rate": decay_rate(e_p, dt),
        "effort_mu": float(mt.control_effort(u[:, 0], dt)),
        "effort_omega": float(mt.control_effort(u[:, 1], dt)),
        "tv_mu": float(mt.total_variation(u[:, 0])),
        "tv_omega": float(mt.total_variation(u[:, 1])),
        "saturation_fraction": base["saturation_fraction"],
        "failures": base["failures"],
        "inaccurate": base["inaccurate"],
        **{k: base[k] for k in ("controller_time_median_s", "controller_time_p95_s",
                                "controller_time_max_s")},
        "build_time_s": base["build_time_s"],
        **{k: float(base.get(k, math.nan)) for k in (
            "clearance_min", "collision_steps", "constraint_violation_max",
            "constraint_violation_count", "slack_max", "rate_limit_active_fraction")},
    }


def run_table(runs: Iterable[RunItem] | RunItem, *, ss_last: float = 2.0,
              converge_e_p: float = 0.01, converge_e_R: float = 0.05) -> pd.DataFrame:
    """One row per run (failed runs included), sorted by ``run_id``.

    Args:
        runs: Records, failures or folders (see :func:`load_runs`).
        ss_last: Steady-state window (s).
        converge_e_p: Convergence threshold on ``e_p`` (m).
        converge_e_R: Convergence threshold on ``e_R`` (rad).

    Returns:
        DataFrame with :data:`RUN_COLUMNS` (and one column per sweep axis); see
        :func:`run_metrics` for the metrics. ``status`` is ``ok`` or ``error``.

    """
    rows = []
    for i, item in enumerate(_expand(runs)):
        row = _describe(item.meta, i)
        if isinstance(item, RunFailure):
            row.update(status="error", error=item.error)
            row.update({m: math.nan for m in METRIC_COLUMNS})
            row["steps"] = 0
        else:
            row.update(status="ok", error="")
            row.update(run_metrics(item, ss_last=ss_last, converge_e_p=converge_e_p,
                                   converge_e_R=converge_e_R))
        rows.append(row)
    if not rows:
        return pd.DataFrame({c: pd.Series(dtype=object) for c in RUN_COLUMNS})
    df = pd.DataFrame(rows)
    extra = [c for c in df.columns if c not in RUN_COLUMNS]
    df = df[list(DESCRIPTOR_COLUMNS) + extra + list(RUN_COLUMNS[len(DESCRIPTOR_COLUMNS):])]
    df["steps"] = df["steps"].astype(int)
    df["failures"] = df["failures"].astype(float)
    df["inaccurate"] = df["inaccurate"].astype(float)
    return _sorted(_fix_dtypes(df), ["run_id"])


def summarize(runs: pd.DataFrame, by: Sequence[str] = ("label",),
              metrics: Sequence[str] | None = None) -> pd.DataFrame:
    """Mean and sample std (``ddof = 1``, NaN for one run) of run metrics per group.

    Args:
        runs: A :func:`run_table`.
        by: Grouping columns (default: per label, i.e. across seeds).
        metrics: Metrics to aggregate (default all numeric :data:`METRIC_COLUMNS`).

    Returns:
        One row per group, in the order of the ``variant`` column if present, else of
        first appearance: the ``by`` columns, the descriptors constant within every group
        (formulation, scheme, solver, ...), the sweep axes constant within the group
        (``reference.mu``, ``start.pose.1``, ...), ``n_runs``, ``n_errors``, then
        ``<metric>_mean`` and ``<metric>_std``. Errored runs are counted in ``n_errors``
        and left out of the statistics; so are runs that never converged from the
        ``t_conv_*`` statistics (``<metric>_n`` counts the runs that did).

    """
    by = list(by)
    missing = [c for c in by if c not in runs.columns]
    if missing:
        raise ValidationError("by", f"unknown column(s) {missing}; valid: "
                                    f"{', '.join(map(str, runs.columns))}")
    mets = list(metrics or METRIC_COLUMNS)
    bad = [m for m in mets if m not in runs.columns]
    if bad:
        raise ValidationError("metrics", f"unknown metric(s) {bad}; valid: "
                                         f"{', '.join(METRIC_COLUMNS)}")
    df = runs.copy()
    axes = [c for c in df.columns if c not in RUN_COLUMNS and c not in by]  # sweep axes
    order_key = "variant" if "variant" in df and df["variant"].notna().all() else None
    df["_first"] = np.arange(len(df))
    groups = df.groupby(by, sort=False, dropna=False)
    rows = []
    for keys, g in groups:
        keys = keys if isinstance(keys, tuple) else (keys,)
        row: dict[str, Any] = dict(zip(by, keys, strict=True))
        ok = g[g["status"] == "ok"]
        described = ok if len(ok) else g  # failed runs may lack descriptors
        for col in DESCRIPTOR_COLUMNS:
            if col in by or col in ("run_id", "seed"):
                continue
            vals = described[col].dropna().unique() if col in g else []
            if len(vals) == 1:
                row[col] = vals[0]
        for col in axes:
            vals = g[col].dropna().unique()
            if len(vals) == 1:
                row[col] = vals[0]
        row["n_runs"] = len(g)
        row["n_errors"] = int((g["status"] != "ok").sum())
        for m in mets:
            v = ok[m].astype(float)
            row[f"{m}_mean"] = float(v.mean()) if v.notna().any() else math.nan
            row[f"{m}_std"] = float(v.std(ddof=1)) if v.notna().sum() > 1 else math.nan
            if m.startswith("t_conv"):
                row[f"{m}_n"] = int(v.notna().sum())
        row["_order"] = (g[order_key].min() if order_key else 0, g["_first"].min())
        rows.append(row)
    out = pd.DataFrame(rows).sort_values("_order", kind="stable").drop(columns="_order")
    lead = by + [c for c in (*DESCRIPTOR_COLUMNS, *axes) if c in out.columns and c not in by]
    rest = [c for c in out.columns if c not in lead]
    out = _fix_dtypes(out[lead + rest].reset_index(drop=True))
    out.attrs["by"] = by
    return out


def means(summary: pd.DataFrame, metrics: Sequence[str], by: str = "label") -> pd.DataFrame:
    """The ``<metric>_mean`` columns of a :func:`summarize` table, indexed by ``by``.

    Columns are named by the metric alone (``e_p_rmse``, not ``e_p_rmse_mean``).

    Raises:
        ValidationError: A metric that has no ``_mean`` column.

    """
    missing = [m for m in metrics if f"{m}_mean" not in summary]
    if missing:
        raise ValidationError("metrics", f"no mean in the summary for {missing}")
    out = summary.set_index(by)[[f"{m}_mean" for m in metrics]]
    out.columns = list(metrics)
    return out


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    if isinstance(v, (float, np.floating)):
        return f"{v:.{digits}g}"
    return str(v)


def markdown_table(df: pd.DataFrame, digits: int = 3) -> str:
    """A DataFrame as a GitHub Markdown table (floats to ``digits`` significant digits)."""
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for row in df.itertuples(index=False):
        cells = [_fmt(v, digits).replace("|", "\\|") for v in row]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def summary_markdown(summary: pd.DataFrame, metrics: Sequence[str] = SUMMARY_METRICS,
                     by: Sequence[str] | None = None, digits: int = 3) -> str:
    """A :func:`summarize` table as Markdown, one ``mean ± std`` cell per metric.

    Args:
        summary: Output of :func:`summarize`.
        metrics: Metrics to show (those missing from ``summary`` are skipped); headers and
            units from :data:`METRIC_INFO` (controller times in ms).
        by: Leading columns (default: the grouping columns of :func:`summarize`, then
            ``controller`` and ``solver``).
        digits: Significant digits of the mean (the std gets one fewer).

    Returns:
        Markdown text.

    """
    if by is None:
        groups = list(summary.attrs.get("by", summary.columns[:1]))
        by = groups + [c for c in ("controller", "solver") if c in summary and c not in groups]
    table: dict[str, list[str]] = {c: [_fmt(v) for v in summary[c]] for c in by}
    table["runs"] = [f"{n - e}" + (f" (+{e} failed)" if e else "")
                     for n, e in zip(summary["n_runs"], summary["n_errors"], strict=True)]
    for m in metrics:
        if f"{m}_mean" not in summary:
            continue
        header, scale = METRIC_INFO.get(m, (m, 1.0))
        cells = []
        for _, r in summary.iterrows():
            mean, std = r[f"{m}_mean"] * scale, r[f"{m}_std"] * scale
            cell = _fmt(mean, digits)
            if not math.isnan(std) and not math.isnan(mean):
                cell += f" ± {std:.{max(1, digits - 1)}g}"
            if f"{m}_n" in r and r[f"{m}_n"] < r["n_runs"] - r["n_errors"]:
                cell += f" ({int(r[f'{m}_n'])}/{int(r['n_runs'] - r['n_errors'])} converged)"
            cells.append(cell)
        table[header] = cells
    return markdown_table(pd.DataFrame(table))


def deterministic(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` without the wall-clock :data:`TIMING_COLUMNS` and their statistics.

    For identity checks across executors and repeated runs.
    """
    drop = [c for c in df.columns if any(c == t or c.startswith(t + "_") for t in TIMING_COLUMNS)]
    return df.drop(columns=drop)


def table_format() -> str:
    """File format of the run and step tables: ``"parquet"``, or ``"csv"`` without pyarrow.

    Parquet needs the ``parquet`` extra (``pip install 'gmpc[parquet]'``); without it the
    tables are CSV files with every float written exactly (17 significant digits).
    """
    try:
        require_extra("parquet", "Parquet tables")
    except MissingExtraError:
        return "csv"
    return "parquet"


def write_table(df: pd.DataFrame, stem: str | Path) -> Path:
    """Write ``df`` to ``<stem>.parquet``, or ``<stem>.csv`` without pyarrow.

    A parquet file carries :func:`gmpc.columns.parquet_metadata` (schema version, units of
    its columns, package versions) under the key ``b"gmpc"``.

    The file of the other format, left by an earlier run, is removed. Without pyarrow one
    warning per process names the ``parquet`` extra.

    Args:
        df: The table.
        stem: Path without the suffix, e.g. ``out / "runs"``.

    Returns:
        The path written.

    """
    global _warned_csv
    stem = Path(stem)
    fmt = table_format()
    path = stem.with_name(f"{stem.name}.{fmt}")
    stem.with_name(f"{stem.name}.{'csv' if fmt == 'parquet' else 'parquet'}").unlink(
        missing_ok=True)
    if fmt == "parquet":
        import pyarrow as pa  # the parquet extra, checked by table_format()
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(df, preserve_index=False)
        pq.write_table(table.replace_schema_metadata(
            {**(table.schema.metadata or {}), **parquet_metadata(list(df.columns))}), path)
    else:
        if not _warned_csv:
            _warned_csv = True
            _log.warning("pyarrow is not installed: tables are written as CSV "
                         "(pip install 'gmpc[parquet]' for Parquet)")
        df.to_csv(path, index=False, float_format="%.17g")
    return path


def read_table(stem: str | Path) -> pd.DataFrame:
    """Read a table written by :func:`write_table` (``<stem>.parquet`` or ``<stem>.csv``).

    Raises:
        ValidationError: Neither file exists.

    """
    stem = Path(stem)
    parquet, csv = (stem.with_name(f"{stem.name}.{ext}") for ext in ("parquet", "csv"))
    if parquet.is_file():
        require_extra("parquet", f"reading {parquet}")
        return pd.read_parquet(parquet)
    if csv.is_file():
        return pd.read_csv(csv, **EXACT_FLOATS)
    raise ValidationError("table", f"neither {parquet} nor {csv} exists")
