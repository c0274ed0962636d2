"""Euler-angle NMPC baseline (the paper's NMPC, after its ref. [10160857]), an NLP.

State ``q = (x, y, θ)`` with ``θ`` the measured heading wrapped to (-π, π]; unicycle
``q̇ = [μ cos θ, μ sin θ, ω]`` discretized by ``euler`` (default, as the baseline),
``rk4`` or exact ``zoh`` (circular arcs). Stage parameters ``p = [x_d, y_d, θ_d, μ_d, ω_d]``
with ``θ_d`` wrapped. Residual ``r_x = [x - x_d, y - y_d, e_θ]`` with the angle error by
scheme:

* ``raw`` (default, the official baseline): ``θ - θ_d``, a difference of wrapped angles —
  it jumps by 2π when either crosses ±π, the singularity the paper criticises;
* ``wrapped``: ``atan2(sin(θ - θ_d), cos(θ - θ_d))``, continuous except at ±π error;
* ``1-cos``: ``2 sin((θ - θ_d)/2)``, so the cost term is ``2(1 - cos(θ - θ_d))``, smooth.

``r_u = u - u_d``. The official weights put zero weight on heading (``Q = diag(200, 200, 0)``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from gmpc.kinds import obstacle as kind_obstacle
from gmpc.lie import se2
from gmpc.ocp import StageModel
from problems.base import Formulation, integrate, register

if TYPE_CHECKING:
    from gmpc.references import Reference
    from gmpc.spec import Spec

__all__ = ["EulerNMPC"]


def _unicycle(q, u, _p):
    return ca.vertcat(u[0] * ca.cos(q[2]), u[0] * ca.sin(q[2]), u[1])


def _exact_arc(q, u, dt):
    local = se2.exp(ca.vertcat(u[0] * dt, 0.0, u[1] * dt))[:2, 2]
    c, s = ca.cos(q[2]), ca.sin(q[2])
    return ca.vertcat(
        q[0] + c * local[0] - s * local[1], q[1] + s * local[0] + c * local[1], q[2] + u[1] * dt
    )


@register
class EulerNMPC(Formulation):
    """Nonlinear MPC in Euler-angle coordinates."""

    name = "nmpc_euler"
    schemes = ("raw", "wrapped", "1-cos")
    integrators = ("euler", "rk4", "zoh")
    convex = False
    default_Q = (200.0, 200.0, 0.0)
    default_R = (0.8, 0.8)
    summary = "NLP on (x, y, θ) with an Euler-integrated unicycle (the paper's NMPC baseline)"
    capabilities = frozenset({"geometry"})
    #: The fused RTI iterates each step to a step of 5e-3 (at most 8 SQP iterations): with
    #: no heading weight, driving backwards tracks the positions as well, and two fixed
    #: Gauss-Newton iterations drift onto that branch on the butterfly (1.0e-2 m off the
    #: converged NLP's e_p RMSE, 378 of 1000 steps reversing); iterated, within 6e-5 m on
    #: Fig. 5, Fig. 6 and the butterfly (see :mod:`gmpc.backends.rti`).
    default_solver_options = {"rti": {"tol": 5e-3, "iterations": 8}}
    #: A real-time iteration's hard obstacle takes the line-of-travel branch within this
    #: distance (m) outside the keep-out at stages 1..N-1 (the state is the world pose:
    #: :func:`gmpc.kinds.obstacle.exact_obstacle`).
    line_of_travel_band = kind_obstacle.LINE_OF_TRAVEL_BAND

    def relative_pose(self, x: ca.SX, ref: ca.SX) -> tuple[ca.SX, ca.SX]:
        """``t = R_dᵀ (p - p_d)``, ``φ = wrap(θ - θ_d)``."""
        c, s = ref[2], ref[3]
        dx, dy = x[0] - ref[0], x[1] - ref[1]
        t = ca.vertcat(c * dx + s * dy, -s * dx + c * dy)
        phi = ca.atan2(c * ca.sin(x[2]) - s * ca.cos(x[2]), c * ca.cos(x[2]) + s * ca.sin(x[2]))
        return t, phi

    def model(self, spec: Spec) -> StageModel:  # noqa: D102
        q, u, p = ca.SX.sym("q", 3), ca.SX.sym("u", 2), ca.SX.sym("p", 5)
        scheme, integrator = self.scheme_and_integrator(spec)
        if integrator == "zoh":
            f = _exact_arc(q, u, spec.dt)
        else:
            f = integrate(_unicycle, q, u, p, spec.dt, integrator)
        d = q[2] - p[2]
        e_th = {
            "raw": d,
            "wrapped": ca.atan2(ca.sin(d), ca.cos(d)),
            "1-cos": 2.0 * ca.sin(0.5 * d),
        }[scheme]
        r_x = ca.vertcat(q[0] - p[0], q[1] - p[1], e_th)
        return StageModel(
            x=q, u=u, p=p, f=f, r_x=r_x, r_u=u - p[3:],
            state_names=("x", "y", "theta"),
            param_names=("x_d", "y_d", "theta_d", "mu_d", "omega_d"),
            angle_states=(2,),
        )

    def initial_state(self, pose: np.ndarray, ref_pose: np.ndarray | None,  # noqa: D102
                      ref_pose_inv: np.ndarray | None = None) -> np.ndarray:
        return se2.to_xytheta(pose)

    def reference_params(self, reference: Reference) -> np.ndarray:  # noqa: D102
        u = np.vstack([reference.u_d, reference.u_d[-1:]])
        return np.hstack([reference.xytheta, u])

    def initial_guess(self, x_init: np.ndarray, params: np.ndarray) -> np.ndarray:  # noqa: D102
        guess = params[:, :3].copy()
        th = np.unwrap(guess[:, 2])
        guess[:, 2] = th + 2 * np.pi * np.round((x_init[2] - th[0]) / (2 * np.pi))
        return guess
