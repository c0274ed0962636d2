"""The README demo (``make demo``): the paper's Fig. 5 and a reduced Fig. 6, kinematic plant.

1. ``experiments/fig5.toml`` — the linearization comparison: GMPC with the improved
   linearization (paper eq. 17/18) against the naive one (eq. 16) and the official code's
   naive variant, on the circle μ = 0.15 m/s, ω = 0.15 rad/s for 33 s from
   (-0.06, -0.06, 0), official weights, Turtlebot 3 limits.
2. ``experiments/fig6.toml`` in quick mode — the Monte Carlo circle (μ = 0.15 m/s,
   ω = 0.2 rad/s, 20 s) from 5 random starts (x, y ~ U[-0.2, 0] m, θ ~ U[-π/6, 0]) for
   GMPC, the Euler NMPC (official preset) and the official feedback law (FBC).

Both run on the exact kinematic plant, in this process. For each it prints the summary
table (mean ± std over seeds), the paper's claims checked on the numbers, and where the
tables, figures and report are (``out/demo/fig5``, ``out/demo/fig6``). The full Monte Carlo
(50 seeds) is ``gmpc experiment fig6 --out out/fig6``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

from analysis.runner import ExperimentResult, run_experiment
from analysis.tables import table_format
from gmpc.fsio import dumps, write_file
from gmpc.headline import demo_record

__all__ = ["main", "run", "DEMO_EXPERIMENTS"]

#: (experiment name, quick mode) run by the demo, in order.
DEMO_EXPERIMENTS = (("fig5", False), ("fig6", True))


def run(out: str | Path = "out/demo", progress: bool = True,
        announce: Callable[[int, str, bool], None] | None = None,
        done: Callable[[ExperimentResult], None] | None = None) -> list[ExperimentResult]:
    """Run the demo experiments from scratch into ``out/<name>``.

    Args:
        out: Output folder.
        progress: Show a progress bar over runs.
        announce: Called as ``announce(i, name, quick)`` before experiment ``i`` (from 1).
        done: Called with each result as soon as it is finished.

    Returns:
        One :class:`~analysis.experiment.ExperimentResult` per experiment.

    """
    results = []
    for i, (name, quick) in enumerate(DEMO_EXPERIMENTS, 1):
        if announce is not None:
            announce(i, name, quick)
        res = run_experiment(name, Path(out) / name, quick=quick, resume=False,
                             progress=progress, executor="local")
        if done is not None:
            done(res)
        results.append(res)
    return results


def _announce(i: int, name: str, quick: bool) -> None:
    print(f"\n[demo {i}/{len(DEMO_EXPERIMENTS)}] running {name}"
          f"{' (quick)' if quick else ''} ...", flush=True)


def _print(res: ExperimentResult) -> None:
    exp = res.experiment
    print(f"\n== {exp.paper}: {exp.title} ==")
    print(f"{len(res.runs)} runs ({len(exp.seeds)} seed{'s' if len(exp.seeds) > 1 else ''}"
          f" x {len(exp.labels)} controllers), {res.failed} failed, "
          f"{res.wall_time_s:.1f} s; reference {exp.reference['kind']}, robot {exp.robot}, "
          "kinematic plant")
    print(res.summary_md, end="")
    for c in res.claims:
        print(f"  [{'holds' if c['holds'] else 'FAILS'}] {c['text']}: "
              f"{c['lhs_value']:.3g} {c['op']} {c['rhs_value']:.3g}")
    print(f"  figures: {res.out / 'figures'}/ ({', '.join(f'{k}.png' for k in res.figures)})")
    print(f"  report:  {res.report}")
    ext = table_format()
    print(f"  tables:  {res.out / f'runs.{ext}'} (per run), {res.out / f'steps.{ext}'} "
          f"(per step), {res.out / 'summary.csv'}")


def main(out: str | Path = "out/demo", record: str | Path | None = None) -> None:
    """Run the demo and print the summaries, the claims and where the outputs are.

    Args:
        out: Output folder.
        record: Also write the summary tables and claims to this JSON file (the README's
            demo tables are rendered from ``benchmarks/demo.json`` by ``gmpc headline``).

    """
    t0 = time.perf_counter()
    print("GMPC demo: the paper's Fig. 5 (linearization comparison) and a reduced Fig. 6 "
          "(Monte Carlo circle, 5 seeds) on the kinematic plant", flush=True)
    results = run(out, progress=sys.stderr.isatty(), announce=_announce, done=_print)
    if record is not None:
        write_file(record, dumps(demo_record(results)))
        print(f"\nsummaries recorded in {record} (render the README with `gmpc headline`)")
    print(f"\ndone in {time.perf_counter() - t0:.0f} s; full experiments: "
          "gmpc experiment fig6 --out out/fig6 (50 seeds), gmpc experiment --list")


if __name__ == "__main__":
    main()
