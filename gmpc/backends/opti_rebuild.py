"""The official code's pattern, for honest comparisons: rebuild a CasADi Opti every step.

:class:`OptiRebuildProblem` takes the same symbolic :class:`~problems.base.StageModel` as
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
from gmpc.status import Status, from_casadi
from problems.base import StageModel

__all__ = ["OptiRebuildProblem"]


class OptiRebuildProblem(CompiledProblem):
    """Rebuild-per-step Opti problem (qpOASES for QPs, IPOPT for NLPs, as the official code)."""

    backend = "casadi-opti-rebuild"

    def __init__(self, model: StageModel, horizon: int, Q: np.ndarray, R: np.ndarray,
                 Qf: np.ndarray, u_min: np.ndarray, u_max: np.ndarray, solver: str,
                 options: dict[str, Any], *, convex: bool, name: str = "mpc") -> None:
        super().__init__(model, horizon, Q, R, Qf, u_min, u_max, solver, options)
        self.convex = convex
        self.build_time_s = 0.0  # everything happens per step

    def solve(self, x_init: np.ndarray, params: np.ndarray,
              guess: SolveResult | None = None) -> SolveResult:
        """Build and solve a new Opti problem (the official per-step pattern)."""
        t0 = time.perf_counter()
        N, nx, nu = self.horizon, self.nx, self.nu
        fns = self.model.functions()
        F, RX, RU = fns["f"], fns["r_x"], fns["r_u"]
        opti = ca.Opti("conic") if self.convex else ca.Opti()
        X = opti.variable(nx, N + 1)
        U = opti.variable(nu, N)
        x0 = opti.parameter(nx)
        Pp = opti.parameter(self.np, N + 1)
        opti.set_value(x0, x_init)
        opti.set_value(Pp, params.T)
        opti.subject_to(X[:, 0] == x0)
        J = ca.MX(0)
        for k in range(N):
            opti.subject_to(X[:, k + 1] == F(X[:, k], U[:, k], Pp[:, k]))
            opti.subject_to(opti.bounded(self.u_min, U[:, k], self.u_max))
            rx, ru = RX(X[:, k], Pp[:, k]), RU(U[:, k], Pp[:, k])
            J += ca.bilin(ca.DM(self.Q), rx, rx) + ca.bilin(ca.DM(self.R), ru, ru)
        rN = RX(X[:, N], Pp[:, N])
        opti.minimize(J + ca.bilin(ca.DM(self.Qf), rN, rN))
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
