"""
Writing a new formulation
=========================

A formulation is one small class: a symbolic stage model (CasADi SX) plus two maps from
measured data to its parameters. Everything else — transcription, the solvers, warm starts,
fallbacks, the closed loop, the tables — comes from the library. The last part of this page
adds cost terms and constraints to a problem, in a script and in a formulation.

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
# * ``model(spec)`` returns a :class:`~gmpc.ocp.StageModel`: the state, input and
#   stage-parameter symbols, the discrete dynamics ``f(x, u, p)`` and the residuals
#   ``r_x(x, p)`` (weighted by ``Q``) and ``r_u(u, p)`` (weighted by ``R``);
# * ``initial_state(pose, ref_pose, ref_pose_inv=None)`` maps the measured pose to ``x_init``
#   (the controller passes the precomputed inverse of the reference pose);
# * ``reference_params(reference)`` gives the stage parameters of every reference step.

import casadi as ca
import numpy as np

import problems
from gmpc.lie import se2
from gmpc.ocp import StageModel
from gmpc.references import C, Reference
from gmpc.spec import Spec
from problems.base import Formulation, register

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
    ["e_p_rmse", "e_p_ss", "e_R_rmse", "controller_time_median_s"]]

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

# %%
# Adding a cost term or constraint
# --------------------------------
# A formulation writes the *dynamics*; the problem around them is data, an
# :class:`~gmpc.ocp.OCP`: the stage model, the horizon, a tuple of cost terms and a tuple of
# constraints. :func:`gmpc.compile.ocp_of` gives the one a spec describes, and
# :meth:`~gmpc.ocp.OCP.add` appends terms. Every backend compiles the result — the CasADi
# condensed QP (the new quadratic terms are differentiated once at build time, affine
# constraints condensed), multiple shooting, the fused one-call step, CVXPY — so nothing in a
# backend changes.

from gmpc import MPC  # noqa: E402
from gmpc.backends import compile_ocp  # noqa: E402
from gmpc.compile import ocp_of  # noqa: E402
from gmpc.errors import NotConvexError  # noqa: E402
from gmpc.ocp import InputRateCost, PathConstraint, Soft  # noqa: E402

gspec = Spec(formulation="gmpc")
base = ocp_of(gspec)
print("costs:", [t.name for t in base.costs], "constraints:", [c.name for c in base.constraints])
m = base.model  # the symbols the terms are written in: m.x = psi, m.u = (mu, omega), m.p

# a cost on the increments of omega (Δu_k = u_k - u_{k-1}, u_{-1} = the last applied input),
# and a heading band |psi_theta| <= 0.1 rad, soft: the robot starts outside it
smooth = base.add(InputRateCost(weight=[0.0, 20.0]))
banded = smooth.add(PathConstraint("heading_band", m.x[2], lb=-0.1, ub=0.1, soft=Soft()))

ref2 = circle(mu=0.15, omega=0.2, dt=0.02, steps=300)
start2 = (-0.05, -0.05, -0.4)
variants = {"plain": (gspec, base), "Δω cost": (gspec, smooth), "Δω cost + band": (gspec, banded),
            "Δω cost + band (cvxpy)": (Spec(backend="cvxpy"), banded)}
runs2 = {label: closed_loop(MPC(s, ref2, ocp=o), KinematicPlant("turtlebot3"), ref2, start=start2)
         for label, (s, o) in variants.items()}


def largest_jump(run) -> float:
    """The largest change of ω between two steps, max |ω_k - ω_{k-1}| (rad/s)."""
    return float(np.abs(np.diff(run.u[:, 1])).max())


pd.DataFrame({label: {"e_p RMSE [m]": r.summary()["e_p_rmse"], "max |Δω| [rad/s]":
                      largest_jump(r), "max e_R after 1 s [rad]": r.e_R[50:].max(),
                      "median step [ms]": 1e3 * r.summary()["controller_time_median_s"]}
              for label, r in runs2.items()}).T

# %%
# The increment cost turns the jump of ω at the start into a ramp; the band (soft, so never
# infeasible) pulls the heading in; CVXPY solves the same problem to its tolerance. A soft
# constraint reports the slack it used — here at the start, outside the band:

first = MPC(gspec, ref2, ocp=banded)
first(0, ref2.poses[0] @ se2.from_xytheta(np.array(start2)))
print("slack of heading_band over the horizon [rad]:",
      np.round(first.last_result.slack["heading_band"], 4))
assert largest_jump(runs2["Δω cost"]) < 0.5 * largest_jump(runs2["plain"])
assert np.abs(runs2["Δω cost + band"].u - runs2["Δω cost + band (cvxpy)"].u).max() < 1e-5

# %%
# The same term can belong to a formulation, so that a spec (and the CLI, experiment files,
# sweeps) selects it by name: override :meth:`~problems.base.Formulation.ocp` and append.

from problems.gmpc import GMPC  # noqa: E402

SMOOTH = "gmpc_smooth_tutorial"


class SmoothGMPC(GMPC):
    """GMPC with a cost on the increments of ω."""

    name = SMOOTH
    summary = "GMPC with a Δω cost (tutorial)"

    def ocp(self, spec: Spec):  # noqa: D102
        return super().ocp(spec).add(InputRateCost(weight=[0.0, 20.0]))


if SMOOTH not in problems.FORMULATIONS:
    register(SmoothGMPC)
by_name = closed_loop(MPC(Spec(formulation=SMOOTH), ref2), KinematicPlant("turtlebot3"), ref2,
                      start=start2)
print("same closed loop as the script's OCP:",
      float(np.abs(by_name.u - runs2["Δω cost"].u).max()))
assert np.abs(by_name.u - runs2["Δω cost"].u).max() < 1e-9

# %%
# An affine term keeps the convex QP. A nonlinear one — here a disc around the reference,
# :math:`\psi_x^2 + \psi_y^2 \le r^2` — makes the problem an NLP; QP solvers and CVXPY
# refuse it with an error that names the term, and an NLP solver takes it.

disc = base.add(PathConstraint("disc", m.x[0] ** 2 + m.x[1] ** 2, lb=0.0, ub=0.08 ** 2))
try:
    compile_ocp(disc, "casadi", "daqp")
except NotConvexError as exc:
    print(exc)
nlp = closed_loop(MPC(Spec(solver="ipopt"), ref2, ocp=disc), KinematicPlant("turtlebot3"), ref2,
                  start=start2)
print("largest position error with the disc constraint [m]:", round(float(nlp.e_p[1:].max()), 4))
