"""CVXPY backend: a DPP-parametrized QP derived from the symbolic OCP, built once.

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
from gmpc.ocp import (
    OCP,
    InputRateConstraint,
    InputRateCost,
    PathConstraint,
    StageCost,
    TerminalConstraint,
    TerminalCost,
)
from gmpc.status import Status, from_cvxpy

__all__ = ["CvxpyProblem"]

_log = logging.getLogger(__name__)
_warned: set[str] = set()  # fast-path failures already logged (one warning per kind)

_SOLVER_NAMES = {"clarabel": "CLARABEL", "osqp": "OSQP", "scs": "SCS"}
_DEFAULT_OPTS: dict[str, dict[str, Any]] = {
    "clarabel": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 20000, "polishing": True},
    "scs": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 100000},
}


def pieces_key(pieces: dict[str, ca.SX], key: str, expr: ca.SX) -> str:
    """Register an affine piece under ``key`` and return the key."""
    pieces[key] = expr
    return key


def _factor(W: np.ndarray) -> np.ndarray:
    """``L`` with ``Lᵀ L = W`` for a PSD ``W`` (eigen-factor; zero rows dropped)."""
    vals, vecs = np.linalg.eigh(W)
    keep = vals > 1e-14 * max(1.0, vals.max())
    return (np.sqrt(vals[keep])[:, None] * vecs[:, keep].T)


class CvxpyProblem(CompiledProblem):
    """A convex-QP OCP as a DPP CVXPY problem (every cost term and affine constraint).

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

    def __init__(self, ocp: OCP, solver: str, options: dict[str, Any]) -> None:
        t0 = time.perf_counter()
        super().__init__(ocp, solver, options)
        name = ocp.name
        want_fast = bool(self.options.pop("fast", True))
        if solver not in CVXPY_SOLVERS:
            raise unknown_name("solver (backend 'cvxpy')", solver, CVXPY_SOLVERS)
        why = ocp.nonlinearity()
        if why:
            raise NotConvexError("backend", f"cvxpy accepts convex QPs only; formulation "
                                            f"{name!r} is not one: {why}")
        model = self.model
        N, nx, nu = self.horizon, self.nx, self.nu
        p = model.p
        # affine pieces of every expression of the OCP, as expressions of p
        pieces: dict[str, ca.SX] = {}
        pieces["A"], pieces["B"], pieces["c"] = model.affine(model.f)
        self._stage_terms: list[tuple[np.ndarray, str | None, str | None, str]] = []
        for i, sc in enumerate(c for c in ocp.costs if isinstance(c, StageCost)):
            Jx, Ju, e = model.affine(sc.residual)
            kx = ku = None
            if ca.depends_on(sc.residual, model.x):
                kx = pieces_key(pieces, f"s{i}x", Jx)
            if ca.depends_on(sc.residual, model.u):
                ku = pieces_key(pieces, f"s{i}u", Ju)
            self._stage_terms.append((_factor(ocp.stage_weight(sc)), kx, ku,
                                      pieces_key(pieces, f"s{i}e", e)))
        self._terminal_terms: list[tuple[np.ndarray, str, str]] = []
        for i, tc in enumerate(c for c in ocp.costs if isinstance(c, TerminalCost)):
            Jx, _, e = model.affine(tc.residual)
            self._terminal_terms.append((_factor(tc.weight), pieces_key(pieces, f"t{i}x", Jx),
                                         pieces_key(pieces, f"t{i}e", e)))
        self._path: list[tuple[Any, str, str | None, str]] = []
        for i, con in enumerate(ocp.general_constraints):
            if isinstance(con, (PathConstraint, TerminalConstraint)):
                Jx, Ju, e = model.affine(con.expr)
                ku = (pieces_key(pieces, f"g{i}u", Ju)
                      if isinstance(con, PathConstraint) and ca.depends_on(con.expr, model.u)
                      else None)
                self._path.append((con, pieces_key(pieces, f"g{i}x", Jx), ku,
                                   pieces_key(pieces, f"g{i}e", e)))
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

        # All varying pieces of all N + 1 stages (the mapped function's output layout) and
        # the per-step data (x_init, and u_prev for input-rate terms, in column 0 of the
        # first rows) live in ONE parameter, so a step makes a single assignment.
        self._n_data = nx + (nu if ocp.needs_u_prev else 0)
        sizes = {k: len(self._entries[k]) if k in self._entries else const[k].shape[0]
                 for k in self._varying}
        total = self._n_data + sum(sizes.values())
        self._theta = cp.Parameter((total, N + 1), name="theta")
        self._rows: dict[str, slice] = {}
        start = self._n_data
        for key in self._varying:
            self._rows[key] = slice(start, start + sizes[key])
            start += sizes[key]
        self._stacked = {k: self._theta[self._rows[k], :] for k in self._varying}
        # θ as one CasADi function of (data = [x_init; u_prev], params (np, N + 1))
        xs, ps = ca.MX.sym("data", self._n_data), ca.MX.sym("params", self.np, N + 1)
        stage = dict(zip(names, self._eval(ps), strict=True))
        self._theta_fn = ca.Function(
            "theta", [xs, ps],
            [ca.vertcat(ca.horzcat(xs, ca.MX.zeros(self._n_data, N)),
                        *[stage[k] for k in self._varying])])

        X = cp.Variable((N + 1, nx), name="x")
        U = cp.Variable((N, nu), name="u")
        self._x_init = self._theta[:nx, 0]
        cons = [X[0] == self._x_init]
        if np.any(np.isfinite(self.u_min)):
            cons.append(U >= np.where(np.isfinite(self.u_min), self.u_min, -1e20)[None, :])
        if np.any(np.isfinite(self.u_max)):
            cons.append(U <= np.where(np.isfinite(self.u_max), self.u_max, 1e20)[None, :])
        cost: Any = 0
        for k in range(N):
            cons.append(X[k + 1] == self._matvec("A", k, X[k]) + self._matvec("B", k, U[k])
                        + self._vec("c", k))
        # Residual terms: one vectorized term when the Jacobians are stage-invariant (the
        # usual case), else one term per stage. Fewer terms keep CVXPY's per-solve
        # bookkeeping (objective evaluation, parameter application) small.
        for L, kx, ku, ke in self._stage_terms:
            cost += self._residual_cost(L, [(kx, X[:N]), (ku, U)], ke, N)
        for L, kx, ke in self._terminal_terms:
            cost += cp.sum_squares(L @ (self._matvec(kx, N, X[N]) + self._vec(ke, N)))
        for rc in ocp.costs:
            if isinstance(rc, InputRateCost):  # Δu_k = u_k - u_{k-1}, u_{-1} = u_prev
                L = _factor(ocp.stage_weight(rc))
                cost += cp.sum_squares(L @ (U[0] - self._theta[nx:nx + nu, 0]))
                if N > 1:
                    cost += cp.sum_squares(L @ (U[1:] - U[:-1]).T)
        cost += self._constraints(cons, X, U)
        self.prob = cp.Problem(cp.Minimize(cost), cons)
        if not self.prob.is_dpp():
            raise NotConvexError("backend", f"formulation {name!r} is not DPP in CVXPY")
        self.X, self.U = X, U
        self._solver = _SOLVER_NAMES[solver]
        self._opts = dict(_DEFAULT_OPTS[solver], **self.options)
        # first compile now so per-step solves only refresh parameters
        self._set(np.zeros(nx), np.zeros((N + 1, self.np)), None)
        try:
            self.prob.get_problem_data(self._solver, solver_opts=dict(self._opts))
        except cp.error.SolverError:  # pragma: no cover - solver missing
            pass
        self._fast: FastSolver | None = None
        self.fast_reason = "disabled by option fast=False"
        if want_fast:
            try:
                self._fast = build_fast(self.prob, self._solver, self._opts, self._theta_fn,
                                        self._theta, [self.U, self.X]
                                        + [S for _, S in self._slack_vars])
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

    def _vec(self, key: str, k: int) -> Any:
        """A vector piece at stage k (a parameter slice, or its constant)."""
        if key in self._varying:
            return self._stacked[key][:, k]
        return self._const[key].ravel()

    def _constraints(self, cons: list[Any], X: Any, U: Any) -> Any:
        """Append the rows of every general constraint to ``cons``; return slack penalties."""
        ocp, N = self.ocp, self.horizon
        penalty: Any = 0
        self._slack_vars: list[tuple[str, Any]] = []
        rows: list[tuple[Any, Any, np.ndarray, np.ndarray, Any]] = []
        for con, kx, ku, ke in self._path:
            n = int(con.expr.numel())
            lo = np.broadcast_to(np.asarray(con.lb, dtype=float), (n,))
            hi = np.broadcast_to(np.asarray(con.ub, dtype=float), (n,))
            stages = ocp.path_stages(con) if isinstance(con, PathConstraint) else (N,)
            exprs = []
            for k in stages:
                e = self._matvec(kx, k, X[k]) + self._vec(ke, k)
                if ku is not None:
                    e = e + self._matvec(ku, k, U[k])
                exprs.append(e)
            rows.append((con.name, exprs, lo, hi, con.soft))
        for con in ocp.general_constraints:
            if isinstance(con, InputRateConstraint):
                rate = np.broadcast_to(np.asarray(con.max_rate, dtype=float), (self.nu,)) * ocp.dt
                u_prev = self._theta[self.nx:self.nx + self.nu, 0]
                exprs = [U[k] - (U[k - 1] if k else u_prev) for k in range(N)]
                rows.append((con.name, exprs, -rate, rate, con.soft))
        for name, exprs, lo, hi, soft in rows:
            lowi, upi = np.flatnonzero(np.isfinite(lo)), np.flatnonzero(np.isfinite(hi))
            S = None
            if soft is not None:
                S = cp.Variable((len(exprs), lo.size), nonneg=True, name=f"slack_{name}")
                self._slack_vars.append((name, S))
                penalty += soft.l1 * cp.sum(S)
                if soft.l2:
                    penalty += soft.l2 * cp.sum_squares(S)
            for j, e in enumerate(exprs):
                s = 0 if S is None else S[j]
                if lowi.size:
                    cons.append((e + s)[lowi] >= lo[lowi])
                if upi.size:
                    cons.append((e - s)[upi] <= hi[upi])
        return penalty

    def _residual_cost(self, L: np.ndarray, given: list[tuple[str | None, Any]], off: str,
                       N: int) -> Any:
        """``Σ_k ||L (Σ_parts E_k z_k + e_k)||²`` over stages ``0..N-1`` (rows of each ``Z``)."""
        parts = [(key, Z) for key, Z in given if key is not None]
        if any(key in self._varying for key, _ in parts):
            terms = []
            for k in range(N):
                r = self._vec(off, k)
                for key, Z in parts:
                    r = self._matvec(key, k, Z[k]) + r
                terms.append(cp.sum_squares(L @ r))
            return sum(terms)
        offset: Any
        if off in self._varying:
            offset = self._stacked[off][:, :N]
        else:
            offset = np.repeat(self._const[off], N, axis=1)
        lin: Any = None
        for key, Z in parts:
            term = self._const[key] @ Z.T
            lin = term if lin is None else lin + term
        return cp.sum_squares(L @ (lin + offset))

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

    def _data(self, x_init: np.ndarray, u_prev: np.ndarray | None) -> np.ndarray:
        """The per-step data column ``[x_init; u_prev]`` (``u_prev`` only when needed)."""
        if self._n_data == self.nx:
            return x_init
        return np.concatenate([x_init, self._u_prev(u_prev)])

    def _set(self, x_init: np.ndarray, params: np.ndarray, u_prev: np.ndarray | None) -> None:
        self._theta_val = np.array(self._theta_fn(self._data(x_init, u_prev), params.T))
        self._theta.value = self._theta_val

    def solve(self, x_init: np.ndarray, params: np.ndarray, guess: SolveResult | None = None,
              u_prev: np.ndarray | None = None) -> SolveResult:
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
            return self._solve_fast(x_init, params, guess, t0, u_prev)
        self._set(x_init, params, u_prev)
        n = self.horizon
        try:
            data, chain, inverse = self.prob.get_problem_data(self._solver,
                                                              solver_opts=self._opts)
            raw = chain.solve_via_data(self.prob, data, guess is not None, False, self._opts)
            sol = chain.invert(raw, inverse)
            attr0 = sol.attr or {}
            status = from_cvxpy(sol.status, iterations=attr0.get(cp.settings.NUM_ITERS),
                                options=self._opts)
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
        slack = {name: np.maximum(np.reshape(pv[S.id], S.shape, order="F").ravel(), 0.0)
                 for name, S in self._slack_vars if ok and pv.get(S.id) is not None}
        return SolveResult(
            status=status, u=np.array(u), x=np.array(x), slack=slack,
            cost=float(sol.opt_val) if ok else float("nan"),
            wall_time_s=time.perf_counter() - t0,
            solver_time_s=float(attr.get(cp.settings.SOLVE_TIME) or np.nan),
            iterations=int(attr.get(cp.settings.NUM_ITERS) or -1),
            native_status=str(sol.status),
        )

    def _solve_fast(self, x_init: np.ndarray, params: np.ndarray, guess: SolveResult | None,
                    t0: float, u_prev: np.ndarray | None) -> SolveResult:
        """One solve through the fast path (see :mod:`gmpc.backends.cvxpy_fast`)."""
        n, fast = self.horizon, self._fast
        assert fast is not None
        fast.set_data(self._data(x_init, u_prev), params)
        try:
            status_cp, values, cost, raw = fast.run(guess is not None)
        except (ValueError, RuntimeError, ArithmeticError, cp.error.SolverError) as exc:
            return SolveResult(Status.ERROR, np.full((n, self.nu), np.nan),
                               np.full((n + 1, self.nx), np.nan), float("nan"),
                               time.perf_counter() - t0, native_status=str(exc)[:200])
        slack: dict[str, np.ndarray] = {}
        if values is None:
            u, x = np.full((n, self.nu), np.nan), np.full((n + 1, self.nx), np.nan)
        else:
            u, x = values[:2]
            slack = {name: np.maximum(np.ravel(v), 0.0)
                     for (name, _), v in zip(self._slack_vars, values[2:], strict=True)}
        return SolveResult(
            status=from_cvxpy(status_cp, native=raw.native, iterations=raw.iterations,
                              options=self._opts), u=u, x=x, cost=cost, slack=slack,
            wall_time_s=time.perf_counter() - t0, solver_time_s=raw.solve_time,
            iterations=raw.iterations, native_status=raw.native,
        )
