"""
Fig. 6: Monte Carlo on the circle
=================================

**Paper claim** (section IV-A, "Circular Trajectory Tracking Comparison", Fig. 6): from
random starts all three controllers converge; GMPC converges fastest in orientation and
smoothly in position; the Euler-angle NMPC overshoots and oscillates; the feedback
controller (FBC) avoids overshoot but its Euler-angle heading error makes both errors grow
when :math:`\\theta` crosses :math:`\\pm\\pi` (:math:`t \\approx 16` s).

**Experiment** ``experiments/fig6.toml``: circle :math:`\\mu = 0.15` m/s,
:math:`\\omega = 0.2` rad/s for 20 s, starts :math:`x, y \\sim U[-0.2, 0]` m,
:math:`\\theta \\sim U[-\\pi/6, 0]` (the same starts for every controller), GMPC and the
Euler NMPC with the official settings, and the official FBC. The paper uses 50 starts; a
first documentation build on a machine runs **3** (``gmpc experiment fig6 --out
~/.cache/gmpc/docs-results/fig6`` runs all 50, and the next build shows them).
"""

# %%
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from _results import results

from analysis import plots, tables

res = results("fig6", quick_overrides={"seeds": 3})
exp = res.experiment
print(f"{len(res.runs)} runs, {res.failed} failed, {res.executed} executed now, "
      f"{res.reused} reused from {res.out.name}")

# %%
# Results (mean over the starts)
# ------------------------------
# ``t_conv_e_p_s`` / ``t_conv_e_R_s``: time after which :math:`e_p < 1` cm /
# :math:`e_R < 0.05` rad for good; ``tv_omega``: total variation of :math:`\omega`.

metrics = ["e_p_rmse", "e_R_rmse", "e_R_max", "t_conv_e_p_s", "t_conv_e_R_s", "tv_omega",
           "saturation_fraction", "controller_time_median_s"]
summary = tables.means(res.summary, metrics)
summary

# %%
pd.DataFrame(res.claims)[["text", "lhs_value", "op", "rhs_value", "holds"]]

# %%
# Median and 10–90 % band over the starts:

fig, axes = plt.subplots(1, 3, figsize=(12, 3.8), layout="constrained")
plots.plot_paths(axes[0], res.steps)
plots.plot_errors(axes[1], res.steps, "e_p")
plots.plot_errors(axes[2], res.steps, "e_R")
for ax, title in zip(axes, ("paths", "position error", "heading error"), strict=True):
    ax.set_title(title)
plt.show()

# %%
# The :math:`\pm\pi` crossing
# ---------------------------
# The reference heading :math:`\theta_d = 0.2\,t` wraps from :math:`+\pi` to :math:`-\pi`
# at :math:`t = \pi/0.2 \approx 15.7` s. FBC's raw heading difference jumps by
# :math:`2\pi` whenever the robot's wrapped heading and the reference's are on opposite
# sides of the cut; its angular-velocity command then saturates. The commanded and applied
# :math:`\omega` around the crossing, every start:

window = res.steps[(res.steps.t > 14.5) & (res.steps.t < 17.5)]
fig, axes = plt.subplots(1, 2, figsize=(11, 3.4), layout="constrained", sharex=True)
for label, group in window.groupby("label", sort=False):
    for i, (_, run) in enumerate(group.groupby("run_id")):
        kw = {"label": label} if i == 0 else {}
        color = plots.palette(exp.labels)[label]
        axes[0].plot(run.t, run.omega_cmd, color=color, lw=1, **kw)
        axes[1].plot(run.t, run.e_R, color=color, lw=1, **kw)
axes[0].axvline(np.pi / 0.2, color="grey", ls=":")
axes[1].axvline(np.pi / 0.2, color="grey", ls=":")
axes[0].set(xlabel="t [s]", ylabel=r"commanded $\omega$ [rad/s]", title="controller output")
axes[1].set(xlabel="t [s]", ylabel="$e_R$ [rad]", title="heading error")
axes[0].legend()
plt.show()

spikes = (window.assign(spike=window.omega_cmd.abs() > 2.84)
          .groupby("label", sort=False)["spike"].sum())
spikes.rename("steps with |ω_cmd| > 2.84 rad/s in 14.5–17.5 s")

# %%
# **Verdict.** As in the paper, all three controllers converge from every start and GMPC's
# heading converges fastest (``t_conv_e_R_s``), with the smoothest angular velocity
# (``tv_omega``). FBC's heading error is pushed back above the 0.05 rad threshold at the
# :math:`\pm\pi` crossing — its ``t_conv_e_R_s`` falls just after 15.7 s — which is the
# effect of the paper's Fig. 6 at :math:`t \approx 16` s; on the exact kinematic plant it is
# a few saturated steps and a jump of :math:`e_R` that decays over the next two seconds.
# The Euler NMPC's heading weight is zero in the official settings, so the raw angle
# difference never enters its cost; the :doc:`heading-wrap stress test <plot_heading_wrap>`
# weights heading to expose that singularity.

print("heading converged after [s]:", summary["t_conv_e_R_s"].round(2).to_dict())
