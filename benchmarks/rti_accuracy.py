"""Closed-loop accuracy of the fused RTI against the converged NLP (issue 14's accuracy target).

``python benchmarks/rti_accuracy.py`` (about 5 minutes on 2 cores) runs, for the Lie-group
and the Euler NMPC, the default ``rti`` solver and IPOPT (the converged NLP) on the same
kinematic closed loops and writes ``benchmarks/rti_accuracy.json`` and ``.md``:

* Fig. 5: the circle μ = 0.15 m/s, ω = 0.15 rad/s for 33 s from (-0.06, -0.06, 0);
* Fig. 6: the circle μ = 0.15, ω = 0.2 for 20 s from the 50 starts of
  ``experiments/fig6.toml`` (the experiment's seeds); the experiment reports the mean
  over the starts, so the mean e_p RMSE is compared, and the largest gap of a single
  start is reported beside it;
* the butterfly (20 s) from the identity.

The target is ``|e_p RMSE(rti) - e_p RMSE(ipopt)| <= 1e-4 m``. The RTI runs of Fig. 6 go
through :func:`gmpc.batch.batch_closed_loop` (trajectories equal to one-by-one runs, tested).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from analysis.schema import load_experiment
from gmpc import MPC, KinematicPlant, Spec, closed_loop
from gmpc.batch import batch_closed_loop
from gmpc.references import butterfly, circle

HERE = Path(__file__).resolve().parent
TARGET_M = 1e-4


def _rmse(spec: Spec, ref: Any, start: Any, steps: int | None = None) -> float:
    kw: dict[str, Any] = {} if start is None else {"start": start}
    if steps is not None:
        kw["steps"] = steps
    rec = closed_loop(MPC(spec, ref), KinematicPlant("turtlebot3"), ref, **kw)
    s = rec.summary()
    if s["failures"]:
        raise RuntimeError(f"{spec.formulation}/{spec.solver}: {s['failures']} failed steps")
    return float(s["e_p_rmse"])


def measure(form: str, progress: bool = True) -> list[dict[str, Any]]:
    """Rows ``{formulation, case, ipopt, rti, gap, max_gap}`` (metres) of one formulation."""
    nlp, rti = Spec(formulation=form, solver="ipopt"), Spec(formulation=form, solver="rti")
    rows = []
    for case, ref, start, steps in (("Fig. 5", circle(0.15, 0.15, 0.02, 1650),
                                     (-0.06, -0.06, 0.0), None),
                                    ("butterfly", butterfly(0.2, 0.02, 1060), None, 1000)):
        a, b = _rmse(nlp, ref, start, steps), _rmse(rti, ref, start, steps)
        rows.append({"formulation": form, "case": case, "ipopt": a, "rti": b, "gap": b - a,
                     "max_gap": abs(b - a), "runs": 1})
        if progress:
            print(f"  {form} {case}: gap {b - a:+.2e} m", file=sys.stderr)
    exp = load_experiment("fig6")
    ref = circle(0.15, 0.2, 0.02, 1000)
    starts = np.array([s for _, s in exp._starts(ref.dt)])
    ctrl = MPC(nlp, ref)
    full = []
    for s in starts:
        rec = closed_loop(ctrl, KinematicPlant("turtlebot3"), ref, start=s)
        full.append(rec.summary()["e_p_rmse"])
    res = batch_closed_loop(rti, ref, starts)
    fast = res.summary()["e_p_rmse"]
    if res.failed.any():
        raise RuntimeError(f"{form} rti: {int(res.failed.sum())} failed steps on Fig. 6")
    gaps = fast - np.array(full)
    rows.append({"formulation": form, "case": "Fig. 6 (mean of 50 starts)",
                 "ipopt": float(np.mean(full)), "rti": float(np.mean(fast)),
                 "gap": float(np.mean(fast) - np.mean(full)),
                 "max_gap": float(np.abs(gaps).max()), "runs": len(starts),
                 "runs_over_target": int((np.abs(gaps) > TARGET_M).sum())})
    if progress:
        print(f"  {form} Fig. 6: mean gap {rows[-1]['gap']:+.2e} m", file=sys.stderr)
    return rows


def to_markdown(rows: list[dict[str, Any]]) -> str:
    """The table of :func:`measure`'s rows."""
    out = ["| formulation | case | IPOPT e_p RMSE [m] | rti − IPOPT [m] | largest single-run "
           "gap [m] | within 1e-4 m |", "|---|---|---|---|---|---|"]
    for r in rows:
        extra = (f" ({r['runs_over_target']} of {r['runs']} runs over)"
                 if r.get("runs_over_target") else "")
        out.append(f"| {r['formulation']} | {r['case']} | {r['ipopt']:.5f} | {r['gap']:+.1e} | "
                   f"{r['max_gap']:.1e}{extra} | {'yes' if abs(r['gap']) <= TARGET_M else 'no'} |")
    return "\n".join(out) + "\n"


def main() -> int:
    rows = [r for form in ("nmpc_lie", "nmpc_euler") for r in measure(form)]
    (HERE / "rti_accuracy.json").write_text(json.dumps(rows, indent=1) + "\n")
    md = to_markdown(rows)
    (HERE / "rti_accuracy.md").write_text(md)
    print(md)
    return 0 if all(abs(r["gap"]) <= TARGET_M for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
