"""
Fig. 5: improved vs naive linearization
=======================================

**Paper claim** (section IV-A, "Linearization Schemes Comparison", Fig. 5): with the naive
linearization (eq. 16) the position error converges slowly and a non-negligible
steady-state error remains; the improved linearization (eq. 17) converges much faster and
removes the steady-state error.

**Experiment** ``experiments/fig5.toml``: circle :math:`\\mu = 0.15` m/s,
:math:`\\omega = 0.15` rad/s for 33 s at 50 Hz, Turtlebot 3 limits, start
:math:`(-0.06, -0.06, 0)`, GMPC with the official code's settings; only the linearization
changes. A first docs build shows the experiment's ``[quick]`` form (15 s; the long run
100 s instead of 150 s); ``gmpc experiment fig5 --out ~/.cache/gmpc/docs-results/fig5`` (and
the same for ``fig5_long``) makes the next build show the full runs, read from those
outputs (``docs/examples/paper/_results.py``). Besides the paper's two schemes we run the
official code's variant of the naive one (``naive-code``, :ref:`theory-linearization`).

A 33 s run cannot tell a slow decay from a biased orbit, so the schemes are also compared
by their **exponential decay rate** :math:`\\lambda` of :math:`e_p \approx c\\,e^{-\\lambda t}`
(:func:`analysis.decay.decay_rate`: least squares on :math:`\\ln e_p` from 5 s on, after
the start transient, leaving out errors below the 1e-10 m numerical floor), here and over
150 s (``experiments/fig5_long.toml``).
"""

# %%
import matplotlib.pyplot as plt
import pandas as pd
from _results import results

from analysis import plots, tables

res = results("fig5")
exp = res.experiment
print(exp.title)
print(exp.labels, f"{res.steps.t.max():.0f} s, from {res.out.name}")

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
# The same loop run longer (150 s, 100 s in the quick form): the fitted rates agree with
# the short run's, and the naive errors keep decaying (no biased orbit). Time constants
# :math:`1/\lambda` in s:

long = results("fig5_long")
t_short, t_long = round(res.steps.t.max()), round(long.steps.t.max())
rates = pd.DataFrame({
    f"rate, {t_short} s run [1/s]": tables.means(res.summary, ["e_p_decay_rate"]).iloc[:, 0],
    f"rate, {t_long} s run [1/s]": tables.means(long.summary, ["e_p_decay_rate"]).iloc[:, 0],
    f"e_p at {t_short} s [m]": tables.means(res.summary, ["e_p_ss"]).iloc[:, 0],
    f"e_p at {t_long} s [m]": tables.means(long.summary, ["e_p_ss"]).iloc[:, 0],
})
rates["time constant [s]"] = 1.0 / rates[f"rate, {t_long} s run [1/s]"]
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
# Zoom on the last 10 s of the paths: the naive schemes still run beside the reference
# circle, by an offset that shrinks only slowly (the slow mode above), the improved one on
# the circle itself.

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
