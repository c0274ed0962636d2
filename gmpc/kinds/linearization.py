r"""Linearization data of a convex formulation's geometric constraints, per step.

A convex formulation (GMPC) expands each geometric constraint about a linearization point
``x̄_k`` (:func:`gmpc.kinds.terms.linear`); the controller writes ``x̄_k`` and the model's
rollout ``x̃_k`` of the same guess into the stage parameters each step
(:class:`LinearizationUpdate`). The error of the position's expansion is bounded in
:func:`position_linearization_bound`.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from gmpc.kinds.terms import Layout
from gmpc.ocp import StageModel

__all__ = ["rollout_function", "LinearizationUpdate", "position_linearization_bound"]


def rollout_function(model: StageModel, exact: StageModel, horizon: int,
                     initial: Any = None) -> ca.Function:
    """``(x₀, U, P) → (X̄, X̃)``: a guess rolled out on the exact dynamics and on the model.

    Args:
        model: The convex formulation's (affine) stage model, ``np0`` parameters.
        exact: The exact dynamics on the same variables and parameters.
        horizon: ``N``.
        initial: ``(pose, ref_pose_inv) → x₀`` on CasADi 3x3 matrices (the formulation's
            :meth:`initial_state`), or ``None``.

    Returns:
        A CasADi function of ``x₀`` ``(nx,)`` — or, with ``initial``, of the measured pose
        and the reference pose's inverse (3x3 each, given row-major) and the states that
        follow the formulation's (input lag) — then ``U`` ``(nu, N)``, ``P`` ``(np0, N)``,
        giving ``X̄`` and ``X̃`` ``(nx, N + 1)`` (column 0 is ``x₀`` in both).
    """
    x0 = ca.SX.sym("x0", model.nx)
    args = [x0]
    if initial is not None:
        pose, inv = ca.SX.sym("pose", 3, 3), ca.SX.sym("ref_inv", 3, 3)
        psi0 = initial(pose.T, inv.T)  # a row-major buffer is the transpose, column-major
        extra = ca.SX.sym("extra", model.nx - psi0.numel())
        x0, args = ca.vertcat(psi0, extra), [pose, inv, extra]
    U = ca.SX.sym("U", model.nu, horizon)
    P = ca.SX.sym("P", model.np, horizon)
    f_lin = ca.Function("f_lin", [model.x, model.u, model.p], [model.f])
    f_ex = ca.Function("f_exact", [exact.x, exact.u, exact.p], [exact.f])
    xb, xl = [x0], [x0]
    for k in range(horizon):
        xb.append(f_ex(xb[-1], U[:, k], P[:, k]))
        xl.append(f_lin(xl[-1], U[:, k], P[:, k]))
    return ca.Function("constraint_rollout", [*args, U, P],
                       [ca.horzcat(*xb), ca.horzcat(*xl)])


class LinearizationUpdate:
    r"""Writes the linearization data ``(x̄_k, x̃_k)`` of a window from a guess.

    With a :func:`rollout_function` (GMPC: its exact error dynamics,
    :meth:`problems.base.Formulation.exact_model`), the guess ``Ū`` — the last successful
    plan shifted to this step, tail repeated, or the reference inputs when there is
    none — is rolled out from the measured ``x₀`` on the exact dynamics (``x̄_k``, where
    the constraint is expanded and the half-plane's normal taken) and on the model
    (``x̃_k``). The QP's constraint at stage ``k`` is then
    ``g(x̄_k) + ∇g(x̄_k)(x_k - x̃_k)``: exact at the guess, first order in the change
    ``U - Ū`` with the model's sensitivities (the exact model's error is corrected,
    only its sensitivities are approximated).

    Without one (or without ``x₀``), ``x̄_k = x̃_k = x_{k+1}`` of the last successful
    prediction (shifted, the last state repeated), or the reference (``0``) when there
    is none. The next-stage copy a CBF reads is shifted once more.

    Args:
        layout: The parameter layout (``layout.linearize`` must be true).
        rollout: The rollout function, or ``None``.
    """

    def __init__(self, layout: Layout, rollout: ca.Function | None = None) -> None:
        self.layout = layout
        self.rollout = rollout
        if rollout is not None:  # zero-copy calls on bound arrays (no numpy -> DM conversion)
            n_in = rollout.n_in()
            self._from_pose = n_in == 5
            N = rollout.size2_in(n_in - 2)
            self._x0 = np.zeros(rollout.size1_in(0) if not self._from_pose else 0)
            self._pose, self._inv = np.zeros((3, 3)), np.zeros((3, 3))
            self._extra = np.zeros(rollout.size1_in(2) if self._from_pose else 0)
            self._U = np.zeros((N, rollout.size1_in(n_in - 2)))
            self._P = np.zeros((N, rollout.size1_in(n_in - 1)))
            nx0 = rollout.size1_out(0)
            self._xb, self._xl = np.zeros((N + 1, nx0)), np.zeros((N + 1, nx0))
            self._buf, self._eval = rollout.buffer()
            ins = ((self._pose, self._inv, self._extra) if self._from_pose else (self._x0,))
            for i, a in enumerate((*ins, self._U, self._P)):
                self._buf.set_arg(i, memoryview(a))  # type: ignore[call-arg,arg-type]
            for i, a in enumerate((self._xb, self._xl)):
                self._buf.set_res(i, memoryview(a))  # type: ignore[call-arg,arg-type]
        o = layout.offsets()
        self.cols = slice(o["xbar"], o["xbar"] + layout.nx)
        self.lin_cols = slice(o["xlin"], o["xlin"] + layout.nx)
        self.next_cols = self.next_lin_cols = None
        if layout.cbf:
            n = layout.offsets(True)
            self.next_cols = slice(n["xbar"], n["xbar"] + layout.nx)
            self.next_lin_cols = slice(n["xlin"], n["xlin"] + layout.nx)

    def __call__(self, params: np.ndarray, x_pred: np.ndarray | None,
                 x0: Any = None, u_guess: np.ndarray | None = None) -> np.ndarray:
        """A copy of the window ``params`` ``(N + 1, np)`` with ``x̄`` and ``x̃`` filled.

        Args:
            params: The stage parameters of the window.
            x_pred: The last successful predicted states ``(N + 1, nx')`` (``nx' >= nx``)
                or ``None`` (cold: the reference); used without a rollout.
            x0: The initial state ``(nx',)`` of this step (with any input-lag states), or,
                for a rollout built with ``initial``, ``(pose, ref_pose_inv, extra)``
                (3x3, 3x3, the input-lag states).
            u_guess: The guess ``Ū`` ``(N, nu)`` for the rollout.
        """
        out = params.copy()
        nx = self.layout.nx
        if self.rollout is not None and x0 is not None and u_guess is not None:
            # column-major (nx, N + 1) outputs are row-major (N + 1, nx) arrays
            if self._from_pose:
                self._pose[:], self._inv[:], self._extra[:] = x0
            else:
                self._x0[:] = x0
            self._U[:] = u_guess
            self._P[:] = params[:len(self._P), :self.layout.np0]
            self._eval()
            out[:, self.cols] = self._xb[:, :nx]
            out[:, self.lin_cols] = self._xl[:, :nx]
        elif x_pred is None:
            out[:, self.cols] = 0.0
            out[:, self.lin_cols] = 0.0
        else:
            out[:-1, self.cols] = x_pred[1:, :nx]
            out[-1, self.cols] = x_pred[-1, :nx]
            out[:, self.lin_cols] = out[:, self.cols]
        if self.next_cols is not None and self.next_lin_cols is not None:
            for here, nxt in ((self.cols, self.next_cols), (self.lin_cols, self.next_lin_cols)):
                out[:-1, nxt] = out[1:, here]
                out[-1, nxt] = out[-1, here]
        return out


def position_linearization_bound(psi: Any, psi_bar: Any) -> float:
    r"""Bound on ``‖t(ψ) - t̄ - T̄(ψ - ψ̄)‖`` (m), ``t(ψ) = V(ψ_θ) ψ_ρ`` (SE(2) Log's translation).

    ``t(ψ)`` is the translation of ``Exp(ψ)``; in complex form ``t = ρ ∫₀¹ e^{isφ} ds``, so
    ``|∂²t/∂φ²| ≤ |ρ|/3``, ``|∂²t/∂φ∂ρ| ≤ 1/2`` and ``∂²t/∂ρ² = 0``. Taylor's theorem on the
    segment from ``ψ̄`` to ``ψ`` gives

    .. math::

        \|t(\psi) - \bar t - \bar T (\psi - \bar\psi)\|
        \le \tfrac{1}{6} \max(|\rho|, |\bar\rho|)\, \delta\phi^2
        + \tfrac{1}{2} |\delta\phi|\, \|\delta\rho\|.

    Args:
        psi: ``(3,)`` state.
        psi_bar: ``(3,)`` linearization point.

    Example:
        >>> round(position_linearization_bound([0.1, 0.0, 0.4], [0.0, 0.0, 0.0]), 4)
        0.0227

    """
    a, b = np.asarray(psi, dtype=float), np.asarray(psi_bar, dtype=float)
    dphi = abs(a[2] - b[2])
    drho = float(np.linalg.norm(a[:2] - b[:2]))
    rho = max(float(np.linalg.norm(a[:2])), float(np.linalg.norm(b[:2])))
    return float(rho * dphi ** 2 / 6.0 + 0.5 * dphi * drho)
