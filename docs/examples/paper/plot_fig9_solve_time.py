"""
Fig. 9: controller time
=======================

**Paper claim** (section IV-B, Fig. 9): GMPC solves about 1.5× faster than the Euler NMPC
solved with IPOPT, with a smaller variance.

**Experiment** ``experiments/fig9.toml`` at quick size (10 s of the butterfly instead of
50 s) unless its full run is stored (``docs/examples/paper/_results.py``): GMPC and the
Euler NMPC with the official settings at 50 Hz and at 5 Hz. The times are wall times of
the whole controller call (parameter update, solve, fallback logic) on the machine that
ran the experiment, while other work may have been running; the benchmark table on
:doc:`/benchmarks` is the careful measurement.

The paper's official code rebuilds its problem at every step; this library builds it
once and only updates parameters, which is a large part of the difference below.
"""

# %%
import matplotlib.pyplot as plt
import pandas as pd
from _results import results

from analysis import plots, tables

res = results("fig9")

metrics = ["controller_time_median_s", "controller_time_p95_s", "controller_time_max_s",
           "build_time_s", "e_p_rmse", "e_R_rmse"]
summary = tables.means(res.summary, metrics)
(summary.filter(like="time") * 1e3).add_suffix(" [ms]").round(3)

# %%
fig, ax = plt.subplots(figsize=(7, 3.8), layout="constrained")
plots.plot_controller_time(ax, res.steps)
ax.set_title("controller wall time per step")
plt.show()

# %%
# The ratio the paper reports, NMPC time over GMPC time, and the spread (p95 / median):

med = summary["controller_time_median_s"]
ratios = pd.DataFrame({
    "NMPC / GMPC (median)": [med["NMPC 50 Hz"] / med["GMPC 50 Hz"],
                             med["NMPC 5 Hz"] / med["GMPC 5 Hz"]],
}, index=["50 Hz", "5 Hz"])
ratios["GMPC p95/median"] = [summary.loc[f"GMPC {r}", "controller_time_p95_s"]
                             / med[f"GMPC {r}"] for r in ratios.index]
ratios["NMPC p95/median"] = [summary.loc[f"NMPC {r}", "controller_time_p95_s"]
                             / med[f"NMPC {r}"] for r in ratios.index]
ratios.round(2)

# %%
pd.DataFrame(res.claims)[["text", "lhs_value", "op", "rhs_value", "holds"]]

# %%
# **Verdict.** Reproduced and exceeded: with the QP built once, GMPC's controller call is
# more than an order of magnitude faster than the Euler NMPC with IPOPT (the paper: 1.5×;
# the ratio measured here is printed above). The full statement — benchmark ratios,
# our rebuild-every-step ``official`` mode and the official code's own ratio on this
# stack — is in :ref:`fig9-statement`.
# Its absolute spread is correspondingly smaller; the relative spread (p95 / median) is
# similar for both on this machine.
