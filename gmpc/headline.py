"""Headline numbers of the README and the docs, rendered from the benchmark and demo outputs.

``gmpc bench`` writes ``benchmarks/results.json`` and ``gmpc demo --record
benchmarks/demo.json`` the demo's summary tables and claims; this module turns them into
the Markdown blocks shown between ``<!-- headline:NAME -->`` and
``<!-- /headline:NAME -->``, so the prose cannot quote a number the benchmark did not
print. A block may stand in the README or in a Markdown page of the docs
(``docs/**/*.md``, e.g. the full benchmark table on ``docs/benchmarks.md``), and in more
than one of them; every block must stand somewhere. ``gmpc headline`` rewrites the blocks
of every such file after a new benchmark run; ``gmpc headline --check`` (and a test)
fails when one is stale.

Blocks: ``bench-table`` (the curated per-step table), ``bench-scaling`` (GMPC's growth
from N = 10 to 50 per QP solver), ``bench-summary`` (speed-up over the
official rebuild pattern, closed-loop and batch throughput), ``fig9`` (the paper's Fig. 9
ratio on this stack) from the benchmark; ``demo-fig5`` and ``demo-fig6`` (the tables and
claims ``make demo`` prints) from the demo record.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from analysis.tables import summary_markdown
from gmpc.errors import ValidationError

__all__ = ["BLOCKS", "DEMO_METRICS", "demo_record", "render", "update", "targets",
           "main_headline", "register"]

#: Rows of the README's benchmark table: (formulation, backend, solver, transcription,
#: extra key filter, label). A row absent from the results is left out.
_ROWS: tuple[tuple[str, str, str, str, Mapping[str, Any], str], ...] = (
    ("gmpc", "casadi", "daqp", "condensed", {}, "casadi / daqp (condensed, fused)"),
    ("gmpc", "casadi", "piqp", "multiple", {}, "casadi / piqp (multiple shooting)"),
    ("gmpc", "casadi", "proxqp", "condensed", {}, "casadi / proxqp (condensed)"),
    ("gmpc", "casadi", "qpoases", "condensed", {}, "casadi / qpoases (condensed)"),
    ("gmpc", "casadi", "osqp", "condensed", {}, "casadi / osqp (condensed)"),
    ("gmpc", "casadi", "hpipm", "multiple", {}, "casadi / hpipm (multiple shooting)"),
    ("gmpc", "casadi", "highs", "condensed", {}, "casadi / highs (condensed)"),
    ("gmpc", "casadi", "sqp_rti", "multiple", {}, "casadi / sqp_rti (QP via the NLP path)"),
    ("gmpc", "casadi", "rti", "condensed", {"compiled": True}, "casadi / rti, C"),
    ("gmpc", "casadi", "rti", "condensed", {"compiled": False}, "casadi / rti, interpreted"),
    ("gmpc", "cvxpy", "clarabel", "-", {}, "cvxpy / clarabel"),
    ("gmpc", "cvxpy", "scs", "-", {}, "cvxpy / scs"),
    ("gmpc", "cvxpy", "osqp", "-", {}, "cvxpy / osqp"),
    ("nmpc_lie", "casadi", "rti", "condensed", {"compiled": True},
     "casadi / **rti**, C (fused Gauss–Newton RTI)"),
    ("nmpc_lie", "casadi", "rti", "condensed", {"compiled": False}, "casadi / rti, interpreted"),
    ("nmpc_lie", "casadi", "sqp_rti", "multiple", {}, "casadi / sqp_rti"),
    ("nmpc_lie", "casadi", "sqpmethod", "multiple", {}, "casadi / sqpmethod"),
    ("nmpc_lie", "casadi", "fatrop", "multiple", {}, "casadi / fatrop"),
    ("nmpc_lie", "casadi", "ipopt", "multiple", {}, "casadi / ipopt"),
    ("nmpc_euler", "casadi", "rti", "condensed", {"compiled": True}, "casadi / **rti**, C"),
    ("nmpc_euler", "casadi", "rti", "condensed", {"compiled": False},
     "casadi / rti, interpreted"),
    ("nmpc_euler", "casadi", "sqp_rti", "multiple", {}, "casadi / sqp_rti"),
    ("nmpc_euler", "casadi", "ipopt", "multiple", {}, "casadi / ipopt"),
)

_BEGIN = "<!-- headline:{} -->"
_END = "<!-- /headline:{} -->"


def _ms(v: float | None, digits: int = 3) -> str:
    if v is None or not math.isfinite(v):
        return "—"
    v *= 1e3
    return f"{v:.{digits}f}" if v < 10 else f"{v:.2f}" if v < 100 else f"{v:.0f}"


def _find(results: list[dict[str, Any]], formulation: str, backend: str, solver: str,
          transcription: str | None, horizon: int, mode: str = "built_once",
          **extra: Any) -> dict[str, Any] | None:
    for r in results:
        if (r["formulation"], r["backend"], r["solver"], r["mode"], r["horizon"]) != (
                formulation, backend, solver, mode, horizon):
            continue
        if r.get("variant"):  # a variant setup (e.g. the clipped Riccati step): its own row
            continue
        if transcription is not None and r.get("transcription") != transcription:
            continue
        if any(bool(r.get(k, False)) != v for k, v in extra.items()):
            continue
        return r
    return None


def _machine(data: Mapping[str, Any]) -> str:
    m = data.get("machine", {})
    pk = m.get("packages", {})
    return (f"Machine: {m.get('cpu', '?')}, {m.get('cores', '?')} cores, Python "
            f"{m.get('python', '?')}, casadi {pk.get('casadi', '?')}, cvxpy "
            f"{pk.get('cvxpy', '?')}.")


def _bench_table(data: Mapping[str, Any]) -> str:
    res = data["results"]
    lines = [_machine(data), "",
             "| controller (N = 10) | backend / solver | median [ms] | p95 [ms] | "
             "solver [ms] | build [ms] | N = 50 median [ms] |",
             "|---|---|---|---|---|---|---|"]
    groups: dict[str, list[tuple[float, str]]] = {}
    for form, backend, solver, tr, extra, label in _ROWS:
        r = _find(res, form, backend, solver, tr, 10, **extra)
        if r is None:
            continue
        # the RTI picks its QP by horizon (condensed DAQP at N = 10, Riccati at N = 50)
        r50 = _find(res, form, backend, solver, None if solver == "rti" else tr, 50, **extra)
        scheme = r.get("scheme", "")
        row = (f"| {form}/{scheme} | {label} | {_ms(r['median_s'])} | {_ms(r['p95_s'])} | "
               f"{_ms(r.get('solver_median_s'))} | {1e3 * r.get('build_s', math.nan):.0f} | "
               f"{_ms(r50['median_s']) if r50 else '—'} |")
        groups.setdefault(form, []).append((r["median_s"], row))
    for rows in groups.values():
        lines += [row for _, row in sorted(rows, key=lambda x: x[0])]
    for form, solver, what in (("gmpc", "qpoases", "GMPC"), ("nmpc_euler", "ipopt",
                                                              "Euler NMPC")):
        r = _find(res, form, "casadi", solver, None, 10, mode="official")
        if r is not None:
            lines.append(f"| {what} **official mode** (Opti rebuilt every step) | casadi / "
                         f"{solver} | {_ms(r['median_s'])} | {_ms(r['p95_s'])} | — | — | — |")
    return "\n".join(lines)


def _ratio(a: dict[str, Any] | None, b: dict[str, Any] | None) -> float:
    return b["median_s"] / a["median_s"] if a and b else math.nan


def _bench_summary(data: Mapping[str, Any]) -> str:
    res, extra = data["results"], data.get("extra", {})
    fused = _find(res, "gmpc", "casadi", "daqp", "condensed", 10)
    official = _find(res, "gmpc", "casadi", "qpoases", None, 10, mode="official")
    out = []
    if fused and official:
        out.append(f"- GMPC built once (fused DAQP) vs the official rebuild-per-step pattern: "
                   f"**{_ratio(fused, official):.0f}x** faster per step "
                   f"({_ms(fused['median_s'])} vs {_ms(official['median_s'])} ms).")
    if "closed_loop_1000_steps_s" in extra:
        mj = [f"{name} {extra[key]:.2f} s" for key, name in (
            ("mujoco_turtlebot3_1000_steps_s", "Turtlebot 3"),
            ("mujoco_scout_mini_1000_steps_s", "Scout mini")) if key in extra]
        out.append(f"- GMPC closed loop of 1000 steps (20 s) on the kinematic plant: "
                   f"{extra['closed_loop_1000_steps_s']:.3f} s wall"
                   + (f"; on MuJoCo {', '.join(mj)} (physics included)." if mj else "."))
    mc = extra.get("batch_monte_carlo")
    if mc:
        out.append(f"- Batch Monte Carlo ({mc['runs']} Fig. 6 circle runs of 20 s): "
                   f"{mc['batch_runs_per_s']:.1f} runs/s batched (`gmpc.batch`) vs "
                   f"{mc['sequential_runs_per_s']:.1f} runs/s one by one "
                   f"({mc['speedup']:.1f}x).")
    for key in ("batch_monte_carlo_gmpc_rti", "batch_monte_carlo_rti"):
        rti = extra.get(key)
        if rti:
            out.append(f"- The same batch with `{rti['formulation']}` through the fused RTI "
                       f"compiled to C: {rti['batch_runs_per_s']:.1f} runs/s batched vs "
                       f"{rti['sequential_runs_per_s']:.1f} one by one.")
    if mc:
        n = len(mc.get("batch_runs_per_s_all", [0]))
        out.append("- Batches run on both cores (the problem compiled once, then forked); "
                   "trajectories equal to the one-by-one runs"
                   + (f"; each rate is the best of {n} timed batches (one batch's rate "
                      "varies up to 3x with the host's load here)." if n > 1 else "."))
    return "\n".join(out)


def _scaling(data: Mapping[str, Any]) -> str:
    """GMPC's median growth from N = 10 to N = 50 per QP solver (linear growth is 5x)."""
    res = data["results"]
    parts = []
    for form, backend, solver, tr, extra, label in _ROWS:
        if form != "gmpc":
            continue
        a = _find(res, form, backend, solver, tr, 10, **extra)
        b = _find(res, form, backend, solver, None if solver == "rti" else tr, 50, **extra)
        if a and b:
            parts.append((b["median_s"] / a["median_s"], f"{label} {_ratio(a, b):.1f}x"))
    return "; ".join(p for _, p in sorted(parts)) + "."


def _fig9(data: Mapping[str, Any]) -> str:
    res = data["results"]
    nmpc = _find(res, "nmpc_euler", "casadi", "ipopt", "multiple", 10)
    q = _find(res, "gmpc", "casadi", "qpoases", "condensed", 10)
    d = _find(res, "gmpc", "casadi", "daqp", "condensed", 10)
    og = _find(res, "gmpc", "casadi", "qpoases", None, 10, mode="official")
    on = _find(res, "nmpc_euler", "casadi", "ipopt", None, 10, mode="official")
    return (
        "the paper, rebuilding both problems every step, reports GMPC 1.5x faster than the "
        "Euler NMPC with IPOPT. In the benchmark on this stack (N = 10, medians), built "
        f"once, GMPC is {_ratio(q, nmpc):.0f}x (qpOASES, the official preset) to "
        f"{_ratio(d, nmpc):.0f}x (fused DAQP, the default) faster per step than the Euler "
        "NMPC with IPOPT; our `official` mode, rebuilding an Opti problem every step as the "
        f"official code does, gives {_ms(og['median_s'] if og else None)} vs "
        f"{_ms(on['median_s'] if on else None)} ms, a ratio of {_ratio(og, on):.1f}.")


def _shares(data: Mapping[str, Any]) -> str:
    """Where one compiled RTI step's time goes (``gmpc bench``'s ``step_shares``)."""
    rows = data.get("extra", {}).get("step_shares")
    if not rows:
        return "(not measured in this benchmark run)"
    out = ["| fused RTI step, C (N = 10) | whole controller call [us] | compiled call [us] | "
           "copies in, checks [us] | controller Python [us] |", "|---|---|---|---|---|"]
    out += [f"| {r['formulation']} | {r['call_us']:.1f} | {r['compiled_call_us']:.1f} "
            f"({100 * r['compiled_call_us'] / r['call_us']:.0f} %) | {r['copies_us']:.1f} | "
            f"{r['python_us']:.1f} |" for r in rows]
    return "\n".join(out)


#: Block name -> renderer of ``results.json``'s content.
BLOCKS: dict[str, Callable[[Mapping[str, Any]], str]] = {
    "bench-table": _bench_table, "bench-summary": _bench_summary, "fig9": _fig9,
    "bench-scaling": _scaling, "bench-shares": _shares,
}

#: Demo experiment -> metrics of its README table.
DEMO_METRICS: dict[str, tuple[str, ...]] = {
    "fig5": ("e_p_ss", "e_R_ss", "e_p_decay_rate", "controller_time_median_s"),
    "fig6": ("e_p_rmse", "e_R_rmse", "t_conv_e_p_s", "controller_time_median_s"),
}


def demo_record(results: Any) -> dict[str, Any]:
    """What ``gmpc demo --record`` stores of the demo's :class:`ExperimentResult` list.

    Per experiment: the summary table (records of :func:`analysis.tables.summarize`), the
    checked claims (text, values, ``holds``) and the number of seeds.
    """
    return {res.experiment.name: {
        "seeds": len(res.experiment.seeds),
        "summary": json.loads(res.summary.to_json(orient="records")),
        "claims": [{k: c[k] for k in ("text", "lhs_value", "op", "rhs_value", "holds")}
                   for c in res.claims]} for res in results}


def _demo_block(name: str, entry: Mapping[str, Any]) -> str:
    summary = pd.DataFrame(entry["summary"])
    for col in summary.columns:  # JSON null -> NaN in the statistics
        if col.endswith(("_mean", "_std", "_n")):
            summary[col] = summary[col].astype(float)
        elif col in ("n_runs", "n_errors"):
            summary[col] = summary[col].astype(int)
    table = summary_markdown(summary, DEMO_METRICS[name], by=["label"]).rstrip()
    claims = [f"- claim {'holds' if c['holds'] else 'FAILS'}: {c['text']} "
              f"({c['lhs_value']:.4g} {c['op']} {c['rhs_value']:.4g})" for c in entry["claims"]]
    return "\n".join([table, "", *claims])


def render(results: Mapping[str, Any] | str | Path,
           demo: Mapping[str, Any] | str | Path | None = None) -> dict[str, str]:
    """Every block, rendered from ``results`` and ``demo`` (parsed JSON or their paths)."""
    data = results if isinstance(results, Mapping) else json.loads(Path(results).read_text())
    out = {name: fn(data) for name, fn in BLOCKS.items()}
    if demo is not None:
        d = demo if isinstance(demo, Mapping) else json.loads(Path(demo).read_text())
        out.update({f"demo-{name}": _demo_block(name, d[name]) for name in DEMO_METRICS
                    if name in d})
    return out


def _pattern(name: str) -> re.Pattern[str]:
    return re.compile(re.escape(_BEGIN.format(name)) + r"\n.*?" + re.escape(_END.format(name)),
                      re.S)


def update(text: str, blocks: Mapping[str, str], *, missing_ok: bool = False) -> str:
    """``text`` with each ``<!-- headline:NAME -->`` block replaced by ``blocks[NAME]``.

    Args:
        text: A README or docs page.
        blocks: Block name -> rendered Markdown (:func:`render`).
        missing_ok: Leave out blocks whose markers are not in ``text`` (a file holds only
            some of them) instead of raising.

    Raises:
        ValidationError: A block's markers are missing (unless ``missing_ok``).

    """
    for name, body in blocks.items():
        pat = _pattern(name)
        if not pat.search(text):
            if missing_ok:
                continue
            raise ValidationError("headline", f"no {_BEGIN.format(name)} ... "
                                              f"{_END.format(name)} block in the README")
        block = f"{_BEGIN.format(name)}\n{body}\n{_END.format(name)}"
        text = pat.sub(block.replace("\\", "\\\\"), text)  # a literal replacement
    return text


def targets(readme: str | Path) -> list[Path]:
    """The files whose blocks ``gmpc headline`` renders.

    The README, then the Markdown pages of the ``docs`` folder beside it that hold a
    block (built output left out).
    """
    readme = Path(readme)
    docs = readme.parent / "docs"
    pages = sorted(p for p in docs.rglob("*.md") if "_build" not in p.relative_to(docs).parts
                   and "<!-- headline:" in p.read_text(encoding="utf-8")) if docs.is_dir() else []
    return [readme, *pages]


def main_headline(readme: str | Path = "README.md",
                  results: str | Path = "benchmarks/results.json",
                  demo: str | Path | None = "benchmarks/demo.json", check: bool = False) -> int:
    """Rewrite (or with ``check``, verify) the headline blocks of the README and the docs.

    The files are :func:`targets` ``(readme)``; exit status 0, or 1 when ``check`` finds a
    stale block.

    Raises:
        ValidationError: An input file is missing, or a block stands in none of the files.

    """
    readme, results = Path(readme), Path(results)
    demo = Path(demo) if demo is not None else None
    for p, field in ((readme, "readme"), (results, "results"), (demo, "demo")):
        if p is not None and not p.is_file():
            raise ValidationError(field, f"{p} does not exist")
    blocks = render(results, demo)
    files = targets(readme)
    old = {p: p.read_text(encoding="utf-8") for p in files}
    placed = {name for name in blocks if any(_pattern(name).search(t) for t in old.values())}
    if placed != set(blocks):  # before anything is written
        missing = ", ".join(sorted(set(blocks) - placed))
        raise ValidationError("headline", f"no block for {missing} in {readme} or the "
                                          "Markdown pages of docs/")
    new = {p: update(t, blocks, missing_ok=True) for p, t in old.items()}
    stale = [p for p in files if new[p] != old[p]]
    if check:
        if stale:
            print(f"{', '.join(map(str, stale))}: headline numbers differ from {results}; "
                  "run `gmpc headline`")
            return 1
        print(f"{', '.join(map(str, files))}: headline numbers match {results}")
        return 0
    for p in stale:
        p.write_text(new[p], encoding="utf-8")
    print(f"{len(blocks)} headline blocks rendered from {results}"
          + (f" and {demo}" if demo else "") + f" into {', '.join(map(str, files))}")
    return 0


def register(subparsers: Any) -> None:
    """Add ``gmpc headline`` to the CLI."""
    p = subparsers.add_parser("headline", help="render the headline numbers of the README and "
                              "the docs from benchmarks/results.json (--check: verify only)")
    p.add_argument("--readme", default="README.md",
                   help="README to update, with the docs/*.md pages beside it that hold "
                        "blocks (default: %(default)s)")
    p.add_argument("--results", default="benchmarks/results.json",
                   help="gmpc bench output (default: %(default)s)")
    p.add_argument("--demo", default="benchmarks/demo.json",
                   help="gmpc demo --record output (default: %(default)s)")
    p.add_argument("--check", action="store_true", help="only check; status 1 if stale")
    p.set_defaults(func=lambda a: main_headline(a.readme, a.results, a.demo, a.check))
