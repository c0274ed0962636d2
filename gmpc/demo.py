"""The README demo: GMPC (improved, naive) vs NMPCs vs feedback on the paper's Fig. 5 circle.

Circle μ = 0.15 m/s, ω = 0.15 rad/s for 33 s at 50 Hz, Turtlebot 3 limits, start
(-0.06, -0.06, 0), exact kinematic plant. Prints the comparison table and writes each run
(``steps.csv``, ``summary.json``) and ``comparison.csv`` under ``out/demo/``.
"""

from __future__ import annotations

import time
from pathlib import Path

import pandas as pd

from gmpc.controllers import make_controller
from gmpc.loop import closed_loop
from gmpc.plants import KinematicPlant
from gmpc.references import circle
from gmpc.spec import Spec

__all__ = ["main", "CONTROLLERS"]

#: (label, controller name, spec) of the demo comparison.
CONTROLLERS = [
    ("gmpc/improved", "gmpc", Spec(scheme="improved")),
    ("gmpc/naive", "gmpc", Spec(scheme="naive")),
    ("gmpc/naive-code", "gmpc", Spec(scheme="naive-code")),
    ("nmpc_lie", "nmpc_lie", Spec(formulation="nmpc_lie")),
    ("nmpc_euler", "nmpc_euler", Spec.preset("official", formulation="nmpc_euler")),
    ("fbc", "fbc", None),
    ("dfl", "dfl", None),
]


def run(out: Path = Path("out/demo"), seconds: float = 33.0) -> pd.DataFrame:
    """Run the comparison; returns one row per controller."""
    ref = circle(0.15, 0.15, 0.02, int(round(seconds / 0.02)))
    rows = []
    for label, name, spec in CONTROLLERS:
        t0 = time.perf_counter()
        ctrl = make_controller(name, ref, spec)
        rec = closed_loop(ctrl, KinematicPlant("turtlebot3"), ref, start=(-0.06, -0.06, 0.0))
        rec.save(out / label.replace("/", "_"))
        s = rec.summary()
        rows.append({
            "controller": label,
            "solver": getattr(ctrl, "spec", None) and f"{ctrl.spec.backend}/{ctrl.spec.solver}"
            or "-",
            "e_p RMSE [m]": s["e_p_rmse"], "e_p ss [m]": s["e_p_ss"],
            "e_R RMSE [rad]": s["e_R_rmse"], "e_R ss [rad]": s["e_R_ss"],
            "solve median [ms]": 1e3 * s["solve_time_median_s"],
            "solve p95 [ms]": 1e3 * s["solve_time_p95_s"],
            "failures": s["failures"], "wall [s]": time.perf_counter() - t0,
        })
    df = pd.DataFrame(rows)
    out.mkdir(parents=True, exist_ok=True)
    df.to_csv(out / "comparison.csv", index=False)
    return df


def main() -> None:
    """Print the comparison table."""
    out = Path("out/demo")
    print("Fig. 5 circle (mu = 0.15 m/s, omega = 0.15 rad/s, 33 s, start (-0.06, -0.06, 0)), "
          "Turtlebot 3 limits, kinematic plant")
    df = run(out)
    with pd.option_context("display.width", 200, "display.float_format", "{:.3g}".format):
        print(df.to_string(index=False))
    print(f"runs and comparison.csv written to {out}/")


if __name__ == "__main__":
    main()
