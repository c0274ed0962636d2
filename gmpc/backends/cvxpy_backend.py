"""CVXPY backend: a DPP-parametrized QP derived from the symbolic StageModel, built once.

The affine dynamics ``x⁺ = A(p) x + B(p) u + c(p)`` and affine residuals
``r_x = E_x(p) x + e_x(p)``, ``r_u = E_u(p) u + e_u(p)`` are extracted from the CasADi
expressions by Jacobians (one mapped CasADi function evaluates all stages at once). A
piece that does not depend on the stage parameters becomes a constant; one that does
becomes a ``cvxpy.Parameter`` refreshed every step. The cost is
``Σ ||L_Q r_x||² + ||L_R r_u||² + ||L_Qf r_x,N||²`` with ``Lᵀ L`` the weights, which
keeps the problem DPP, so CVXPY canonicalizes it once.

Per step, by default, the solve bypasses CVXPY's generic per-solve pipeline
(:mod:`gmpc.backends.cvxpy_fast`): the cached parametrized cone program's tensors, read
once into a sparse affine map, give the solver data in one buffered CasADi call, and a
persistent solver object (Clarabel, OSQP, SCS) is updated in place. The solver option
``fast=False`` (e.g. ``Spec(backend="cvxpy", solver_options={"fast": False})``) selects
CVXPY's generic path (``get_problem_data`` + ``solve_via_data`` + ``invert``) instead;
both give the same solutions to solver tolerance.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import casadi as ca
import cvxpy as cp
import numpy as np

from gmpc.backends.base import CompiledProblem, SolveResult
from gmpc.backends.cvxpy_fast import FastPathUnavailableError, FastSolver, build_fast
from gmpc.backends.registry import CVXPY_SOLVERS
from gmpc.errors import NotConvexError, unknown_name
from gmpc.status import Status, from_cvxpy
from problems.base import StageModel

__all__ = ["CvxpyProblem"]

_log = logging.getLogger(__name__)
_warned: set[str] = set()  # fast-path failures already logged (one warning per kind)

_SOLVER_NAMES = {"clarabel": "CLARABEL", "osqp": "OSQP", "scs": "SCS"}
_DEFAULT_OPTS: dict[str, dict[str, Any]] = {
    "clarabel": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 20000, "polishing": True},
    "scs": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 100000},
}


def _factor(W: np.ndarray) -> np.ndarray:
    """``L`` with ``Lᵀ L = W`` for a PSD ``W`` (eigen-factor; zero rows dropped)."""
    vals, vecs = np.linalg.eigh(W)
    keep = vals > 1e-14 * max(1.0, vals.max())
    return (np.sqrt(vals[keep])[:, None] * vecs[:, keep].T)


class CvxpyProblem(CompiledProblem):
    """A convex StageModel as a DPP CVXPY problem.

    Options (``options``) go to the solver, except ``fast`` (default ``True``): solve
    through :mod:`gmpc.backends.cvxpy_fast` (persistent solver fed from CVXPY's compiled
    cone program) rather than CVXPY's generic per-solve pipeline.

    Attributes:
        prob: The CVXPY problem (its parameter holds the last solve's values).
        X: State variable ``(N + 1, nx)``.
        U: Input variable ``(N, nu)``.
        fast: Whether the fast path is in use.
        fast_reason: Why the fast path is not in use ("" when it is).

    """

    backend = "cvxpy"

    def __init__(self, model: StageModel, horizon: int, Q: np.ndarray, R: np.ndarray,
                 Qf: np.ndarray, u_min: np.ndarray, u_max: np.ndarray, solver: str,
                 options: dict[str, Any], *, convex: bool, name: str = "mpc") -> None:
        t0 = time.perf_counter()
        super().__init__(model, horizon, Q, R, Qf, u_min, u_max, solver, options)
        want_fast = bool(self.options.pop("fast", True))
        if solver not in CVXPY_SOLVERS:
            raise unknown_name("solver (backend 'cvxpy')", solver, CVXPY_SOLVERS)
        why = None if convex else "it is registered as an NLP"
        why = why or model.nonlinearity()
        if why:
            raise NotConvexError("backend", f"cvxpy accepts convex QPs only; formulation "
                                            f"{name!r} is not one: {why}")
        N, nx, nu = horizon, self.nx, self.nu
        p = model.p
        pieces = model.affine_pieces()
        names = list(pieces)
        dense = {k: ca.densify(pieces[k]) for k in names}
        self._varying = [k for k in names if ca.depends_on(pieces[k], p)]
        # A varying matrix is parameterized by its varying ENTRIES only (its constant part
        # stays a constant): fewer parameters, a smaller DPP tensor to apply per step.
        self._entries = {k: [(i, j) for i in range(dense[k].shape[0])
                             for j in range(dense[k].shape[1])
                             if ca.depends_on(dense[k][i, j], p)]
                         for k in self._varying if dense[k].shape[1] > 1}
        outs = []
        for key in names:
            if key in self._entries:
                outs.append(ca.vertcat(*[dense[key][i, j] for i, j in self._entries[key]]))
            else:
                outs.append(dense[key])
        fn = ca.Function("affine", [p], outs)
        self._eval = fn.map(N + 1)
        const = {k: np.array(ca.Function("c", [p], [dense[k]])(np.zeros(self.np)))
                 for k in names}
        for key, idx in self._entries.items():  # constant part: varying entries zeroed
            for i, j in idx:
                const[key][i, j] = 0.0
        self._names = names
        self._const = const

        # One parameter per varying piece holding all N + 1 stages side by side (the mapped
        # function's output layout), so a step sets each piece with a single assignment.
        # ...and all of them (plus x_init, in column 0 of its own rows) live in ONE
        # parameter, so a step makes a single (validated) assignment.
        sizes = {k: len(self._entries[k]) if k in self._entries else const[k].shape[0]
                 for k in self._varying}
        total = nx + sum(sizes.values())
        self._theta = cp.Parameter((total, N + 1), name="theta")
        self._rows: dict[str, slice] = {}
        start = nx
        for key in self._varying:
            self._rows[key] = slice(start, start + sizes[key])
            start += sizes[key]
        self._stacked = {k: self._theta[self._rows[k], :] for k in self._varying}
        # θ as one CasADi function of (x_init, params (np, N + 1)): x_init in column 0 of
        # the first nx rows, then the varying pieces of all stages.
        xs, ps = ca.MX.sym("x_init", nx), ca.MX.sym("params", self.np, N + 1)
        stage = dict(zip(names, self._eval(ps), strict=True))
        self._theta_fn = ca.Function(
            "theta", [xs, ps],
            [ca.vertcat(ca.horzcat(xs, ca.MX.zeros(nx, N)), *[stage[k] for k in self._varying])])

        def vec_piece(key: str, k: int) -> Any:
            return self._stacked[key][:, k] if key in self._varying else const[key].ravel()

        self._params = {k: [vec_piece(k, i) for i in range(N + 1)] for k in ("c", "ex", "eu")}
        X = cp.Variable((N + 1, nx), name="x")
        U = cp.Variable((N, nu), name="u")
        self._x_init = self._theta[:nx, 0]
        LQ, LR, LQf = _factor(Q), _factor(R), _factor(Qf)
        P = self._params
        cons = [X[0] == self._x_init, U >= self.u_min[None, :], U <= self.u_max[None, :]]
        cost: Any = 0
        for k in range(N):
            cons.append(X[k + 1] == self._matvec("A", k, X[k]) + self._matvec("B", k, U[k])
                        + P["c"][k])
        # Residual terms: one vectorized term when the Jacobian is stage-invariant (the
        # usual case), else one term per stage. Fewer terms keep CVXPY's per-solve
        # bookkeeping (objective evaluation, parameter application) small.
        cost += self._residual_cost(LQ, "Ex", "ex", X[:N], N, const)
        cost += self._residual_cost(LR, "Eu", "eu", U, N, const)
        cost += cp.sum_squares(LQf @ (self._matvec("Ex", N, X[N]) + P["ex"][N]))
        self.prob = cp.Problem(cp.Minimize(cost), cons)
        if not self.prob.is_dpp():
            raise NotConvexError("backend", f"formulation {name!r} is not DPP in CVXPY")
        self.X, self.U = X, U
        self._solver = _SOLVER_NAMES[solver]
        self._opts = dict(_DEFAULT_OPTS[solver], **self.options)
        # first compile now so per-step solves only refresh parameters
        self._set(np.zeros(nx), np.zeros((N + 1, self.np)))
        try:
            self.prob.get_problem_data(self._solver, solver_opts=dict(self._opts))
        except cp.error.SolverError:  # pragma: no cover - solver missing
            pass
        self._fast: FastSolver | None = None
        self.fast_reason = "disabled by option fast=False"
        if want_fast:
            try:
                self._fast = build_fast(self.prob, self._solver, self._opts, self._theta_fn,
                                        self._theta, [self.U, self.X])
                self.fast_reason = ""
            except (FastPathUnavailableError, cp.error.SolverError) as exc:
                self.fast_reason = str(exc)
            except Exception as exc:  # CVXPY internals it reads changed: use the generic path
                self.fast_reason = (f"fast path failed on cvxpy {cp.__version__}: "
                                    f"{type(exc).__name__}: {exc}")
                if type(exc).__name__ not in _warned:
                    _warned.add(type(exc).__name__)
                    _log.warning("%s; using CVXPY's generic path", self.fast_reason)
        self.fast = self._fast is not None
        self.build_time_s = time.perf_counter() - t0

    def _residual_cost(self, L: np.ndarray, jac: str, off: str, Z: Any, N: int,
                       const: dict[str, np.ndarray]) -> Any:
        """``Σ_k ||L (E_k z_k + e_k)||²`` over stages ``0..N-1`` (rows of ``Z``)."""
        if jac in self._varying:
            P = self._params
            return sum(cp.sum_squares(L @ (self._matvec(jac, k, Z[k]) + P[off][k]))
                       for k in range(N))
        E = const[jac]
        if off in self._varying:
            offset: Any = self._stacked[off][:, :N]
        else:
            offset = np.repeat(const[off], N, axis=1)
        return cp.sum_squares(L @ (E @ Z.T + offset))

    def _matvec(self, key: str, k: int, z: Any) -> Any:
        """``M_k z`` for a Jacobian piece: constant part plus its varying entries at stage k."""
        M0 = self._const[key]
        expr = M0 @ z
        if key in self._entries:
            idx = self._entries[key]
            rows = np.zeros((M0.shape[0], len(idx)))
            cols = np.zeros((len(idx), M0.shape[1]))
            for n, (i, j) in enumerate(idx):
                rows[i, n], cols[n, j] = 1.0, 1.0
            expr = expr + rows @ cp.multiply(self._stacked[key][:, k], cols @ z)
        return expr

    def reset(self) -> None:
        """Drop every warm start and the variable values.

        Clears the fast path's persistent solver (and its warm start) and CVXPY's solver
        cache, so the next solve equals a fresh problem's.
        """
        self.prob._solver_cache.clear()
        if self._fast is not None:
            self._fast.reset()
        self.X.value = None
        self.U.value = None

    def _set(self, x_init: np.ndarray, params: np.ndarray) -> None:
        self._theta_val = np.array(self._theta_fn(x_init, params.T))
        self._theta.value = self._theta_val

    def solve(self, x_init: np.ndarray, params: np.ndarray,
              guess: SolveResult | None = None) -> SolveResult:
        """Solve once; see :class:`~gmpc.backends.base.CompiledProblem`.

        Fast path (default): :class:`~gmpc.backends.cvxpy_fast.FastSolver`
        (``set_data`` + ``run``). Generic path (``fast=False``):
        CVXPY's compiled pipeline directly: ``get_problem_data`` (applies the new
        parameter values to the cached DPP program), ``solve_via_data``, and
        ``invert`` for the primal values — skipping ``Problem.unpack_results``, whose
        expression-tree evaluation of the objective dominated the per-step cost.
        Either way ``guess`` only switches warm starting on (its values are not used).
        """
        t0 = time.perf_counter()
        if self._fast is not None:
            return self._solve_fast(x_init, params, guess, t0)
        self._set(x_init, params)
        n = self.horizon
        try:
            data, chain, inverse = self.prob.get_problem_data(self._solver,
                                                              solver_opts=self._opts)
            raw = chain.solve_via_data(self.prob, data, guess is not None, False, self._opts)
            sol = chain.invert(raw, inverse)
            status = from_cvxpy(sol.status)
        except cp.error.SolverError as exc:
            return SolveResult(Status.ERROR, np.full((n, self.nu), np.nan),
                               np.full((n + 1, self.nx), np.nan), float("nan"),
                               time.perf_counter() - t0, native_status=str(exc)[:200])
        pv = sol.primal_vars
        ok = self.U.id in pv and pv[self.U.id] is not None
        u = np.reshape(pv[self.U.id], (n, self.nu), order="F") if ok else np.full((n, self.nu),
                                                                                 np.nan)
        x = (np.reshape(pv[self.X.id], (n + 1, self.nx), order="F") if ok
             else np.full((n + 1, self.nx), np.nan))
        attr = sol.attr or {}
        return SolveResult(
            status=status, u=np.array(u), x=np.array(x),
            cost=float(sol.opt_val) if ok else float("nan"),
            wall_time_s=time.perf_counter() - t0,
            solver_time_s=float(attr.get(cp.settings.SOLVE_TIME) or np.nan),
            iterations=int(attr.get(cp.settings.NUM_ITERS) or -1),
            native_status=str(sol.status),
        )

    def _solve_fast(self, x_init: np.ndarray, params: np.ndarray, guess: SolveResult | None,
                    t0: float) -> SolveResult:
        """One solve through the fast path (see :mod:`gmpc.backends.cvxpy_fast`)."""
        n, fast = self.horizon, self._fast
        assert fast is not None
        fast.set_data(x_init, params)
        try:
            status_cp, values, cost, raw = fast.run(guess is not None)
        except (ValueError, RuntimeError, ArithmeticError, cp.error.SolverError) as exc:
            return SolveResult(Status.ERROR, np.full((n, self.nu), np.nan),
                               np.full((n + 1, self.nx), np.nan), float("nan"),
                               time.perf_counter() - t0, native_status=str(exc)[:200])
        if values is None:
            u, x = np.full((n, self.nu), np.nan), np.full((n + 1, self.nx), np.nan)
        else:
            u, x = values
        return SolveResult(
            status=from_cvxpy(status_cp), u=u, x=x, cost=cost,
            wall_time_s=time.perf_counter() - t0, solver_time_s=raw.solve_time,
            iterations=raw.iterations, native_status=raw.native,
        )
