"""
Figs. 7 and 8 on the paper's own simulated robots, and why FBC fails
====================================================================

The paper's Figs. 7–8 come from the official code's PyBullet simulator, whose robots are
not the real ones our ``turtlebot3`` / ``scout_mini`` MuJoCo models follow. Measured on
that simulator (its own environments, run headless, official controllers):

* its "Turtlebot" is a **Kobuki base** (track 0.23 m, about 2.4 kg) whose wheels reach the
  commanded speed within one 20 ms step, with command limits
  :math:`\\mu \\in [0, 0.22]` m/s (no reversing), :math:`|\\omega| \\le 2.86` rad/s;
* its **Scout mini** mixes commands with a wheel radius of 0.175 m and a track of 0.55 m,
  while its wheels are 0.082 m and its contact track about 0.454 m; with lateral friction
  0.5 it drives at **0.463** of the commanded speed and yaws at only **0.112** of the
  commanded rate (72 % of that in the first step, then a slow creep, t90 ≈ 1.2 s); limits
  :math:`|\\mu| \\le 3` m/s, :math:`|\\omega| \\le 5` rad/s.

``official_turtlebot`` and ``official_scout_mini`` (:mod:`dm_tasks.official`) are MuJoCo
models written from these parameters; what the measurements do not give (torsional tyre
friction, the wheel-speed loops) was identified against the step responses. This page
checks the calibration, runs ``experiments/fig7_official.toml`` and ``fig8_official.toml``
(the paper's ordering), and the model-mismatch study that explains Fig. 8's FBC failure.
"""

# %%
# Calibration: step responses
# ---------------------------
# The measurement protocol: 1 s at rest, then a step held for 100 steps (2 s); gain =
# final value (mean of the last 20 samples) / command; "first" = share of the final value
# reached in the first 20 ms sample; t90 = time to 90 % of the final value.
import tempfile

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from _results import mismatch_study
from _results import results as experiment_results

from analysis import plots, tables
from analysis.experiment import EXPERIMENTS_DIR
from analysis.mismatch import heatmap, load_config
from dm_tasks.identify import step_gain, step_response

cases = [  # robot, before, command, channel, the simulator's gain
    ("official_turtlebot", (0.0, 0.0), (0.11, 0.0), 0, 1.002),
    ("official_turtlebot", (0.0, 0.0), (0.0, 0.947), 1, 0.993),
    ("official_turtlebot", (0.11, 0.0), (0.11, 0.947), 1, 0.961),
    ("official_scout_mini", (0.0, 0.0), (1.5, 0.0), 0, 0.463),
    ("official_scout_mini", (0.0, 0.0), (0.0, 0.841), 1, 0.112),
    ("official_scout_mini", (0.0, 0.0), (0.0, 0.7), 1, 0.104),
    ("official_scout_mini", (0.5, 0.0), (0.5, 0.7), 1, 0.101),
    ("official_scout_mini", (1.5, 0.0), (1.5, 0.841), 1, 0.091),
]
rows, traces = [], {}
for robot, before, cmd, ch, target in cases:
    lead = 50 + (100 if before != (0.0, 0.0) else 0)  # settle 1 s, cruise 2 s
    y = step_response(robot, cmd, 100, before=before, lead_steps=lead)[:, ch]
    g = step_gain(y, cmd[ch])
    yn = y / np.mean(y[-20:])
    rows.append({"robot": robot, "step": f"{before} -> {cmd}", "target gain": target,
                 "gain": round(g, 3), "error [%]": round(100 * (g / target - 1), 1),
                 "first": round(float(yn[0]), 2),
                 "t90 [s]": 0.02 * int(np.argmax(yn > 0.9))})
    traces[(robot, cmd)] = yn
pd.DataFrame(rows)

# %%
fig, axes = plt.subplots(1, 2, figsize=(10, 3.4), layout="constrained")
t = 0.02 * np.arange(1, 101)
for (robot, cmd), yn in traces.items():
    if cmd in ((0.11, 0.0), (0.0, 0.947), (1.5, 0.0), (0.0, 0.841)):
        ax = axes[0] if robot == "official_turtlebot" else axes[1]
        ax.plot(t, yn, label=f"{cmd}")
for ax, title in zip(axes, ["official_turtlebot", "official_scout_mini"], strict=True):
    ax.set(title=title, xlabel="t after the step [s]", ylabel="response / final value")
    ax.legend()
plt.show()

# %%
# Calibration: one closed loop
# ----------------------------
# The Fig. 6 circle from (−0.06, −0.06, 0), 999 steps, official controllers on
# ``official_turtlebot``; the paper's simulator gives e_p RMSE 14.75 mm (GMPC), 14.81 mm
# (NMPC), 23.7 mm (FBC) and command-limit shares 0.045, 0.037, 0.027.

cal = experiment_results("official_calibration")
c = tables.means(cal.summary, ["e_p_rmse", "e_p_ss", "e_p_max", "saturation_fraction"])
c.insert(1, "simulator e_p RMSE", pd.Series({"GMPC": 0.01475, "NMPC": 0.01481,
                                             "FBC": 0.0237}))
c

# %%
# Figs. 7 and 8 on the paper's robots
# -----------------------------------
# One 50 s period of the butterfly (0.2 m on the Kobuki, 1.8 m on the Scout mini),
# starting on the reference, official weights, MuJoCo; a fresh docs build runs the
# experiments' ``[quick]`` form, its first 12.5 s (printed below), and shows the full
# period once it is stored (``gmpc experiment fig7_official --out
# ~/.cache/gmpc/docs-results/fig7_official``, the same for ``fig8_official``).

results = {name: experiment_results(name) for name in ("fig7_official", "fig8_official")}
print({name: f"{r.steps.t.max():.1f} s" for name, r in results.items()})
metrics = ["e_p_rmse", "e_p_max", "e_R_rmse", "saturation_fraction"]
pd.concat({n: tables.means(r.summary, metrics) for n, r in results.items()})

# %%
claims = pd.concat([pd.DataFrame(r.claims).assign(experiment=n) for n, r in results.items()])
claims[["experiment", "text", "lhs_value", "op", "rhs_value", "holds"]]

# %%
fig, axes = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
plots.plot_paths(axes[0], results["fig8_official"].steps)
plots.plot_errors(axes[1], results["fig8_official"].steps, "e_p", log=True)
fig.suptitle("Fig. 8 on official_scout_mini (MuJoCo)")
plt.show()

# %%
# Why FBC fails there: model mismatch
# -----------------------------------
# ``experiments/mismatch.toml`` (reduced here to its ``[quick]`` grid, 10 s): the same
# butterfly on the exact kinematic plant, but the plant moves with :math:`(g_\\mu \\bar\\mu,
# g_\\omega \\bar\\omega)` and optionally a first-order input lag. The paper's Scout mini is
# :math:`(g_\\mu, g_\\omega) \\approx (0.46, 0.1)`.

mm = mismatch_study(load_config(quick=True))
mm.pivot_table(index=["gain_mu", "gain_omega", "lag"], columns="controller",
               values="e_p_rmse")

# %%
with tempfile.TemporaryDirectory() as out:
    path = heatmap(mm, out)
    img = plt.imread(path)
fig, ax = plt.subplots(figsize=(14, 3.2), layout="constrained")
ax.imshow(img)
ax.axis("off")
plt.show()

# %%
# The same on MuJoCo: ``experiments/mismatch_mujoco.toml`` sweeps the command stage of the
# ``official_scout_mini`` model itself (:attr:`dm_tasks.official.OfficialParams.command_gain`,
# ``command_lag``), so its tyre slip, yaw creep and speed fade stay; its grid is in
# effective gains (the model's own are 0.463 and 0.112). Reduced here to its ``[quick]``
# grid (10 s, forward gain restored to 1): the model's own yaw gain against a restored one.

mmj = mismatch_study(load_config(EXPERIMENTS_DIR / "mismatch_mujoco.toml", quick=True))
mmj.pivot_table(index=["gain_mu", "gain_omega", "lag"], columns="controller",
                values="e_p_rmse")

# %%
with tempfile.TemporaryDirectory() as out:
    img = plt.imread(heatmap(mmj, out))
fig, ax = plt.subplots(figsize=(8, 3.2), layout="constrained")
ax.imshow(img)
ax.axis("off")
plt.show()

# %%
# **Verdict.** On the models of the paper's own simulated robots the paper's ordering is
# reproduced with the official weights: GMPC has the lowest position RMSE on both
# butterflies and FBC fails on the Scout mini. The mismatch study shows why: the yaw gain
# of about 0.1 alone makes FBC leave the curve (its fixed gains give a tenth of the
# designed heading correction), while the MPCs, re-planning from the measured pose every
# step, ask for more ω and keep tracking with a few centimetres of error; the forward gain
# of 0.46 costs little. On the MuJoCo model of that robot the same holds: restoring the yaw
# command alone makes FBC track. On the real robots (``fig7``/``fig8``) neither gain is wrong, the
# wheel-servo lag is what matters, and the ordering differs
# (:ref:`sphx_glr_auto_examples_paper_plot_fig7_8_butterfly.py`).

assert all(c["holds"] for r in results.values() for c in r.claims)
assert bool(mm.set_index(["controller", "gain_mu", "gain_omega", "lag"]).loc[
    ("FBC", 0.46, 0.1, 0.0), "failed"])
fbc = mmj[mmj["controller"] == "FBC"].set_index(["gain_mu", "gain_omega", "lag"])["failed"]
assert bool(fbc.loc[(1.0, 0.112, 0.0)]) and not bool(fbc.loc[(1.0, 1.0, 0.0)])
