"""
A first tracking run
====================

Track a circle with GMPC on the exact kinematic model of a Turtlebot 3: build a reference,
a controller from a :class:`~gmpc.spec.Spec`, a plant, run the closed loop and look at the
:class:`~gmpc.record.RunRecord`.
"""

# %%
# The reference
# -------------
# A circle of constant input :math:`u_d = (\mu, \omega) = (0.15\ \text{m/s},
# 0.15\ \text{rad/s})` sampled at 50 Hz, integrated on SE(2) from the origin
# (:func:`gmpc.references.circle`). 500 steps are 10 s.

import matplotlib.pyplot as plt
import numpy as np

from gmpc import KinematicPlant, Spec, closed_loop
from gmpc.controllers import MPC
from gmpc.references import circle

ref = circle(mu=0.15, omega=0.15, dt=0.02, steps=500)
print(ref.steps, "steps of", ref.dt, "s; first poses (x, y, θ):")
print(ref.xytheta[:3])

# %%
# The controller
# --------------
# A :class:`~gmpc.spec.Spec` is a frozen dataclass naming everything that defines the
# controller. The defaults are GMPC with the improved linearization, Euler discretization,
# horizon 10, the official code's weights and the Turtlebot 3 input limits.
# :meth:`~gmpc.spec.Spec.resolved` shows the concrete values a controller uses.

spec = Spec()
print(spec.resolved())

# %%
# :class:`~gmpc.controllers.mpc.MPC` builds the QP once; every step only updates its
# parameters (the measured error and the reference window).

mpc = MPC(spec, ref)
print(f"{mpc.name}: {mpc.spec.backend}/{mpc.spec.solver}, built in {mpc.build_time_s:.3f} s")

# %%
# The closed loop
# ---------------
# The plant integrates the unicycle exactly, :math:`X \leftarrow X\,\mathrm{Exp}(Cu\,\Delta t)`,
# after saturating the input to the robot's limits. Start 6 cm behind and beside the
# reference, as in the paper's Fig. 5.

plant = KinematicPlant("turtlebot3")
run = closed_loop(mpc, plant, ref, start=(-0.06, -0.06, 0.0))
summary = run.summary()
print({k: summary[k] for k in ("e_p_rmse", "e_p_ss", "e_R_ss", "controller_time_median_s",
                               "failures")})

# %%
# The record as a table
# ---------------------
# :meth:`~gmpc.record.RunRecord.to_frame` gives one row per control step, with the pose,
# the reference, the inputs, the errors :math:`e_p` (m) and :math:`e_R` (rad), the solver
# status and timing.

df = run.to_frame()
df[["t", "x", "y", "theta", "mu", "omega", "e_p", "e_R", "status", "controller_time_s"]].head()

# %%
# Plots
# -----

fig, axes = plt.subplots(1, 3, figsize=(11, 3.4), layout="constrained")
ax = axes[0]
ax.plot(df.x_ref, df.y_ref, "k--", lw=1, label="reference")
ax.plot(df.x, df.y, lw=1.5, label="GMPC")
ax.set(xlabel="x [m]", ylabel="y [m]", aspect="equal", title="path")
ax.legend(loc="upper left")
axes[1].semilogy(df.t, np.maximum(df.e_p, 1e-12))
axes[1].set(xlabel="t [s]", ylabel="$e_p$ [m]", title="position error")
axes[2].plot(df.t, df.mu, label=r"$\mu$ [m/s]")
axes[2].plot(df.t, df.omega, label=r"$\omega$ [rad/s]")
axes[2].axhline(0.22, color="grey", lw=0.8, ls=":")
axes[2].set(xlabel="t [s]", title="inputs (limit 0.22 m/s dotted)")
axes[2].legend()
plt.show()

# %%
# The position error converges to the solver tolerance: on the exact kinematic plant the
# improved linearization leaves no steady-state error. Save a run with
# :meth:`~gmpc.record.RunRecord.save` (``steps.csv``, ``summary.json``, ``meta.json``) and
# reload it with :meth:`~gmpc.record.RunRecord.load`.
