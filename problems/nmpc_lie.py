"""Lie-group NMPC: the exact discrete error dynamics on SE(2), an NLP.

``Ψ_{k+1} = Exp(-ζ_d,k dt) Ψ_k Exp(C u_k dt)`` written on ``ψ_k = Log(Ψ_k)``:
``ψ_{k+1} = Log(Exp(-ζ_d dt) Exp(ψ_k) Exp(C u_k dt))``; same cost and parameters as
:mod:`problems.gmpc`. At ``(ψ = 0, u = u_d)`` its Jacobians are ``Ad(Exp(-ζ_d dt)) =
I + adm(ζ_d) dt + O(dt²)`` and ``C dt + O(dt²)``: the improved GMPC linearization.
"""

from __future__ import annotations

import casadi as ca

from gmpc.ocp import StageModel
from problems.base import register
from problems.gmpc import GMPC, exact_step

__all__ = ["LieNMPC"]


@register
class LieNMPC(GMPC):
    """Nonlinear MPC on the exact SE(2) error dynamics."""

    name = "nmpc_lie"
    schemes = ("exact",)
    integrators = ("zoh",)
    convex = False
    capabilities = frozenset({"geometry"})  # exact constraints: no half-plane options
    default_solver = "sqpmethod"
    #: SQP-RTI's one QP per step gets the exact Hessian of the Lagrangian with its
    #: negative eigenvalues clipped (CasADi's ``convexify_strategy="eigen-clip"``): PIQP,
    #: its QP solver, is a convex solver, and on the obstacles experiment (the exact
    #: distance constraint's curvature) the unmodified Hessian is indefinite, so PIQP's
    #: answer followed the rounding: e_p after 1 s was 0.18-0.57 m over starts moved by
    #: 0, ±1e-12, ±1e-9 m (and 0.148 m at 1e-6), the robot stalling behind the first
    #: obstacle. Clipped: 0.0367 m, back below 1 cm at 14.12 s, RMSE 0.0179 m from every
    #: one of those starts (the fused RTI, Gauss-Newton: 0.0355 m, 14.36 s, 0.0182 m).
    default_solver_options = {"sqp_rti": {"convexify_strategy": "eigen-clip"}}
    summary = "NLP on the exact SE(2) error dynamics Log(Exp(-ζ_d dt) Exp(ψ) Exp(C u dt))"

    def exact_model(self, spec):  # noqa: D102
        return None  # the model is exact: the NLP takes the exact constraint

    def model(self, spec):  # noqa: D102
        psi, u, p = ca.SX.sym("psi", 3), ca.SX.sym("u", 2), ca.SX.sym("p", 5)
        zeta_d, u_d = p[:3], p[3:]
        return StageModel(
            x=psi, u=u, p=p, f=exact_step(psi, u, zeta_d, spec.dt), r_x=psi, r_u=u - u_d,
            state_names=("psi_x", "psi_y", "psi_theta"),
            param_names=("vx_d", "vy_d", "omega_d", "mu_d", "omega_d_in"),
        )
