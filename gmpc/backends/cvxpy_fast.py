"""Per-step fast path of the CVXPY backend: CVXPY's compiled cone program, solved directly.

CVXPY stays the compiler of the formulation: :class:`~gmpc.backends.cvxpy_backend.CvxpyProblem`
builds a DPP problem and CVXPY canonicalizes it once into a parametrized cone program
(``ParamConeProg``), whose data tensors map the parameter vector ``θ`` affinely to the
solver data ``P, q, A, b``. CVXPY's generic per-solve pipeline (``get_problem_data``
parameter application, ``solve_via_data``, ``invert``) rebuilds sparse matrices, solver
objects and solution dictionaries every step. This module instead, once at build,

* reads the tensors into ONE sparse affine map ``θ ↦ values`` of every solver-data entry,
  on a fixed sparsity pattern (structural zeros kept), in the exact form and sign
  convention the CVXPY interface of the solver would pass (checked against CVXPY's own
  ``get_problem_data`` output at build);
* composes that map with the CasADi function producing ``θ`` from ``(x_init, params)``,
  so each step is a single buffered CasADi call;
* keeps a persistent solver object updated in place (Clarabel ``DefaultSolver.update``,
  OSQP ``update`` with warm start; SCS is re-created when ``A``/``P`` change, else
  ``update(b, c)``), with the same warm-start rule as CVXPY's interface;
* maps the primal vector back to the original variables with index arrays obtained by
  inverting a synthetic solution through CVXPY's own reduction chain.

Statuses go through the CVXPY interface's status table and then
:func:`gmpc.status.from_cvxpy`, so both paths report the same :class:`~gmpc.status.Status`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import casadi as ca
import cvxpy as cp
import numpy as np
import scipy.sparse as sp
from cvxpy.constraints import NonNeg, Zero
from cvxpy.reductions.solution import Solution

from gmpc.backends.buffers import bind

__all__ = ["FAST_SOLVERS", "FastPathUnavailableError", "ConeDataMap", "FastSolver", "build_fast"]

#: Solvers with a fast path (CVXPY solver names).
FAST_SOLVERS = ("CLARABEL", "OSQP", "SCS")


class FastPathUnavailableError(Exception):
    """The compiled problem or solver cannot use the fast path (use CVXPY's generic one)."""


@dataclass
class _Raw:
    """One solver run, in CVXPY's terms."""

    status: str  # a cvxpy status constant
    x: np.ndarray | None  # primal vector of the cone program
    obj: float  # solver objective (without CVXPY's constant offset)
    solve_time: float
    iterations: int
    native: str


def _structure(T: sp.csr_array, nrows: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Structural entries of a matrix whose column-major entries are the rows of ``T``.

    Returns the tensor rows with any nonzero coefficient (ascending, i.e. CSC order) and
    their matrix row and column indices.
    """
    rows = np.flatnonzero(np.diff(T.indptr))
    return rows, rows % nrows, rows // nrows


class ConeDataMap:
    """The solver data of a ``ParamConeProg`` as one affine map of the parameter vector.

    ``values = M @ [θ; 1]`` stacks, in this order, the CSC values of the solver's ``A``
    (on a fixed pattern), the constraint right-hand side, ``q``, the constant offset ``d``
    and the CSC values of ``triu(P)``. ``row_sign`` and ``rhs_sign`` (per constraint row)
    turn the program's ``A x + b ∈ K`` into the solver's convention: ``-A x + s = b``
    for the conic interfaces (Clarabel, SCS), ``[A_eq; -A_in] x`` with
    ``u = [-b_eq; b_in]`` for OSQP.

    Args:
        prog: CVXPY's cached ``ParamConeProg``.
        row_sign: Sign of each constraint row of the solver's ``A``, shape ``(m,)``.
        rhs_sign: Sign of each entry of the solver's right-hand side, shape ``(m,)``.

    Attributes:
        n: Number of cone-program variables.
        m: Number of constraint rows.
        M: The map, CSC ``(len(values), p + 1)``; its last column is the constant part.
        A_pattern: ``(indices, indptr)`` of the solver's ``A`` (CSC, ``m x n``).
        P_pattern: ``(indices, indptr)`` of ``triu(P)`` (CSC, ``n x n``).
        slices: Name (``A``, ``b``, ``q``, ``d``, ``P``) -> slice into ``values``.
        varying: Names whose values depend on ``θ``.

    """

    def __init__(self, prog: Any, row_sign: np.ndarray, rhs_sign: np.ndarray) -> None:
        n = prog.x.size
        m = prog.constr_size
        self.n, self.m = n, m
        TA = sp.csr_array(prog.A)
        rA, ai, aj = _structure(TA, m)
        in_A = aj < n
        rA, ai, aj = rA[in_A], ai[in_A], aj[in_A]
        TA_vals = sp.csr_array(sp.diags_array(row_sign[ai]) @ TA[rA])
        Tb = sp.csr_array(sp.diags_array(rhs_sign) @ TA[n * m + np.arange(m)])
        Tq = sp.csr_array(prog.q)
        blocks = [("A", TA_vals), ("b", Tb), ("q", Tq[:n]), ("d", Tq[n:n + 1])]
        if prog.P is not None:
            TP = sp.csr_array(prog.P)
            rP, pi, pj = _structure(TP, n)
            upper = pi <= pj
            rP, pi, pj = rP[upper], pi[upper], pj[upper]
            blocks.append(("P", TP[rP]))
        else:
            pi = pj = np.zeros(0, dtype=np.int64)
            blocks.append(("P", sp.csr_array((0, TA.shape[1]))))
        self.A_pattern = (ai.astype(np.int32), _indptr(aj, n))
        self.P_pattern = (pi.astype(np.int32), _indptr(pj, n))
        self.slices: dict[str, slice] = {}
        start = 0
        for name, B in blocks:
            self.slices[name] = slice(start, start + B.shape[0])
            start += B.shape[0]
        self.M = sp.csc_array(sp.vstack([B for _, B in blocks]))
        self.M.sort_indices()
        p = self.M.shape[1] - 1
        rows_theta = sp.csr_array(self.M[:, :p])
        self.varying = tuple(name for name, sl in self.slices.items()
                             if rows_theta[sl].nnz > 0)

    def evaluate(self, theta_f: np.ndarray) -> np.ndarray:
        """``values`` for the parameter vector ``θ`` (column-major), in NumPy."""
        return self.M @ np.append(theta_f, 1.0)

    def matrices(self, values: np.ndarray) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """The solver's ``A`` and ``triu(P)`` as CSC matrices holding ``values``.

        ``csc_matrix`` with 32-bit indices, as the solvers' Python interfaces expect;
        explicit zeros are kept (the pattern is the structural one).
        """
        A = sp.csc_matrix((values[self.slices["A"]].copy(), *self.A_pattern),
                          shape=(self.m, self.n))
        P = sp.csc_matrix((values[self.slices["P"]].copy(), *self.P_pattern),
                          shape=(self.n, self.n))
        return A, P


def _indptr(cols: np.ndarray, ncols: int) -> np.ndarray:
    """CSC column pointers of entries sorted by column."""
    return np.concatenate(([0], np.cumsum(np.bincount(cols, minlength=ncols)))).astype(np.int32)


def _to_casadi(M: sp.csc_array) -> ca.DM:
    """A SciPy CSC matrix as a CasADi sparse DM (same pattern)."""
    sparsity = ca.Sparsity(M.shape[0], M.shape[1], M.indptr.tolist(), M.indices.tolist())
    return ca.DM(sparsity, M.data.tolist())


class _SolverAdapter(ABC):
    """A persistent solver fed from :class:`ConeDataMap` values."""

    def __init__(self, cmap: ConeDataMap, prog: Any, opts: dict[str, Any],
                 status_map: dict[Any, str]) -> None:
        self.cmap = cmap
        self.prog = prog
        self.opts = dict(opts)
        self.status_map = status_map
        self.sl = cmap.slices
        self.update_keys = [k for k in ("A", "b", "q", "P") if k in cmap.varying]

    @abstractmethod
    def solve(self, values: np.ndarray, warm: bool) -> _Raw:
        """Solve with the data ``values``; ``warm`` allows warm-starting from the last run."""

    @abstractmethod
    def reset(self) -> None:
        """Drop the solver object and every warm start."""


class _Clarabel(_SolverAdapter):
    """Clarabel ``DefaultSolver`` updated in place (no warm start: interior point)."""

    def __init__(self, *args: Any) -> None:
        super().__init__(*args)
        import clarabel
        from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import (
            CLARABEL,
            dims_to_solver_cones,
        )

        self._clarabel = clarabel
        self.cones = dims_to_solver_cones(self.prog.cone_dims)
        # In-place data updates need presolve off and structural zeros kept. Presolve only
        # drops rows with infinite right-hand sides, so it changes nothing on these QPs.
        opts = {"presolve_enable": False, "input_sparse_dropzeros": False, **self.opts}
        self.accept_unknown = CLARABEL.ACCEPT_UNKNOWN in opts
        self.settings_opts = opts
        self._parse = CLARABEL.parse_solver_opts
        self._parse(False, opts)  # bad option names or types raise here, at build
        self.solver: Any = None
        self.can_update = False

    def _new(self, values: np.ndarray) -> Any:
        A, P = self.cmap.matrices(values)
        settings = self._parse(False, self.settings_opts)
        solver = self._clarabel.DefaultSolver(P, values[self.sl["q"]].copy(), A,
                                              values[self.sl["b"]].copy(), self.cones,
                                              settings)
        self.can_update = bool(solver.is_data_update_allowed())
        return solver

    def solve(self, values: np.ndarray, warm: bool) -> _Raw:
        if self.solver is None or not self.can_update:
            self.solver = self._new(values)
        else:
            sl = self.sl
            self.solver.update(**{k: values[sl[k]].copy() for k in self.update_keys})
        sol = self.solver.solve()
        native = str(sol.status)
        status = self.status_map.get(native, cp.SOLVER_ERROR)
        if (native == "InsufficientProgress" and self.accept_unknown
                and sol.x is not None and sol.z is not None):
            status = cp.OPTIMAL_INACCURATE
        return _Raw(status, np.asarray(sol.x, dtype=float), float(sol.obj_val),
                    float(sol.solve_time), int(sol.iterations), native)

    def reset(self) -> None:
        self.solver = None


class _Osqp(_SolverAdapter):
    """OSQP updated in place, warm-started from the previous solution (CVXPY's rule)."""

    def __init__(self, *args: Any) -> None:
        super().__init__(*args)
        import osqp

        self._osqp = osqp
        m0 = self.prog.cone_dims.zero
        opts = dict(self.opts)
        # CVXPY's OSQP interface defaults (applied when not given).
        opts.setdefault("eps_abs", 1e-5)
        opts.setdefault("eps_rel", 1e-5)
        opts.setdefault("max_iter", 10000)
        opts.setdefault("polishing", True)
        opts.pop("use_quad_obj", None)
        self.settings_opts = opts
        self.n_eq = m0
        self.lower = np.full(self.cmap.m, -np.inf)
        self.solver: Any = None
        self.prev: tuple[np.ndarray, np.ndarray] | None = None

    def _bounds(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u = values[self.sl["b"]].copy()
        lo = self.lower.copy()
        lo[:self.n_eq] = u[:self.n_eq]
        return lo, u

    def solve(self, values: np.ndarray, warm: bool) -> _Raw:
        sl = self.sl
        if self.solver is None or not warm:
            A, P = self.cmap.matrices(values)
            lo, u = self._bounds(values)
            self.solver = self._osqp.OSQP()
            self.solver.setup(P, values[sl["q"]].copy(), A, lo, u, verbose=False,
                              **self.settings_opts)
        else:
            args: dict[str, np.ndarray] = {}
            if "q" in self.update_keys:
                args["q"] = values[sl["q"]].copy()
            if "b" in self.update_keys:
                args["l"], args["u"] = self._bounds(values)
            if "A" in self.update_keys:
                args["Ax"] = values[sl["A"]].copy()
            if "P" in self.update_keys:
                args["Px"] = values[sl["P"]].copy()
            if args:
                self.solver.update(**args)
            if self.prev is not None:
                self.solver.warm_start(x=self.prev[0], y=self.prev[1])
        res = self.solver.solve(raise_error=False)
        info = res.info
        status = self.status_map.get(info.status_val, cp.SOLVER_ERROR)
        x = np.array(res.x, dtype=float)
        self.prev = (x, np.array(res.y, dtype=float)) if status == cp.OPTIMAL else None
        return _Raw(status, x, float(info.obj_val), float(info.run_time), int(info.iter),
                    str(info.status))

    def reset(self) -> None:
        self.solver = None
        self.prev = None


class _Scs(_SolverAdapter):
    """SCS, warm-started from the last optimal solution (CVXPY's rule).

    SCS can update only ``b`` and ``c`` in place: with ``A`` and ``P`` fixed one workspace
    is reused, else (GMPC: the linearized dynamics vary along the reference) a new
    workspace is set up each step.
    """

    def __init__(self, *args: Any) -> None:
        super().__init__(*args)
        import scs
        from cvxpy.reductions.solvers.conic_solvers.scs_conif import SCS, dims_to_solver_dict

        self._scs = scs
        self.cone = dims_to_solver_dict(self.prog.cone_dims)
        self.settings_opts = SCS.parse_solver_options(dict(self.opts))
        self.settings_opts["verbose"] = False
        self.fixed_matrices = not ({"A", "P"} & set(self.cmap.varying))
        self.solver: Any = None
        self.prev: dict[str, np.ndarray] | None = None

    def solve(self, values: np.ndarray, warm: bool) -> _Raw:
        sl = self.sl
        b, c = values[sl["b"]].copy(), values[sl["q"]].copy()
        start: dict[str, Any] = {}
        if warm and self.prev is not None:
            start = dict(self.prev)
        if self.fixed_matrices and self.solver is not None:
            self.solver.update(b=b, c=c)
        else:
            A, P = self.cmap.matrices(values)
            self.solver = self._scs.SCS({"P": P, "A": A, "b": b, "c": c}, self.cone,
                                        **self.settings_opts)
        res = self.solver.solve(warm_start=bool(start), **start)
        info = res["info"]
        status = self.status_map.get(info["status_val"], cp.SOLVER_ERROR)
        self.prev = ({k: np.array(res[k], dtype=float) for k in ("x", "y", "s")}
                     if status == cp.OPTIMAL else None)
        return _Raw(status, np.array(res["x"], dtype=float), float(info["pobj"]),
                    float(info["solve_time"]) / 1000.0, int(info["iter"]), str(info["status"]))

    def reset(self) -> None:
        self.solver = None
        self.prev = None


_ADAPTERS: dict[str, type[_SolverAdapter]] = {"CLARABEL": _Clarabel, "OSQP": _Osqp,
                                              "SCS": _Scs}


def _signs(solver: str, prog: Any) -> tuple[np.ndarray, np.ndarray]:
    """Row signs of ``A`` and of the right-hand side in the solver's convention."""
    m, m0 = prog.constr_size, prog.cone_dims.zero
    if solver == "OSQP":  # QpSolver: A_eq = A[:m0], b_eq = -b[:m0]; F = -A[m0:], g = b[m0:]
        row = np.where(np.arange(m) < m0, 1.0, -1.0)
        return row, -row
    return -np.ones(m), np.ones(m)  # ConicSolver: -A x + s = b


def _reference_data(solver: str, data: dict[str, Any]) -> dict[str, np.ndarray]:
    """The dense solver data CVXPY's interface would pass (for the build-time check)."""
    P = data.get("P")
    P = np.triu(P.toarray()) if P is not None else None
    if solver == "OSQP":
        return {"A": sp.vstack([data["A"], data["F"]]).toarray(),
                "b": np.concatenate([data["b"], data["G"]]), "q": data["q"], "P": P}
    return {"A": data["A"].toarray(), "b": data["b"], "q": data["c"], "P": P}


class FastSolver:
    """One control step: a buffered CasADi call for ``θ`` and the data, then the solver.

    Args:
        theta_fn: CasADi function ``(x_init (nx,), params (np, N + 1)) -> θ`` (the CVXPY
            parameter's value).
        prog: CVXPY's cached ``ParamConeProg`` of the problem.
        chain: The solving chain CVXPY built for it.
        inverse: The inverse data ``get_problem_data`` returned.
        solver: CVXPY solver name (one of :data:`FAST_SOLVERS`).
        opts: Solver options (as given to CVXPY).
        theta: The ``cvxpy.Parameter`` that ``θ`` fills.
        variables: The CVXPY variables to read back (e.g. ``U``, ``X``).

    Raises:
        FastPathUnavailableError: Unsupported solver, cones, variable bounds or parameters.

    """

    def __init__(self, theta_fn: ca.Function, prog: Any, chain: Any, inverse: list[Any],
                 solver: str, opts: dict[str, Any], theta: cp.Parameter,
                 variables: list[cp.Variable]) -> None:
        if solver not in _ADAPTERS:
            raise FastPathUnavailableError(f"no fast path for solver {solver}")
        if any(type(c) not in (Zero, NonNeg) for c in prog.constraints):
            raise FastPathUnavailableError("cones other than zero/nonnegative")
        if prog.lower_bounds is not None or prog.upper_bounds is not None:
            raise FastPathUnavailableError("variable bounds in the cone program")
        if prog.is_mixed_integer():
            raise FastPathUnavailableError("integer variables")
        p = theta.size
        if prog.param_id_to_col.get(theta.id) != 0 or prog.total_param_size != p:
            raise FastPathUnavailableError("parameters other than theta")
        self.solver_name = solver
        self.theta = theta
        row_sign, rhs_sign = _signs(solver, prog)
        self.cmap = ConeDataMap(prog, row_sign, rhs_sign)
        self.sl = self.cmap.slices
        self._index = self._variable_index(prog, chain, inverse, variables)
        # One CasADi function: (x_init, params) -> (θ, solver data values).
        x0 = ca.MX.sym("x_init", theta_fn.size1_in(0))
        prm = ca.MX.sym("params", *theta_fn.size_in(1))
        th = theta_fn(x0, prm)
        M = self.cmap.M
        vals = ca.mtimes(_to_casadi(sp.csc_array(M[:, :p])), ca.vec(th))
        vals = vals + ca.DM(M[:, [p]].toarray())
        self._fn = ca.Function("cvxpy_step_data", [x0, prm], [th, vals])
        self._x0 = np.zeros(theta_fn.numel_in(0))
        self._prm = np.zeros(theta_fn.numel_in(1))
        self._th = np.zeros(p)
        self._vals = np.zeros(M.shape[0])
        self._buf, self._eval = bind(self._fn, (self._x0, self._prm), (self._th, self._vals))
        status_map = chain.solver.STATUS_MAP
        self.adapter = _ADAPTERS[solver](self.cmap, prog, opts, status_map)

    @staticmethod
    def _variable_index(prog: Any, chain: Any, inverse: list[Any],
                        variables: list[cp.Variable]) -> list[np.ndarray]:
        """Index arrays into the cone-program vector of each variable, shaped like it.

        A synthetic solution ``x = 0, 1, 2, ...`` is inverted through CVXPY's reduction
        chain (without the solver step), so the map is the one CVXPY itself applies.
        """
        sol = Solution(cp.OPTIMAL, 0.0, {prog.x.id: np.arange(prog.x.size, dtype=float)},
                       {}, {})
        for red, inv in reversed(list(zip(chain.reductions[:-1], inverse[:-1],
                                          strict=True))):
            sol = red.invert(sol, inv)
        out = []
        for v in variables:
            val = sol.primal_vars.get(v.id)
            if val is None:
                raise FastPathUnavailableError(f"variable {v.name()} not in the cone program")
            idx = np.rint(np.reshape(val, v.shape, order="F")).astype(np.int64)
            if not np.array_equal(idx.astype(float), np.reshape(val, v.shape, order="F")):
                raise FastPathUnavailableError(f"variable {v.name()} is not a plain slice")
            out.append(idx)
        return out

    def check(self, data: dict[str, Any], theta_value: np.ndarray, tol: float = 1e-12) -> None:
        """Compare the map with CVXPY's own solver data for the same ``θ``.

        Raises:
            FastPathUnavailableError: They differ (a convention this module does not know).

        """
        vals = self.cmap.evaluate(np.ravel(theta_value, order="F"))
        A, P = self.cmap.matrices(vals)
        ref = _reference_data(self.solver_name, data)
        mine = {"A": A.toarray(), "b": vals[self.sl["b"]], "q": vals[self.sl["q"]],
                "P": P.toarray()}
        for key, want in ref.items():
            if want is None:
                want = np.zeros((self.cmap.n, self.cmap.n))
            if not np.allclose(mine[key], want, rtol=tol, atol=tol):
                raise FastPathUnavailableError(f"solver data {key} differs from CVXPY's")

    def check_step_function(self, rng: np.random.Generator, tol: float = 1e-12) -> None:
        """Compare the buffered CasADi step function with :meth:`ConeDataMap.evaluate`.

        Raises:
            FastPathUnavailableError: They differ.

        """
        self.set_data(rng.uniform(-1.0, 1.0, self._x0.size),
                      rng.uniform(-1.0, 1.0, self._prm.size))
        want = self.cmap.evaluate(self._th)
        if not np.allclose(self._vals, want, rtol=tol, atol=tol, equal_nan=True):
            raise FastPathUnavailableError("the CasADi step function differs from the map")

    def reset(self) -> None:
        """Drop the persistent solver and its warm start."""
        self.adapter.reset()

    def set_data(self, x_init: np.ndarray, params: np.ndarray) -> None:
        """Evaluate ``θ`` and the solver data for this step (one buffered CasADi call).

        Also stores ``θ`` in the CVXPY parameter, so ``problem`` reflects the step.

        Args:
            x_init: Initial state ``(nx,)``.
            params: Stage parameters ``(N + 1, np)``.

        Raises:
            ValueError: Wrong sizes.

        """
        self._x0[:] = x_init
        self._prm[:] = np.ravel(params)  # row-major (N+1, np) == column-major (np, N+1)
        self._eval()
        self.theta.save_value(np.reshape(self._th, self.theta.shape, order="F").copy())

    def run(self, warm: bool) -> tuple[str, list[np.ndarray] | None, float, _Raw]:
        """Solve with the data of the last :meth:`set_data`.

        Args:
            warm: Whether warm-starting from the previous solve is allowed.

        Returns:
            CVXPY status, the variables' values (``None`` without a solution), the
            objective value including CVXPY's constant offset, and the raw run.

        """
        vals = self._vals
        raw = self.adapter.solve(vals, warm)
        if raw.status not in cp.settings.SOLUTION_PRESENT or raw.x is None:
            return raw.status, None, float("nan"), raw
        x = raw.x
        return raw.status, [x[i] for i in self._index], raw.obj + float(vals[self.sl["d"]][0]), raw

    def solve(self, x_init: np.ndarray, params: np.ndarray, warm: bool
              ) -> tuple[str, list[np.ndarray] | None, float, _Raw]:
        """:meth:`set_data` then :meth:`run`."""
        self.set_data(x_init, params)
        return self.run(warm)


def build_fast(problem: cp.Problem, solver: str, opts: dict[str, Any], theta_fn: ca.Function,
               theta: cp.Parameter, variables: list[cp.Variable]) -> FastSolver:
    """Build the fast path of a DPP ``problem`` whose only parameter is ``theta``.

    Calls ``problem.get_problem_data`` once (CVXPY canonicalizes and caches the
    parametrized cone program), builds the :class:`FastSolver` from its tensors and checks
    its data against CVXPY's for a random ``θ``, and its CasADi step function against the
    map (``theta``'s value is restored).

    Raises:
        FastPathUnavailableError: The fast path does not apply (the caller uses CVXPY's path).

    """
    if solver not in _ADAPTERS:
        raise FastPathUnavailableError(f"no fast path for solver {solver}")
    saved = theta.value
    try:
        rng = np.random.default_rng(0)
        probe = rng.uniform(-1.0, 1.0, theta.shape)
        theta.value = probe
        data, chain, inverse = problem.get_problem_data(solver, solver_opts=dict(opts))
        prog = data[cp.settings.PARAM_PROB]
        fast = FastSolver(theta_fn, prog, chain, inverse, solver, opts, theta, variables)
        fast.check(data, probe)
        fast.check_step_function(rng)
    finally:
        theta.value = saved
    return fast

