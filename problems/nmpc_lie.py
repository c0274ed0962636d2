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
