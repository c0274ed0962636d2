"""
Avoiding obstacles
==================

Put an obstacle on the reference path, declare it in the spec with an input-rate limit and
a corridor, and let GMPC (a convex QP per step: the obstacle as a half-plane) and the Euler
NMPC (the exact distance constraint) go round it. The derivations are in
:ref:`theory-constraints`.
"""

# %%
# The reference and the obstacle
# ------------------------------
# The circle of the paper's Fig. 6 (:math:`\mu = 0.15` m/s, :math:`\omega = 0.2` rad/s) for
# 10 s, and a disc of radius 4 cm whose centre sits 1.5 cm left of the reference position at
# :math:`t = 5` s: the reference runs through it.

import dataclasses

import matplotlib.pyplot as plt
import numpy as np

from analysis.plots import plot_obstacles
from gmpc import KinematicPlant, Spec, closed_loop
from gmpc.controllers import MPC
from gmpc.references import circle

ref = circle(mu=0.15, omega=0.2, dt=0.02, steps=500)
k, th = 250, ref.xytheta[250, 2]
centre = ref.xytheta[k, :2] + 0.015 * np.array([-np.sin(th), np.cos(th)])
obstacle = {"kind": "obstacle", "centre": centre.tolist(), "radius": 0.04, "margin": 0.005,
            "normal": "reference"}

# %%
# The constraints, declared
# -------------------------
# ``Spec.constraints`` takes tables with a ``kind`` (the same as in a TOML file): a rate
# limit on :math:`(\mu, \omega)` in units per second, a corridor of half width 15 cm around
# the reference path and the obstacle; all hard here (``soft = true`` would add an exact L1
# penalty instead). GMPC stays a convex QP; the plant reports the clearance (distance to the
# centre minus the radius).

constraints = ({"kind": "rate_limit", "max_rate": [5.0, 30.0]},
               {"kind": "corridor", "half_width": 0.15}, obstacle)
gmpc = Spec(horizon=30, constraints=constraints)
# The NMPC's keep-out is exact: the half-plane option ``normal`` is GMPC's (an NMPC
# refuses it rather than ignoring it).
exact = {k: v for k, v in obstacle.items() if k != "normal"}
nmpc = Spec(formulation="nmpc_euler", integrator="zoh", Q=(200.0, 200.0, 20.0), horizon=30,
            constraints=(*constraints[:2], exact))
runs = {}
for label, spec in {"GMPC": gmpc, "NMPC (Euler, exact)": nmpc,
                    "GMPC without constraints": dataclasses.replace(gmpc, constraints=())}.items():
    plant = KinematicPlant("turtlebot3", obstacles=[obstacle])
    runs[label] = closed_loop(MPC(spec, ref), plant, ref, start=(-0.02, -0.02, 0.0))
    s = runs[label].summary()
    print(f"{label:26s} min clearance {s['clearance_min']:+.4f} m, "
          f"failures {runs[label].failures}, "
          f"median step {1e3 * s['controller_time_median_s']:.2f} ms")

# %%
# Paths and clearance
# -------------------
# The constrained controllers leave the reference before the obstacle and come back after
# it; the unconstrained one drives through it (negative clearance). During the swerve GMPC's
# model, linearized about the reference, is off by millimetres per step, so GMPC evaluates
# the obstacle's half-plane along the *exact* rollout of its previous plan and uses its
# model only for the change from that plan (see the theory page). A step whose hard
# constraints are still infeasible is counted (``failures``) and the controller applies
# its shifted previous plan if that plan, rolled out open loop on the unicycle, keeps the
# keep-out, and brakes otherwise (fallback ``brake``). The half-planes' normals here come
# from the reference (``normal = "reference"``), which sweeps the robot round the obstacle
# given a horizon of 30 steps (0.6 s); with the paper's 10 steps take the default
# ``"prediction"`` normals: the robot then keeps clear but may stop in front of an obstacle
# that sits on its path (a deadlock the theory page explains; on the Fig. 6 circle it does
# not get round) unless the obstacle declares a planned detour, ``"detour": 0.2`` (soft
# lateral targets round it, ramped over 0.2 m of path; GMPC only).

fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
ax.plot(ref.xytheta[:, 0], ref.xytheta[:, 1], "k--", lw=1, label="reference")
for label, run in runs.items():
    ax.plot(run.pose[:, 0], run.pose[:, 1], label=label)
    bx.plot(run.t, run.to_frame()["clearance"], label=label)
plot_obstacles(ax, [obstacle])
ax.set_xlim(centre[0] - 0.2, centre[0] + 0.2)
ax.set_ylim(centre[1] - 0.2, centre[1] + 0.2)
ax.set_aspect("equal")
ax.set_xlabel("x [m]")
ax.set_ylabel("y [m]")
ax.legend(fontsize="small")
bx.axhline(0.0, color="k", lw=0.8)
bx.set_ylim(-0.05, 0.3)
bx.set_xlabel("t [s]")
bx.set_ylabel("clearance [m]")
fig.tight_layout()

# %%
# The rate limit in the inputs
# ----------------------------
# The start is from rest, so the speed ramps up at the limit (5 m/s², i.e. 0.1 m/s per
# 20 ms step); the angular rate respects its 30 rad/s² limit around the obstacle.

fig, ax = plt.subplots(1, 2, figsize=(11, 3.6))
for label, run in runs.items():
    if "without" in label:
        continue
    ax[0].plot(run.t, run.u[:, 0], label=label)
    ax[1].plot(run.t[1:], np.diff(run.u[:, 1]) / ref.dt, label=label)
ax[1].axhline(30.0, color="k", lw=0.8, ls=":")
ax[1].axhline(-30.0, color="k", lw=0.8, ls=":")
ax[0].set_ylabel("μ [m/s]")
ax[1].set_ylabel("dω/dt [rad/s²]")
for a in ax:
    a.set_xlabel("t [s]")
    a.legend(fontsize="small")
fig.tight_layout()
