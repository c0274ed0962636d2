"""GMPC: the convex error-state MPC of the paper (section III-B), three linearizations.

State ``ψ = Log(X_d⁻¹ X)``, stage parameters ``p = [ζ_d (3), u_d (2)]``, continuous
linearized error dynamics ``ψ̇ = A ψ + B u + c`` with ``B = C``, ``c = -ζ_d`` and, by scheme:

* ``improved`` (paper eqs. 17-18): ``A = adm(ζ_d) = -ad(ζ_d)``
  ``= [[0, ω_d, -v_yd], [-ω_d, 0, v_xd], [0, 0, 0]]``;
* ``naive`` (paper eq. 16): drops ``ψ^ζ^`` and keeps ``-ζ_d^ψ^``, which is not in se(2):
  with ``ψ = (ρ, φ)``, ``-ζ_d^ψ^ = [[ω_d φ I, -ω_d J ρ], [0, 0]]`` (``J`` the rotation by
  +90°). Its orthogonal (Frobenius) projection onto se(2) keeps the translation column
  ``-ω_d J ρ`` and the skew part of the rotation block ``+ω_d φ I``, which is zero, so
  ``A = [[0, ω_d, 0], [-ω_d, 0, 0], [0, 0, 0]]``: the heading error no longer drives
  the position error (derivation: docs theory page "Linearization");
* ``naive-code`` (the official code): ``A = -hat(ζ_d) = [[0, ω_d, -v_xd], [-ω_d, 0, -v_yd],
  [0, 0, 0]]``.

Residuals ``r_x = ψ`` and ``r_u = u - u_d``: cost ``ψᵀQψ + (u - u_d)ᵀR(u - u_d)``, terminal
``ψᵀQ_fψ``. Discretized by :func:`problems.base.integrate` (``euler`` as in the paper,
``rk4``, or exact ``zoh``, which equals ``Ad(Exp(-ζ_d dt)) ψ + dt Jr(ζ_d dt)(C u - ζ_d)``
for the improved scheme).

The signs of the naive projection, checked against the code:

>>> import numpy as np
>>> from gmpc.lie import se2
>>> zeta_d, psi = np.array([0.15, 0.0, 0.2]), np.array([0.03, -0.02, 0.1])
>>> M = -se2.hat(zeta_d) @ se2.hat(psi)                     # the term eq. 16 keeps
>>> J = np.array([[0.0, -1.0], [1.0, 0.0]])
>>> bool(np.allclose(M[:2, 2], -zeta_d[2] * J @ psi[:2]))    # translation column -ω_d J ρ
True
>>> bool(np.allclose(M[:2, :2], +zeta_d[2] * psi[2] * np.eye(2)))  # rotation block +ω_d φ I
True
>>> bool(np.allclose(a_matrix(zeta_d, "naive") @ psi, [*M[:2, 2], 0.0]))  # A ψ = Π(M)
True
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, ClassVar

import casadi as ca
import numpy as np

from gmpc.lie import _ops, se2
from gmpc.ocp import StageModel
from gmpc.references import C
from problems.base import Formulation, integrate, register

if TYPE_CHECKING:
    from gmpc.references import Reference
    from gmpc.spec import Spec

__all__ = ["GMPC", "a_matrix", "exact_step"]


def exact_step(psi: ca.SX, u: ca.SX, zeta_d: ca.SX, dt: float) -> ca.SX:
    """The exact discrete error dynamics ``Log(Exp(-ζ_d dt) Exp(ψ) Exp(C u dt))`` (SX).

    What GMPC linearizes (about ``ψ = 0``); the Lie-group NMPC's model, and what GMPC's
    geometric constraints are corrected with (:meth:`GMPC.exact_model`).
    """
    step = ca.mtimes(ca.mtimes(se2.exp(-zeta_d * dt), se2.exp(psi)),
                     se2.exp(ca.mtimes(ca.DM(C), u) * dt))
    return se2.log(step)


def a_matrix(zeta_d: ca.SX, scheme: str) -> ca.SX:
    """Continuous-time ``A(ζ_d)`` of a linearization scheme (CasADi or numpy 3-vector)."""
    if scheme == "improved":
        return se2.adm(zeta_d)
    if scheme == "naive":  # adm of the rotational part only: (0, 0, ω_d)
        o = _ops.ops_for(zeta_d, role="tangent")
        _, _, w = o.tangent(zeta_d)
        return se2.adm(o.vec([0.0 * w, 0.0 * w, w]))
    if scheme == "naive-code":
        return -se2.hat(zeta_d)
    raise ValueError(scheme)


@register
class GMPC(Formulation):
    """Geometric MPC: linearized error dynamics in se(2), a convex QP."""

    name = "gmpc"
    schemes: ClassVar[tuple[str, ...]] = ("improved", "naive", "naive-code")
    integrators: ClassVar[tuple[str, ...]] = ("euler", "zoh", "rk4")
    convex = True
    default_Q = (20000.0, 20000.0, 2000.0)
    default_R = (0.3, 0.3)
    summary = "convex error-state MPC on se(2) (paper eqs. 16-18)"
    capabilities = frozenset({"geometry", "linearized"})

    def relative_pose(self, x: ca.SX, ref: ca.SX) -> tuple[ca.SX, ca.SX]:
        """``Ψ = Exp(ψ)``: ``t = V(ψ_θ) ψ_ρ``, ``φ = ψ_θ`` (the reference pose is not needed)."""
        return se2.exp(x)[:2, 2], x[2]

    def model(self, spec: Spec) -> StageModel:  # noqa: D102
        psi, u, p = ca.SX.sym("psi", 3), ca.SX.sym("u", 2), ca.SX.sym("p", 5)
        zeta_d, u_d = p[:3], p[3:]
        scheme, integrator = self.scheme_and_integrator(spec)
        A = a_matrix(zeta_d, scheme)
        Cm = ca.DM(C)

        def rhs(x, uu, _p):
            return ca.mtimes(A, x) + ca.mtimes(Cm, uu) - zeta_d

        f = integrate(rhs, psi, u, p, spec.dt, integrator)
        return StageModel(
            x=psi, u=u, p=p, f=f, r_x=psi, r_u=u - u_d,
            state_names=("psi_x", "psi_y", "psi_theta"),
            param_names=("vx_d", "vy_d", "omega_d", "mu_d", "omega_d_in"),
        )

    def exact_model(self, spec: Spec) -> StageModel | None:
        """The exact error dynamics (:func:`exact_step`) on :meth:`model`'s variables.

        GMPC's obstacle and corridor half-planes are evaluated along its rollout
        (:class:`gmpc.kinds.linearization.LinearizationUpdate`).
        """
        m = self.model(spec)
        return dataclasses.replace(m, f=exact_step(m.x, m.u, m.p[:3], spec.dt))

    def initial_state(self, pose: np.ndarray, ref_pose: np.ndarray | None,  # noqa: D102
                      ref_pose_inv: np.ndarray | None = None) -> np.ndarray:
        if ref_pose_inv is None:
            if ref_pose is None:
                raise ValueError("initial_state needs ref_pose or ref_pose_inv")
            ref_pose_inv = se2.inverse(ref_pose)
        inv = ref_pose_inv
        return se2.log(inv @ pose)

    def reference_params(self, reference: Reference) -> np.ndarray:  # noqa: D102
        u = np.vstack([reference.u_d, reference.u_d[-1:]])
        return np.hstack([u @ C.T, u])
