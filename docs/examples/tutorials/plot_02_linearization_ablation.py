"""
Ablating the linearization scheme
=================================

A spec is data, so an ablation is ``dataclasses.replace`` on one field. Here: the
three linearization schemes of :ref:`theory-linearization` (``improved``, ``naive`` and the
official code's ``naive-code``), then the three integrators of
:ref:`theory-discretization`, everything else held fixed.
"""

# %%
import dataclasses

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from gmpc import KinematicPlant, Spec, closed_loop
from gmpc.controllers import MPC
from gmpc.references import circle

ref = circle(mu=0.15, omega=0.15, dt=0.02, steps=1000)  # 20 s
base = Spec(formulation="gmpc", scheme="improved")
start = (-0.06, -0.06, 0.0)

# %%
# One loop over the field being ablated
# -------------------------------------

runs = {}
for scheme in ("improved", "naive", "naive-code"):
    spec = dataclasses.replace(base, scheme=scheme)
    runs[scheme] = closed_loop(MPC(spec, ref), KinematicPlant("turtlebot3"), ref, start=start)

table = pd.DataFrame({name: r.summary() for name, r in runs.items()}).T
table[["e_p_rmse", "e_p_ss", "e_R_rmse", "e_R_ss", "controller_time_median_s"]]

# %%
fig, ax = plt.subplots(figsize=(6, 3.4), layout="constrained")
for name, r in runs.items():
    ax.semilogy(r.t, np.maximum(r.e_p, 1e-9), label=name)
ax.set(xlabel="t [s]", ylabel="$e_p$ [m]", title="position error by linearization scheme")
ax.legend()
plt.show()

# %%
# The improved scheme drives the error to the solver's tolerance within seconds. The two
# naive ones still keep a few centimetres after 20 s, but that is not a steady state:
# their error **decays, slowly** — the slow mode of the paper's Fig. 5, a time constant of
# 20–30 s instead of about 2 s — because their model of how the heading error moves the
# position is wrong (``naive``: not at all; ``naive-code``: along the wrong axis), so the
# heading is hardly used to correct the lateral error. The fitted exponential rate
# :math:`\lambda` of :math:`e_p \approx c\,e^{-\lambda t}` (:func:`analysis.decay.decay_rate`)
# says it in one number per scheme:

from analysis.decay import decay_rate  # noqa: E402

rates = pd.Series({name: decay_rate(r.e_p, ref.dt) for name, r in runs.items()},
                  name="e_p decay rate [1/s]")
print((1.0 / rates).round(1).rename("time constant [s]").to_dict())
ss = table["e_p_ss"]
assert ss["naive"] > 1e-2 and ss["naive-code"] > 1e-2 and ss["improved"] < 1e-2 * ss["naive"]
# decaying, not settled: a positive rate, the error at 20 s clearly below the one at 5 s,
# and the improved scheme more than 5x faster
for name in ("naive", "naive-code"):
    e = runs[name].e_p
    assert rates[name] > 0.02 and e[-1] < 0.7 * e[round(5.0 / ref.dt)], name
    assert rates["improved"] > 5 * rates[name]

# %%
# The same pattern for the integrator
# -----------------------------------
# Euler (the paper), exact zero-order hold and RK4 barely differ at 50 Hz, and ZOH and RK4
# agree to many digits (RK4 is the 4th-order Taylor polynomial of the ZOH map). At 10 Hz the
# same horizon N = 10 spans 1 s instead of 0.2 s: the predictions differ more between
# integrators, and the longer look-ahead converges faster.

rows = []
for dt in (0.02, 0.1):
    ref_dt = circle(mu=0.15, omega=0.15, dt=dt, steps=round(20 / dt))
    for integrator in ("euler", "zoh", "rk4"):
        spec = dataclasses.replace(base, integrator=integrator, dt=dt)
        r = closed_loop(MPC(spec, ref_dt), KinematicPlant("turtlebot3", dt=dt), ref_dt,
                        start=start)
        rows.append({"dt": dt, "integrator": integrator, **r.summary()})
pd.DataFrame(rows)[["dt", "integrator", "e_p_rmse", "e_p_ss", "e_R_ss"]]
