"""
The angle-wrap singularity
==========================

**Paper claim** (sections I and IV-A): controllers formulated on Euler angles suffer from
the singularity of the angle representation, while the Lie-group error
:math:`\\psi = \\mathrm{Log}(X_d^{-1}X)` does not.

**Experiment** ``experiments/heading_wrap.toml`` (a stress test of ours, not a figure of
the paper), quick size unless its full run is stored: a tight circle
(:math:`\\omega = 0.5` rad/s) whose reference starts at heading 3.0 rad, with the robot
started 0.25–0.35 rad further round, i.e. on the other side of the :math:`\\pm\\pi` cut.
The Euler NMPCs weight heading here (:math:`Q = \\mathrm{diag}(200, 200, 20)`) so that
the angle error matters, with the three angle errors of :ref:`theory-nmpc` (``raw``,
``wrapped``, ``1-cos``); FBC with the raw and the wrapped heading difference.
"""

# %%
import matplotlib.pyplot as plt
import pandas as pd
from _results import results

from analysis import plots, tables

res = results("heading_wrap")
print(res.experiment.title, "-", len(res.runs), "runs")

# %%
metrics = ["e_p_rmse", "e_p_max", "e_R_rmse", "e_R_max", "tv_omega", "saturation_fraction"]
summary = tables.means(res.summary, metrics)
summary

# %%
pd.DataFrame(res.claims)[["text", "lhs_value", "op", "rhs_value", "holds"]]

# %%
fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), layout="constrained")
plots.plot_errors(axes[0], res.steps, "e_p", log=True)
plots.plot_errors(axes[1], res.steps, "e_R", log=True)
plots.plot_inputs(axes[2], res.steps, "omega")
axes[0].set_title("position error")
axes[1].set_title("heading error")
axes[2].set_title("angular velocity")
axes[2].legend().set_visible(False)
plt.show()

# %%
# **Reading it.** The raw-angle controllers see an error of almost :math:`2\pi` where the
# true heading error is 0.3 rad, and react to it: large heading errors and saturated
# angular velocity until the angles happen to agree again. Wrapping the angle difference
# (or the smooth :math:`1-\cos` cost) removes the artefact for the coordinate-based
# controllers; GMPC never had it, because its error is computed on the group.
