"""The Markdown report of an experiment: settings, summary, claims, failures, figures."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from analysis.reference_sources import plain
from analysis.tables import markdown_table, table_format

if TYPE_CHECKING:
    from analysis.schema import Experiment

__all__ = ["report_markdown", "write_report"]

_FIGURE_TITLES = {
    "paths": "XY paths and the reference",
    "errors": "Tracking errors e_p(t), e_R(t) (a log axis stops at 1e-8)",
    "inputs": "Inputs μ(t), ω(t) against the reference, over the run and its first second, "
              "with the controllers' limits (and rates against declared rate limits)",
    "controller_time": "Controller time per step (median under each box)",
    "ablation": "Ablation (mean ± std per factor level, log axis)",
    "obstacles": "Paths and obstacles, with a close-up of each obstacle",
    "clearance": "Clearance to the nearest obstacle (below 0 = collision)",
}


def _describe_start(start: Mapping[str, Any]) -> str:
    rel = " (relative to the reference start)" if start.get("relative") else ""
    if not start or list(start) == ["relative"]:
        return "on the reference"
    if "pose" in start:
        return f"pose {start['pose']}{rel}"
    if "poses" in start:
        shown = "; ".join(str(q) for q in start["poses"][:5])
        more = ", ..." if len(start["poses"]) > 5 else ""
        return f"{len(start['poses'])} poses ({shown}{more}){rel}"
    if "grid" in start:
        axes = ", ".join(f"{c} in {v}" for c, v in start["grid"].items())
        n = 1
        for v in start["grid"].values():
            n *= len(v)
        return f"a grid of {n} poses: {axes}{rel}"
    parts = []
    for c in ("x", "y", "theta"):
        v = start.get(c)
        if isinstance(v, Mapping):
            kind, (a, b) = next(iter(v.items()))
            parts.append(f"{c} ~ {'U' if kind == 'uniform' else 'N'}[{a:.4g}, {b:.4g}]")
        elif v is not None:
            parts.append(f"{c} = {v:.4g}")
    return ", ".join(parts) + rel


def _describe_reference(ref: Mapping[str, Any]) -> str:
    """The reference table in words (a content hash shortened to 12 digits)."""
    parts = []
    for k, v in ref.items():
        if k == "sha256":
            v = f"{v[:12]}…"
        parts.append(f"{k} = {v}")
    return ", ".join(parts)


def report_markdown(out: str | Path, exp: Experiment, runs: pd.DataFrame, summary_md: str,
                    claims: Sequence[Mapping[str, Any]],
                    figures: Mapping[str, Sequence[Path]], info: Mapping[str, Any]) -> str:
    """The report text; figure links are relative to ``out``.

    Args:
        out: Folder the report is written to.
        exp: The experiment as run.
        runs: Its run table.
        summary_md: Its Markdown summary table.
        claims: Output of :func:`analysis.experiment.evaluate_claims`.
        figures: Figure kind -> files (PNG first).
        info: ``plant``, ``executor``, ``quick``, ``executed``, ``reused``,
            ``wall_time_s``.

    """
    out = Path(out)
    ref_txt = _describe_reference(plain(exp.reference))
    axes = exp.axes
    n_err = int((runs["status"] != "ok").sum())
    lines = [f"# {exp.title}", ""]
    if exp.paper:
        lines += [f"Reproduces the paper's {exp.paper}.", ""]
    if exp.description:
        lines += [exp.description.strip(), ""]
    lines += [
        "## Settings", "",
        f"- experiment: `{exp.name}`{' (quick mode)' if info.get('quick') else ''}",
        f"- robot: {exp.robot}; plant: {info.get('plant')}",
        f"- reference: {ref_txt}",
        f"- start: {_describe_start(exp.start)}",
        *([f"- swept: {', '.join(f'`{a}`' for a in axes)} (one column each in the "
           "tables)"] if axes else []),
        f"- seeds: {len(exp.seeds)} ({', '.join(map(str, exp.seeds[:10]))}"
        f"{', ...' if len(exp.seeds) > 10 else ''})",
        f"- controllers: {', '.join(exp.labels)}",
        f"- runs: {len(runs)} ({info.get('executed', 0)} executed now, "
        f"{info.get('reused', 0)} reused), {n_err} failed; executor: "
        f"{info.get('executor')}; wall time {info.get('wall_time_s', 0.0):.1f} s",
        "",
        "## Summary", "",
        "Mean ± sample standard deviation over the runs of each group (seeds); ss = mean "
        f"over the last {exp.report.ss_last:g} s; t conv = time after which e_p stays below "
        f"{exp.report.converge_e_p:g} m; TV = total variation of the applied input; "
        "controller times are wall times of the whole controller call.", "",
        summary_md,
    ]
    if claims:
        lines += ["## Claims", ""]
        for c in claims:
            mark = "holds" if c["holds"] else "does NOT hold"
            lines.append(f"- **{mark}**: {c['text']} — {c['metric']}: {c['lhs']} = "
                         f"{c['lhs_value']:.4g} {c['op']} {c['rhs']} = {c['rhs_value']:.4g}")
        lines.append("")
    if n_err:
        failed = runs.loc[runs["status"] != "ok", ["run_id", "error"]]
        lines += ["## Failed runs", "", "Each has `runs/<run_id>/error.json` with the "
                  "traceback.", "", markdown_table(failed)]
    if figures:
        lines += ["## Figures", ""]
        for kind, files in figures.items():
            png = os.path.relpath(files[0], out)
            svg = os.path.relpath(files[1], out) if len(files) > 1 else png
            lines += [f"### {_FIGURE_TITLES.get(kind, kind)}", "",
                      f"![{kind}]({png})", "", f"([SVG]({svg}))", ""]
    ext = table_format()
    lines += [
        "## Files", "",
        f"- `runs.{ext}`: one row per run (descriptors, metrics, status, error)",
        f"- `steps.{ext}`: one row per control step of every run",
        "- `summary.csv`, `summary.md`: the summary above (csv: every metric's mean and std)",
        "- `runs/<run_id>/`: `steps.csv`, `summary.json`, `meta.json`, `task.json` "
        "(`error.json` for a failed run); rerunning the experiment reuses finished runs",
        "",
    ]
    return "\n".join(lines)


def write_report(out: str | Path, exp: Experiment, runs: pd.DataFrame, summary_md: str,
                 claims: Sequence[Mapping[str, Any]], figures: Mapping[str, Sequence[Path]],
                 info: Mapping[str, Any]) -> Path:
    """Write ``out/report.md`` (see :func:`report_markdown`); returns its path."""
    path = Path(out) / "report.md"
    path.write_text(report_markdown(out, exp, runs, summary_md, claims, figures, info))
    return path
