"""The official code's pattern, for honest comparisons: rebuild a CasADi Opti every step.

:class:`OptiRebuildProblem` takes the same :class:`~gmpc.ocp.OCP` as
the other backends (the formulation is still written once) but, like the paper's official
scripts, creates a fresh ``casadi.Opti`` problem — variables, constraints, cost, solver —
inside every :meth:`solve`. Benchmarks label it ``mode="official"``; it is the thing the
built-once backends are measured against.
"""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np

from gmpc.backends.base import CompiledProblem, SolveResult
from gmpc.backends.casadi_backend import quiet_stdout
from gmpc.backends.terms import TermFunctions
from gmpc.ocp import OCP
from gmpc.status import Status, from_casadi

__all__ = ["OptiRebuildProblem"]


class OptiRebuildProblem(CompiledProblem):
    """Rebuild-per-step Opti problem (qpOASES for QPs, IPOPT for NLPs, as the official code).

    Any OCP: the objective and the constraint rows come from the same
    :class:`~gmpc.backends.terms.TermFunctions` as the built-once backends.
    """

    backend = "casadi-opti-rebuild"

    def __init__(self, ocp: OCP, solver: str, options: dict[str, Any]) -> None:
        super().__init__(ocp, solver, options)
        self.convex = ocp.is_qp
        self.terms = TermFunctions(ocp)
        self.build_time_s = 0.0  # everything happens per step

    def solve(self, x_init: np.ndarray, params: np.ndarray, guess: SolveResult | None = None,
              u_prev: np.ndarray | None = None) -> SolveResult:
        """Build and solve a new Opti problem (the official per-step pattern)."""
        t0 = time.perf_counter()
        N, nx, nu = self.horizon, self.nx, self.nu
        F = self.model.functions()["f"]
        opti = ca.Opti("conic") if self.convex else ca.Opti()
        X = opti.variable(nx, N + 1)
        U = opti.variable(nu, N)
        x0 = opti.parameter(nx)
        Pp = opti.parameter(self.np, N + 1)
        up = opti.parameter(nu)
        opti.set_value(x0, x_init)
        opti.set_value(Pp, params.T)
        opti.set_value(up, self._u_prev(u_prev))
        opti.subject_to(X[:, 0] == x0)
        xs = [X[:, k] for k in range(N + 1)]
        us = [U[:, k] for k in range(N)]
        J = ca.MX(0)
        for k in range(N):
            opti.subject_to(X[:, k + 1] == F(X[:, k], U[:, k], Pp[:, k]))
            opti.subject_to(opti.bounded(self.u_min, U[:, k], self.u_max))
            J += self.terms.stage_cost(k, xs[k], us[k], Pp[:, k], us[k - 1] if k else up)
        J += self.terms.terminal_cost(xs[N], Pp[:, N])
        rows = self.terms.constraint_rows(xs, us, Pp, up,
                                          lambda n, _k: opti.variable(int(n)))
        for g, lo, hi in zip(rows.g, rows.lb, rows.ub, strict=True):
            opti.subject_to(opti.bounded(lo, g, hi))
        for b in rows.slacks:
            opti.subject_to(b.sym >= 0)
        opti.minimize(J + self.terms.slack_penalty(rows.slacks))
        if guess is not None:
            opti.set_initial(X, guess.x.T)
            opti.set_initial(U, guess.u.T)
        if self.convex:
            opti.solver("qpoases", {"printLevel": "none", "print_time": False,
                                    "error_on_fail": False})
        else:
            opti.solver("ipopt", {"print_time": False, "error_on_fail": False},
                        {"print_level": 0, "sb": "yes"})
        try:
            with quiet_stdout():
                sol = opti.solve()
            stats = sol.stats()
            status = from_casadi(stats)
            u, x = np.array(sol.value(U)).reshape(nu, N).T, np.array(sol.value(X)).reshape(
                nx, N + 1).T
            cost = float(sol.value(opti.f))
        except RuntimeError as exc:
            return SolveResult(Status.ERROR, np.full((N, nu), np.nan),
                               np.full((N + 1, nx), np.nan), float("nan"),
                               time.perf_counter() - t0, native_status=str(exc)[:200])
        return SolveResult(status=status, u=u, x=x, cost=cost,
                           wall_time_s=time.perf_counter() - t0,
                           solver_time_s=float(stats.get("t_wall_total", np.nan)),
                           iterations=int(stats.get("iter_count", -1) or -1),
                           native_status=str(stats.get("return_status", "")))
