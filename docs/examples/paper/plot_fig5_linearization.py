"""
Fig. 5: improved vs naive linearization
=======================================

**Paper claim** (section IV-A, "Linearization Schemes Comparison", Fig. 5): with the naive
linearization (eq. 16) the position error converges slowly and a non-negligible
steady-state error remains; the improved linearization (eq. 17) converges much faster and
removes the steady-state error.

**Experiment** ``experiments/fig5.toml``, run here at full size (it is cheap): circle
:math:`\\mu = 0.15` m/s, :math:`\\omega = 0.15` rad/s for 33 s at 50 Hz, Turtlebot 3 limits,
start :math:`(-0.06, -0.06, 0)`, GMPC with the official code's settings; only the
linearization changes. Besides the paper's two schemes we run the official code's variant
of the naive one (``naive-code``, :ref:`theory-linearization`).

A 33 s run cannot tell a slow decay from a biased orbit, so the schemes are also compared
by their **exponential decay rate** :math:`\\lambda` of :math:`e_p \approx c\\,e^{-\\lambda t}`
(:func:`analysis.decay.decay_rate`: least squares on :math:`\\ln e_p` from 5 s on, after
the start transient, leaving out errors below the 1e-10 m numerical floor), here and over
150 s (``experiments/fig5_long.toml``).
"""

# %%
import tempfile

import matplotlib.pyplot as plt
import pandas as pd

from analysis import plots, tables
from analysis.experiment import load_experiment, run_experiment

exp = load_experiment("fig5")
print(exp.title)
print(exp.labels)

with tempfile.TemporaryDirectory() as out:
    res = run_experiment(exp, out, progress=False, figures=False)

# %%
# Results
# -------
# One run per controller (the experiment is deterministic); errors in m and rad,
# ``t_conv_e_p_s`` is the time after which :math:`e_p` stays below 1 cm (NaN: never).

metrics = ["e_p_rmse", "e_p_ss", "e_p_max", "e_R_rmse", "e_R_ss", "t_conv_e_p_s",
           "e_p_decay_rate"]
summary = tables.means(res.summary, metrics)
summary

# %%
# The same loop run for 150 s: the fitted rates agree with the 33 s ones, and the naive
# errors keep decaying (no biased orbit). Time constants :math:`1/\lambda` in s:

with tempfile.TemporaryDirectory() as out:
    long = run_experiment(load_experiment("fig5_long"), out, progress=False, figures=False)
rates = pd.DataFrame({
    "rate, 33 s run [1/s]": tables.means(res.summary, ["e_p_decay_rate"]).iloc[:, 0],
    "rate, 150 s run [1/s]": tables.means(long.summary, ["e_p_decay_rate"]).iloc[:, 0],
    "e_p at 33 s [m]": tables.means(res.summary, ["e_p_ss"]).iloc[:, 0],
    "e_p at 150 s [m]": tables.means(long.summary, ["e_p_ss"]).iloc[:, 0],
})
rates["time constant [s]"] = 1.0 / rates["rate, 150 s run [1/s]"]
rates

# %%
# The claims of the experiment file, checked on these numbers:

pd.DataFrame(res.claims)[["text", "lhs_value", "op", "rhs_value", "holds"]]

# %%
fig, axes = plt.subplots(1, 3, figsize=(12, 3.8), layout="constrained")
plots.plot_paths(axes[0], res.steps)
plots.plot_errors(axes[1], res.steps, "e_p", log=True)
plots.plot_errors(axes[2], res.steps, "e_R", log=True)
axes[0].set_title("paths")
axes[1].set_title("position error")
axes[2].set_title("heading error")
plt.show()

# %%
# Zoom on the last 10 s of the paths: the naive schemes settle on an orbit offset from the
# reference circle, the improved one on the circle itself.

late = res.steps[res.steps.t > res.steps.t.max() - 10.0]
fig, ax = plt.subplots(figsize=(5, 4.2), layout="constrained")
plots.plot_paths(ax, late, starts=False)
ax.set_title("last 10 s")
plt.show()

# %%
# **Verdict.** Reproduced, with a sharper statement than "steady-state error": the improved
# scheme's error decays about ten times faster (time constant about 2 s against about
# 21 s), so within the paper's 33 s window it has converged to machine precision while
# both naive variants still keep more than 1 cm. Run longer, the naive errors go on
# decaying exponentially (about 0.5 mm at 100 s, 5e-5 m at 150 s): slow, not biased.
# The naive scheme's heading error stays exactly zero here — with the
# projection derived in :ref:`theory-linearization` its model has no coupling between
# heading and position, so it never turns to correct the lateral error.

assert all(c["holds"] for c in res.claims) and all(c["holds"] for c in long.claims)
