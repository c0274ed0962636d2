"""
Learning the wheel parameters of a mismatched robot
===================================================

A Turtlebot 3 whose tyres are worn (radius 0.030 m instead of 0.033 m) and whose wheels sit
wider apart than the drawing says (0.184 m instead of 0.160 m) drives with the wrong gains:
its firmware mixes every :math:`(\\mu, \\omega)` command with the nominal values. This
tutorial learns :math:`(r, l)` from noisy data with the Q-learning route of
:mod:`gmpc.learning` (derivation: :ref:`theory-learning`) and tracks with GMPC using the
nominal, the learned and the true values.
"""

# %%
# A plant with the true wheels, commanded in wheel speeds
# -------------------------------------------------------
# The kinematic plant is built with the *true* wheels; :class:`~gmpc.learning.WheelDrive`
# commands it in wheel speeds. The learner only knows the nominal robot.

import matplotlib.pyplot as plt
import numpy as np

from gmpc import Spec, closed_loop
from gmpc.controllers import make_controller
from gmpc.learning import ErrorModel, WheelDrive, evaluate, identify_wheels, learn_wheels
from gmpc.plants import KinematicPlant
from gmpc.references import butterfly
from gmpc.robots import TURTLEBOT3

true_robot = TURTLEBOT3.with_wheels(0.030, 0.184)
drive = WheelDrive(KinematicPlant(true_robot))
model = ErrorModel.circle(v_d=0.02, omega_d=0.2, dt=0.02)  # the circle the data come from

# %%
# Q-learning from the nominal guess
# ---------------------------------
# Each iteration rolls the current policy out with Gaussian noise of 2 rad/s on the wheels,
# fits the Q-function's kernel by least squares, improves the policy, recovers :math:`B` and
# projects it onto the wheels. Two iterations of 1000 steps keep this page quick.

history = learn_wheels(drive, model, TURTLEBOT3.wheel_radius, TURTLEBOT3.track,
                       np.random.default_rng(0), iterations=2, steps=1000)
for h in history:
    e = evaluate(drive, model, h.policy)  # 299 noise-free steps from the origin
    print(f"iteration {h.iteration}: r = {h.wheel_radius:.5f} m, l = {h.track:.4f} m, "
          f"position RMSE {np.sqrt(np.mean(e**2)):.2e} m")
learned = (history[-1].wheel_radius, history[-1].track)

# %%
# The baseline on fresh data
# --------------------------
# Least squares of :math:`x^+ - A x - c = B u` on the same kind of data agrees.

from gmpc.learning import collect  # noqa: E402

data = collect(drive, model, history[-1].policy, 1000, 2.0, np.random.default_rng(1))
print("least squares: r = {:.5f} m, l = {:.4f} m".format(*identify_wheels(data, model)))

# %%
# Tracking with each parameter set
# --------------------------------
# GMPC (official weights) tracks 10 s of the Turtlebot butterfly, starting on it. The plant
# always has the true wheels; the firmware in front of it mixes GMPC's command with the
# nominal, the learned or the true values.

ref = butterfly(0.2, 0.02, 500)
controller = make_controller("gmpc", ref, Spec.preset("official", robot="turtlebot3"))
start = ref.poses[0]
wheels = {"nominal": TURTLEBOT3, "learned": TURTLEBOT3.with_wheels(*learned),
          "true": true_robot}
fig, ax = plt.subplots(figsize=(6, 3))
for name, robot in wheels.items():
    run = closed_loop(controller, WheelDrive(KinematicPlant(true_robot), model=robot), ref,
                      start=start)
    print(f"{name:8s} e_p RMSE {run.summary()['e_p_rmse']:.2e} m")
    ax.semilogy(run.t[1:], np.maximum(run.e_p[1:], 1e-16), label=name,
                ls="--" if name == "true" else "-")
ax.set_xlabel("t [s]")
ax.set_ylabel("position error e_p [m]")
ax.legend()
fig.tight_layout()
plt.show()

# %%
# With the nominal wheels the robot drives 9 % and turns 21 % slower than every command
# (the mixing equation of :ref:`theory-learning`) and GMPC, whose model assumes it does what
# it is told, keeps correcting a lag of about 0.1 mm. The learned wheels remove almost all of
# it; with the true ones GMPC's model is exact and the error stays at rounding level.
