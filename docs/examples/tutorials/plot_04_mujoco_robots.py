"""
Running on the MuJoCo robots
============================

The kinematic plant is exact for the model every controller uses. The MuJoCo robots in
:mod:`dm_tasks` are not: their wheels are velocity servos with finite torque, the tyres
have contact friction and the four-wheel Scout mini skid-steers, so the body twist lags
and slips relative to the commanded :math:`(\\mu, \\omega)`. This tutorial runs the same
controllers on both.
"""

# %%
# The dm_control task
# -------------------
# :func:`dm_tasks.tracking.load` builds a ``dm_control`` environment: 50 Hz control, ten
# 2 ms physics substeps, action :math:`(\mu, \omega)`, and observations of the pose, the twist,
# the wheel speeds and the reference.

import dataclasses

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

import dm_tasks
from dm_tasks.plant import MujocoPlant
from gmpc import Spec, closed_loop
from gmpc.controllers import make_controller
from gmpc.plants import KinematicPlant

ref = dm_tasks.make_reference("turtlebot3", "circle", steps=500)  # 10 s of the Fig. 6 circle
env = dm_tasks.load("turtlebot3", ref, start_offset=(-0.05, -0.05, 0.0))
ts = env.reset()
print({key: np.round(value, 3) for key, value in ts.observation.items()
       if key != "reference_lookahead"})
ts = env.step([0.15, 0.2])
print("reward after one step:", round(float(ts.reward), 3))

# %%
# The same closed loop, a different plant
# ---------------------------------------
# :class:`~dm_tasks.plant.MujocoPlant` puts an environment behind the plant interface of
# :class:`~gmpc.plants.kinematic.KinematicPlant`, so :func:`~gmpc.loop.closed_loop` does not
# change.

start = (-0.05, -0.05, 0.0)
official = Spec()                                   # the official code's weights
damped = dataclasses.replace(official, R=(30.0, 30.0))  # 100x the input weight
cases = {
    "gmpc / kinematic": (official, lambda: KinematicPlant("turtlebot3")),
    "gmpc / mujoco": (official, lambda: MujocoPlant(dm_tasks.load("turtlebot3", ref))),
    "gmpc R=30 / mujoco": (damped, lambda: MujocoPlant(dm_tasks.load("turtlebot3", ref))),
    "fbc / mujoco": (None, lambda: MujocoPlant(dm_tasks.load("turtlebot3", ref))),
}
runs = {}
for label, (spec, make_plant) in cases.items():
    controller = make_controller("gmpc" if spec else "fbc", ref, spec)
    runs[label] = closed_loop(controller, make_plant(), ref, start=start)

pd.DataFrame({label: r.summary() for label, r in runs.items()}).T[
    ["e_p_rmse", "e_p_ss", "e_R_ss", "saturation_fraction"]]

# %%
fig, axes = plt.subplots(1, 2, figsize=(10, 3.4), layout="constrained")
for label, r in runs.items():
    axes[0].semilogy(r.t, np.maximum(r.e_p, 1e-9), label=label)
    axes[1].plot(r.t, r.u[:, 1], lw=1, label=label)
axes[0].set(xlabel="t [s]", ylabel="$e_p$ [m]", title="Turtlebot 3, circle")
axes[1].set(xlabel="t [s]", ylabel=r"applied $\omega$ [rad/s]", title="angular velocity",
            xlim=(6, 10))
axes[0].legend(fontsize=8)
plt.show()

# %%
# On the kinematic plant the official weights (:math:`Q = \mathrm{diag}(2\cdot10^4,
# 2\cdot10^4, 2\cdot10^3)`, :math:`R = 0.3\,I`) converge cleanly. On the MuJoCo robot,
# whose wheel servos lag the command, the same weights make the angular velocity chatter
# between its limits (see ``saturation_fraction``) and leave a steady-state error; a 100x
# larger input weight, one ``dataclasses.replace`` away, removes the chatter. Model mismatch is
# exactly what the MuJoCo plants are for.
#
# The Scout mini on the butterfly
# -------------------------------
# The skid-steered Scout mini is the paper's hard case (Fig. 8): scale 1.8 m, speeds up to
# about 1.1 m/s. 15 s of the 50 s figure-eight, starting on the reference.

ref_scout = dm_tasks.make_reference("scout_mini", "butterfly", steps=750)
scout = {}
for name in ("gmpc", "fbc"):
    spec = Spec(robot="scout_mini") if name == "gmpc" else None
    plant = MujocoPlant(dm_tasks.load("scout_mini", ref_scout))
    scout[name] = closed_loop(make_controller(name, ref_scout, spec), plant, ref_scout)

pd.DataFrame({n: r.summary() for n, r in scout.items()}).T[
    ["e_p_rmse", "e_p_max", "e_R_rmse", "saturation_fraction"]]

# %%
fig, ax = plt.subplots(figsize=(5, 4), layout="constrained")
full = dm_tasks.make_reference("scout_mini", "butterfly")
ax.plot(full.xytheta[:, 0], full.xytheta[:, 1], color="0.8", lw=1, label="full reference")
ax.plot(ref_scout.xytheta[:, 0], ref_scout.xytheta[:, 1], "k--", lw=1, label="first 15 s")
for name, r in scout.items():
    ax.plot(r.pose[:, 0], r.pose[:, 1], lw=1.5, label=name)
ax.set(xlabel="x [m]", ylabel="y [m]", aspect="equal", title="Scout mini (MuJoCo)")
ax.legend(fontsize=8)
plt.show()

# %%
# A top view from MuJoCo
# ----------------------
# :func:`dm_tasks.render.top_view` renders the scene from above with the path and the
# reference drawn in. It needs an OpenGL backend (``MUJOCO_GL=egl`` on a headless machine);
# without one the tutorial says so instead.

from dm_tasks import render  # noqa: E402

ok, why = render.gl_available()
if ok:
    plant = MujocoPlant(dm_tasks.load("turtlebot3", ref))
    r = closed_loop(make_controller("gmpc", ref, damped), plant, ref, start=start)
    image = render.top_view(plant, r.pose, width=480, height=480)
    fig, ax = plt.subplots(figsize=(4.5, 4.5), layout="constrained")
    ax.imshow(image)
    ax.set_axis_off()
    ax.set_title("Turtlebot 3 after 10 s (MuJoCo render)")
    plt.show()
else:
    print("no OpenGL backend:", why)
