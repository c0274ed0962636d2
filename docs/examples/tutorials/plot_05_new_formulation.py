"""
Writing a new formulation
=========================

A formulation is one small class: a symbolic stage model (CasADi SX) plus two maps from
measured data to its parameters. Everything else — transcription, the solvers, warm starts,
fallbacks, the closed loop, the tables — comes from the library.

As an example we write a GMPC variant that derives its linear model *automatically*: it
differentiates the exact Lie-group step of :mod:`problems.nmpc_lie`,

.. math::

   \\psi_{k+1} = \\mathrm{Log}\\big(\\mathrm{Exp}(-\\zeta_d\\Delta t)\\,\\mathrm{Exp}(\\psi_k)\\,
   \\mathrm{Exp}(Cu_k\\Delta t)\\big),

with CasADi at the reference :math:`(\\psi, u) = (0, u_d)` and uses the tangent model as
its dynamics. :ref:`theory-nmpc` shows that this must reproduce the improved scheme with
exact zero-order hold, :math:`\\psi_{k+1} = \\mathrm{Ad}(\\mathrm{Exp}(-\\zeta_d\\Delta t))
\\psi_k + \\Delta t\\,J_r(\\zeta_d\\Delta t)\\,C(u_k - u_d)`; the last section checks that.
"""

# %%
# The module
# ----------
# In a project this block is a file, say ``problems/gmpc_autolin.py``, imported from
# ``problems/__init__.py`` (or from your script before you build a spec). The contract is
# :class:`problems.base.Formulation`:
#
# * ``model(spec)`` returns a :class:`~problems.base.StageModel`: the state, input and
#   stage-parameter symbols, the discrete dynamics ``f(x, u, p)`` and the residuals
#   ``r_x(x, p)`` (weighted by ``Q``) and ``r_u(u, p)`` (weighted by ``R``);
# * ``initial_state(pose, ref_pose, ref_pose_inv=None)`` maps the measured pose to ``x_init``
#   (the controller passes the precomputed inverse of the reference pose);
# * ``reference_params(reference)`` gives the stage parameters of every reference step.

import casadi as ca
import numpy as np

import problems
from gmpc.lie import se2
from gmpc.references import C, Reference
from gmpc.spec import Spec
from problems.base import Formulation, StageModel, register

NAME = "gmpc_tutorial"


class AutoLinearizedGMPC(Formulation):
    """GMPC whose affine model is the CasADi Jacobian of the exact SE(2) error step."""

    name = NAME
    schemes = ("tangent",)
    integrators = ("exact",)
    convex = True
    default_Q = (20000.0, 20000.0, 2000.0)
    default_R = (0.3, 0.3)
    summary = "tangent model of the exact SE(2) error step at the reference (tutorial)"

    def model(self, spec: Spec) -> StageModel:
        psi, u, p = ca.SX.sym("psi", 3), ca.SX.sym("u", 2), ca.SX.sym("p", 5)
        zeta_d, u_d = p[:3], p[3:]
        step = se2.log(se2.exp(-zeta_d * spec.dt) @ se2.exp(psi)
                       @ se2.exp(ca.mtimes(ca.DM(C), u) * spec.dt))
        at_ref = {"x": ca.vertcat(psi, u), "x0": ca.vertcat(ca.DM.zeros(3), u_d)}

        def at_reference(expr: ca.SX) -> ca.SX:
            return ca.substitute(expr, at_ref["x"], at_ref["x0"])

        f0 = at_reference(step)
        A = at_reference(ca.jacobian(step, psi))
        B = at_reference(ca.jacobian(step, u))
        f = f0 + ca.mtimes(A, psi) + ca.mtimes(B, u - u_d)  # affine in (psi, u)
        return StageModel(
            x=psi, u=u, p=p, f=f, r_x=psi, r_u=u - u_d,
            state_names=("psi_x", "psi_y", "psi_theta"),
            param_names=("vx_d", "vy_d", "omega_d", "mu_d", "omega_d_in"),
        )

    def initial_state(self, pose: np.ndarray, ref_pose: np.ndarray,
                      ref_pose_inv: np.ndarray | None = None) -> np.ndarray:
        inv = se2.inverse(ref_pose) if ref_pose_inv is None else ref_pose_inv
        return se2.log(inv @ pose)

    def reference_params(self, reference: Reference) -> np.ndarray:
        u = np.vstack([reference.u_d, reference.u_d[-1:]])  # pad the terminal stage
        return np.hstack([u @ C.T, u])


# %%
# Registering it
# --------------
# :func:`problems.base.register` (normally used as a class decorator) adds the class to
# the registry under its ``name`` and refuses a duplicate name. The documentation build may
# execute this script more than once in one process, so we check the registry first.

if NAME not in problems.FORMULATIONS:
    register(AutoLinearizedGMPC)
print(problems.names())

# %%
# Using it
# --------
# From here on it is a formulation like any other: a spec names it, the spec validation
# knows its schemes and that it is a convex QP (so QP solvers and the CVXPY backend are
# allowed), and :func:`~gmpc.controllers.make_controller` builds it by name.

import pandas as pd  # noqa: E402

from gmpc import KinematicPlant, closed_loop  # noqa: E402
from gmpc.controllers import make_controller  # noqa: E402
from gmpc.references import circle  # noqa: E402

spec = Spec(formulation=NAME)
print(spec.resolved().scheme, spec.resolved().integrator, spec.resolved().solver)
model = problems.get(NAME).model(spec.resolved())
print("convex QP:", model.nonlinearity() is None)

ref = circle(mu=0.15, omega=0.15, dt=0.02, steps=500)
start = (-0.06, -0.06, 0.0)
specs = {
    NAME: spec,
    f"{NAME} (cvxpy)": Spec(formulation=NAME, backend="cvxpy"),
    "gmpc improved/zoh": Spec(scheme="improved", integrator="zoh"),
    "gmpc improved/euler": Spec(scheme="improved", integrator="euler"),
    "nmpc_lie": Spec(formulation="nmpc_lie"),
}
runs = {label: closed_loop(make_controller(s.formulation, ref, s), KinematicPlant("turtlebot3"),
                           ref, start=start)
        for label, s in specs.items()}
pd.DataFrame({label: r.summary() for label, r in runs.items()}).T[
    ["e_p_rmse", "e_p_ss", "e_R_rmse", "solve_time_median_s"]]

# %%
# The check
# ---------
# The automatically derived model equals the hand-derived improved/ZOH model to rounding,
# step for step, so the closed loops coincide; the Euler-discretized improved scheme (the
# paper's) differs from both by :math:`O(\Delta t^2)` per step.

pose_diff = pd.Series({label: np.abs(r.pose - runs["gmpc improved/zoh"].pose).max()
                       for label, r in runs.items()}, name="max |pose - pose(gmpc zoh)|")
pose_diff

# %%
assert pose_diff[NAME] < 1e-8 and pose_diff[f"{NAME} (cvxpy)"] < 1e-5

import matplotlib.pyplot as plt  # noqa: E402

fig, ax = plt.subplots(figsize=(6, 3.4), layout="constrained")
for label, r in runs.items():
    ax.semilogy(r.t, np.maximum(r.e_p, 1e-10), label=label,
                ls="--" if label.startswith(NAME) else "-")
ax.set(xlabel="t [s]", ylabel="$e_p$ [m]", title="a new formulation beside the built-in ones")
ax.legend(fontsize=8)
plt.show()

# %%
# What to add next: a test. The registry drives the conformance tests of the package, and
# the checks above (finiteness, agreement with a known formulation, a closed-loop error
# bound) are the ones to write for a new formulation.
