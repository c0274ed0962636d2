"""Long run: 100 000 GMPC steps (2000 s) on the kinematic plant; reports wall time and memory.

``python benchmarks/long_run.py [STEPS]``. Memory should stay flat: the controller holds no
per-step state beyond its warm start; the record preallocates its arrays.
"""

from __future__ import annotations

import resource
import sys
import time
import tracemalloc

from gmpc import MPC, KinematicPlant, Spec, closed_loop
from gmpc.references import circle


def main(steps: int = 100_000) -> dict:
    """Run and return wall time (under tracemalloc, so slower), peak RSS and allocations."""
    ref = circle(0.15, 0.2, 0.02, steps)
    ctrl = MPC(Spec(), ref)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    tracemalloc.start()
    t0 = time.perf_counter()
    rec = closed_loop(ctrl, KinematicPlant("turtlebot3"), ref, start=(-0.06, -0.06, 0.0))
    wall = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    out = {"steps": steps, "wall_s": wall, "peak_rss_mb": rss1, "rss_growth_mb": rss1 - rss0,
           "python_peak_mb": peak / 2**20, "record_mb": (rec.pose.nbytes * 5) / 2**20,
           "failures": rec.failures, "e_p_ss": rec.summary()["e_p_ss"]}
    for k, v in out.items():
        print(f"{k:16s} {v:.4g}" if isinstance(v, float) else f"{k:16s} {v}")
    return out


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100_000)
