"""
Plan and track
==============

From a start pose and a goal pose through a field of keep-outs to a tracked path: plan
with OMPL (Reeds–Shepp curves, RRT*), time the path within Turtlebot 3's limits, then track
it with GMPC with the keep-outs also as constraints. It needs the ``planning`` extra
(``pip install 'gmpc[planning]'``); the time parameterization is derived in
:ref:`theory-planning`. From the command line the same is ``gmpc plan ... --out plan.csv``
then ``gmpc run --reference file:plan.csv``.
"""

# %%
# The field
# ---------
# Keep-outs are the tables of the keep-out constraints (``gmpc list constraints``): a
# circle, a convex polygon and an ellipse, each with a 2 cm margin. The robot is a disc of
# half its footprint's diagonal (11.3 cm for Turtlebot 3), and stays in the bounds.

import matplotlib.pyplot as plt
import numpy as np

from analysis.plots import plot_obstacles
from gmpc import KinematicPlant, Spec, closed_loop
from gmpc.controllers import MPC
from gmpc.planning import Field, footprint_radius, plan
from gmpc.robots import TURTLEBOT3

field_tables = [
    {"kind": "obstacle", "centre": [0.6, 0.12], "radius": 0.12, "margin": 0.02},
    {"kind": "polygon", "vertices": [[1.1, -0.6], [1.35, -0.6], [1.35, 0.0], [1.1, 0.0]],
     "margin": 0.02},
    {"kind": "ellipse", "centre": [1.25, 0.55], "axes": [0.25, 0.1], "angle": 0.4,
     "margin": 0.02},
]
field = Field.from_tables(field_tables, bounds=(-0.4, 2.2, -0.9, 0.9),
                          robot_radius=footprint_radius(TURTLEBOT3))
print(f"robot radius {field.robot_radius:.4f} m, {len(field.keep_outs)} keep-outs")

# %%
# Plan and time
# -------------
# :func:`gmpc.planning.plan` runs RRT* for 400 iterations from seed 3 (the same seed and
# budget give the same plan), simplifies the path, and times it: at most 90 % of each
# bound, at rest at both ends, here also within rate limits of 1 m/s² and 8 rad/s². The
# result is checked before it is returned: every pose clears every keep-out by the robot's
# radius beyond its margin.

p = plan(field, start=(0.0, 0.0, 0.0), goal=(1.9, 0.0, 0.0), robot=TURTLEBOT3, seed=3,
         iterations=400, max_rate=(1.0, 8.0))
ref = p.reference
s = p.summary()
print(f"path {s['path_length']:.3f} m (raw {s['raw_length']:.3f} m), {s['duration']:.2f} s, "
      f"{s['steps']} steps; clearance >= {1e3 * s['min_clearance']:.1f} mm beyond margin "
      f"and radius; |mu| <= {s['max_abs_mu']:.3f} m/s, |omega| <= {s['max_abs_omega']:.3f} "
      "rad/s")

# %%
# Track it
# --------
# The plan is a :class:`~gmpc.references.Reference` like any other: GMPC (a convex QP per
# step, the keep-outs as supporting half-planes) tracks it from 4 cm and 0.15 rad off its
# start, with the keep-outs as hard constraints and the plant measuring the clearance.

spec = Spec(horizon=20, constraints=field_tables)
plant = KinematicPlant("turtlebot3", obstacles=field_tables)
run = closed_loop(MPC(spec, ref), plant, ref, start=(-0.03, 0.03, 0.15))
summary = run.summary()
goal_error = float(np.hypot(*(run.pose[-1, :2] - ref.xytheta[-1, :2])))
print(f"e_p RMSE {1e3 * summary['e_p_rmse']:.2f} mm, min clearance "
      f"{1e3 * summary['clearance_min']:.1f} mm (to the shapes), goal error "
      f"{1e3 * goal_error:.2f} mm, failures {run.failures}")

# %%
# The field, the plan and the tracked path; the timed inputs
# ----------------------------------------------------------
# The speed follows the limits: straight pieces at 0.198 m/s (90 % of 0.22), slower where
# the curvature asks more than 90 % of the turn rate, ramps at the rate limit in and out of
# rest.

fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
plot_obstacles(ax, field_tables)
ax.plot(ref.xytheta[:, 0], ref.xytheta[:, 1], "k--", lw=1, label="plan")
ax.plot(run.pose[:, 0], run.pose[:, 1], label="GMPC")
ax.plot(*ref.xytheta[-1, :2], "k*", label="goal")
ax.set_aspect("equal")
ax.set_xlabel("x [m]")
ax.set_ylabel("y [m]")
ax.legend(fontsize="small")
t = ref.t[:-1]
bx.plot(t, ref.u_d[:, 0], label="μ [m/s]")
bx.plot(t, ref.u_d[:, 1] / 10, label="ω / 10 [rad/s]")
bx.axhline(TURTLEBOT3.mu_max, color="k", lw=0.8, ls=":")
bx.axhline(-TURTLEBOT3.omega_max / 10, color="k", lw=0.8, ls=":")
bx.axhline(TURTLEBOT3.omega_max / 10, color="k", lw=0.8, ls=":")
bx.set_xlabel("t [s]")
bx.legend(fontsize="small")
fig.tight_layout()
