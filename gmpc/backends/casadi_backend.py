"""CasADi backend: multiple-shooting transcription of a StageModel, built once.

Decision vector ``w = [x_0, u_0, x_1, u_1, ..., u_{N-1}, x_N]`` (stage-interleaved, as
structure-exploiting solvers expect), constraints ``g = [x_0 - x_init,
x_{k+1} - f(x_k, u_k, p_k)] = 0``, input bounds on ``u_k``, parameter vector
``P = [x_init, p_0, ..., p_N]``. A convex model goes to ``casadi.qpsol`` (qpOASES, OSQP,
DAQP, PIQP, ProxQP, HPIPM, QRQP, HiGHS) or any NLP solver; a nonconvex one to
``casadi.nlpsol`` (IPOPT, SQP method with a QP subsolver, FATROP).
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import sys
import time
from collections.abc import Callable, Iterator
from typing import Any

import casadi as ca
import numpy as np

from gmpc.backends.base import CompiledProblem, SolveResult, unsupported
from gmpc.backends.buffers import BufferedStep, bind
from gmpc.backends.codegen import compiled
from gmpc.backends.codegen_policy import COMPILED_BY_DEFAULT, split_codegen, wants_codegen
from gmpc.backends.condensing import _slack_maker, affine_rollout, condensed_qp, rollout
from gmpc.backends.kkt import checked, kkt_residual, nlp_residual_function, tolerance
from gmpc.backends.registry import CASADI_NLP_SOLVERS, CASADI_QP_SOLVERS, RTI_FROM_HORIZON
from gmpc.backends.terms import TermFunctions
from gmpc.errors import NotConvexError, unknown_name
from gmpc.ocp import (
    OCP,
    InputRateConstraint,
    InputRateCost,
    PathConstraint,
    TerminalConstraint,
)
from gmpc.status import Status, from_casadi

__all__ = ["CasadiProblem", "FusedStep", "default_options", "STRUCTURED", "DAQP_EXIT",
           "status_of"]

#: Solvers that read the stage structure of the multiple-shooting QP/NLP themselves and so
#: take stage-separable OCPs only (:attr:`gmpc.ocp.OCP.stage_separable`).
STRUCTURED = ("hpipm", "fatrop")


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence C-level stdout (qpOASES prints a licence banner when it is created)."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # no real fd (captured): nothing to do
        yield
        return
    sys.stdout.flush()
    _libc_flush()
    saved = os.dup(fd)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), fd)
        try:
            yield
        finally:
            _libc_flush()
            os.dup2(saved, fd)
            os.close(saved)


def _libc_flush() -> None:
    """Flush C stdio buffers so silenced output does not surface later."""
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # pragma: no cover - no libc
        pass


def _merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in extra.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def default_options(solver: str, horizon: int, nx: int, nu: int) -> dict[str, Any]:
    """Quiet, tight-tolerance defaults per plugin (user options are merged on top)."""
    common: dict[str, Any] = {"print_time": False, "record_time": True}
    qp_common = dict(common, error_on_fail=False)
    table: dict[str, dict[str, Any]] = {
        "qpoases": dict(qp_common, printLevel="none", sparse=False),
        "osqp": dict(qp_common, warm_start_primal=True,
                     osqp={"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9,
                           "max_iter": 20000, "polishing": False}),
        "daqp": dict(qp_common),
        # delta_init 1e-6 (PIQP's default is 1e-4): with the default, 10 of 300 Fig. 5 steps
        # of the multiple-shooting QP came back "primal infeasible" at N = 10.
        "piqp": dict(qp_common, piqp={"verbose": False, "eps_abs": 1e-10, "eps_rel": 1e-10,
                                       "eps_duality_gap_abs": 1e-12,
                                       "eps_duality_gap_rel": 1e-12, "delta_init": 1e-6}),
        "proxqp": dict(qp_common, proxqp={"eps_abs": 1e-10, "max_iter": 10000,
                                          "verbose": False}),
        "hpipm": dict(qp_common, N=horizon, nx=[nx] * (horizon + 1), nu=[nu] * horizon + [0],
                      ng=[nx] + [0] * horizon),
        "highs": dict(qp_common, highs={"output_flag": False}),
        "ipopt": dict(common, error_on_fail=False,
                      ipopt={"print_level": 0, "sb": "yes", "tol": 1e-10,
                             "acceptable_tol": 1e-8, "max_iter": 500}),
        "sqpmethod": dict(common, error_on_fail=False, qpsol="qpoases",
                          qpsol_options={"printLevel": "none", "print_time": False,
                                         "error_on_fail": False, "sparse": False},
                          print_header=False, print_iteration=False, print_status=False,
                          tol_pr=1e-10, tol_du=1e-10, max_iter=100),
        # SQP-RTI's one QP per step goes to PIQP: on the Fig. 5 circle, the butterfly, a
        # far start and a heading error of pi it had no failures, 1.5x less time than
        # dense qpOASES and closed-loop RMSE closer to the converged NLP.
        "sqp_rti": dict(common, error_on_fail=False, qpsol="piqp",
                        print_header=False, print_iteration=False, print_status=False,
                        max_iter=1),
        "fatrop": dict(common, error_on_fail=False, structure_detection="auto",
                       equality=[True] * ((horizon + 1) * nx),
                       expand=True, fatrop={"print_level": 0, "tol": 1e-10}),
    }
    table["sqp_rti"]["qpsol_options"] = {k: v for k, v in table["piqp"].items()
                                         if k not in ("print_time", "record_time")}
    if solver not in table:
        raise unknown_name("solver", solver, table)
    return table[solver]


class CasadiProblem(CompiledProblem):
    """An OCP transcribed once into a CasADi qpsol/nlpsol with parameters.

    Transcriptions:

    * ``multiple`` shooting (default for NLP solvers and HPIPM): states and inputs are
      decision variables, stage-interleaved, with the dynamics as equality constraints;
      slacks of soft constraints follow the last state, constraint rows follow the
      dynamics;
    * ``condensed`` (default for the other QP solvers): states are eliminated by
      rolling the dynamics forward from ``x_init``; the decision vector is the inputs
      (and the slacks) only. For affine dynamics this is the same QP, smaller and dense
      (:mod:`gmpc.backends.condensing`).

    Parameter vector ``P = [x_init, p_0, ..., p_N]`` (and ``u_prev`` last when the OCP has
    input-rate terms). With ``lift`` the OCP's diagonal weights are stage data appended to
    each ``p_k`` (:mod:`gmpc.backends.lifting`; :meth:`solve` appends them to the
    caller's); by default they are constants of the graph: lifted, CasADi groups the
    constant factors of a product differently (a last-bit change of the QP data), and the
    pinned closed loops are those of the constant weights.
    """

    backend = "casadi"

    def __init__(self, ocp: OCP, solver: str, options: dict[str, Any], *,
                 transcription: str | None = None, lift: bool = False) -> None:
        t0 = time.perf_counter()
        super().__init__(ocp, solver, options)
        name = ocp.name
        if solver not in CASADI_QP_SOLVERS + CASADI_NLP_SOLVERS:
            raise unknown_name("solver", solver, CASADI_QP_SOLVERS + CASADI_NLP_SOLVERS)
        why = ocp.nonlinearity()
        convex = why is None
        if not convex and solver in CASADI_QP_SOLVERS:
            raise NotConvexError("solver", f"{solver!r} is a QP solver but {name!r} is an NLP "
                                           f"({why}); use one of {', '.join(CASADI_NLP_SOLVERS)}")
        if solver in STRUCTURED and not ocp.stage_separable:
            term = next(t.name for t in ocp.costs + ocp.constraints
                        if isinstance(t, (InputRateCost, InputRateConstraint, PathConstraint,
                                          TerminalConstraint)))
            able = [s for s in CASADI_QP_SOLVERS + CASADI_NLP_SOLVERS if s not in STRUCTURED]
            raise unsupported(f"term {term!r}", f"solver {solver!r} (stage structure only: "
                                                f"stage costs and the input box)",
                              f"one of {', '.join(able)} or backend 'cvxpy'")
        self.qp = solver in CASADI_QP_SOLVERS
        if transcription is None:
            transcription = "condensed" if self.qp and solver != "hpipm" else "multiple"
        if transcription not in ("multiple", "condensed"):
            raise unknown_name("transcription", transcription, ["multiple", "condensed"])
        if transcription == "condensed" and solver in STRUCTURED:
            raise NotConvexError("transcription", f"{solver!r} needs the multiple-shooting "
                                                  "structure; use transcription 'multiple'")
        self.transcription = transcription
        codegen, plugin_options = split_codegen(self.options)
        #: tolerance of the scaled KKT residual checked after every solve
        #: (``solver_options.kkt_tol``, :mod:`gmpc.backends.kkt`)
        self.kkt_tol, plugin_options = tolerance(plugin_options)
        # the dense QP's C grows with N² (a first compile of about 6 s at N = 19, a
        # minute at N = 30): by default compiled below the horizon from which the
        # default QP is the RTI's Riccati step
        by_default = (solver in COMPILED_BY_DEFAULT and transcription == "condensed"
                      and self.horizon < RTI_FROM_HORIZON)
        #: whether the fused step is compiled to C (``solver_options.codegen``; by default
        #: for the condensed QP of the plugins in ``COMPILED_BY_DEFAULT``)
        self.codegen = wants_codegen(codegen, by_default)
        if lift:  # the diagonal weights as stage data (gmpc.backends.lifting)
            ocp = self._lift(ocp)
        N, nx, nu, npar = self.horizon, self.nx, self.nu, self.np
        F = self.model.functions()["f"]
        terms = TermFunctions(ocp)
        x_init = ca.SX.sym("x_init", nx)
        ps = ca.SX.sym("p", npar, N + 1)
        u_prev = ca.SX.sym("u_prev", nu) if ocp.needs_u_prev else None
        us = [ca.SX.sym(f"u{k}", nu) for k in range(N)]
        condensed = transcription == "condensed"
        P = ca.vertcat(x_init, ca.vec(ps), *([u_prev] if u_prev is not None else []))
        self._qp_data: ca.Function | None = None
        lbg_rows, ubg_rows = np.zeros(0), np.zeros(0)
        if condensed and self.qp:  # dense QP data by the condensing recursion
            cqp = condensed_qp(ocp, x_init, ps, u_prev, self.slack_min_l2(solver))
            self._qp_data = ca.Function("qp_data", [P],
                                        [cqp.H, cqp.g, cqp.c, cqp.A, cqp.lba, cqp.uba, cqp.dyn])
            dyn = cqp.dyn
            w, g, J, slacks = cqp.w, ca.SX(0, 1), ca.SX(0), cqp.slacks
            xs, U = cqp.xs, cqp.U
        else:
            U = ca.vertcat(*us)
            xs = (rollout(ocp, x_init, us, ps) if condensed
                  else [ca.SX.sym(f"x{k}", nx) for k in range(N + 1)])
            rows = terms.constraint_rows(xs, us, ps, u_prev, _slack_maker())
            slacks = rows.slacks
            J = terms.objective(xs, us, ps, u_prev)
            if slacks:
                J += terms.slack_penalty(slacks, self.slack_min_l2(solver))
            g_rows, lbg_rows, ubg_rows = rows.stacked()
            svars = [b.sym for b in slacks]
            if condensed:
                w, g = ca.vertcat(*us, *svars), g_rows
            else:
                g_list = [xs[0] - x_init] + [xs[k + 1] - F(xs[k], us[k], ps[:, k])
                                             for k in range(N)]
                if solver == "hpipm":  # stage rows: [dynamics_0, x_0 constraint, dynamics_1..]
                    g_list = [g_list[1], g_list[0]] + g_list[2:]
                w = ca.vertcat(*[v for k in range(N) for v in (xs[k], us[k])], xs[N], *svars)
                g = ca.vertcat(*g_list, g_rows)
        self.slack_layout = [(b.name, b.stage, int(b.sym.numel())) for b in slacks]
        n_slack = sum(n for _, _, n in self.slack_layout)
        self.nw_core = N * nu if condensed else N * (nx + nu) + nx
        #: ``(x_init, U, dyn) -> X`` for the dense QP (its dynamics' coefficients come
        #: out of the QP data: the fused steps roll a solution out without evaluating the
        #: model again); ``None`` otherwise
        self._affine_rollout: ca.Function | None = None
        if condensed and self._qp_data is not None:
            self._affine_rollout = affine_rollout(nx, nu, N, dyn.sparsity())
            self._rollout = ca.Function("rollout", [x_init, U, ca.vec(ps)],
                                        [self._affine_rollout(x_init, U, dyn)])
        elif condensed:
            self._rollout = ca.Function("rollout", [x_init, U, ca.vec(ps)],
                                        [ca.horzcat(*xs)])
        if condensed:
            lbx, ubx = np.tile(self.u_min, N), np.tile(self.u_max, N)
        else:
            lb = np.full((N + 1, nx + nu), -np.inf)
            ub = np.full((N + 1, nx + nu), np.inf)
            lb[:N, nx:], ub[:N, nx:] = self.u_min, self.u_max
            lbx, ubx = lb.ravel()[:self.nw_core], ub.ravel()[:self.nw_core]
        lbx = np.concatenate([lbx, np.zeros(n_slack)])
        ubx = np.concatenate([ubx, np.full(n_slack, np.inf)])
        prob = {"x": w, "p": P, "f": J, "g": g}
        defaults = default_options(solver, N, nx, nu)
        sub = self.options.get("qpsol")
        if solver in ("sqpmethod", "sqp_rti") and sub and sub != defaults["qpsol"]:
            defaults["qpsol_options"] = {k: v for k, v in default_options(sub, N, nx, nu).items()
                                         if k not in ("print_time", "record_time")}
        if solver == "osqp" and ocp.general_constraints:
            # ADMM alone leaves ~1e-6 errors on active general constraints; the
            # active-set polish recovers the exact solution
            defaults = _merge(defaults, {"osqp": {"polishing": True}})
        opts = _merge(defaults, plugin_options)
        if str(opts.get("convexify_strategy", "")).lower() == "none":
            # CasADi knows no "none": the exact Hessian is the absence of the option (a
            # formulation's default strategy is switched off with "none")
            del opts["convexify_strategy"]
        if (solver in ("sqpmethod", "sqp_rti") and not convex
                and opts.get("qpsol") in self.NEEDS_CONVEX_QP
                and "convexify_strategy" not in opts):
            raise NotConvexError(
                "solver_options.qpsol",
                f"{opts['qpsol']!r} needs a positive definite QP Hessian, but the exact "
                f"Hessian of {name!r}'s Lagrangian can be indefinite (on the Fig. 5 circle "
                "SQP-RTI with DAQP reported success every step and tracked 0.5 m off); use "
                "qpsol 'piqp' (the sqp_rti default), 'qpoases' or 'osqp', or set "
                "convexify_strategy (e.g. 'regularize')")
        plugin = "sqpmethod" if solver == "sqp_rti" else solver
        self.rti = solver == "sqp_rti"
        # qpOASES inside an SQP prints working-set errors to stdout on hard QPs; silence it
        self._noisy = plugin == "sqpmethod" and opts.get("qpsol") == "qpoases"
        self.nw, self.ng = w.numel(), g.numel()
        self._name, self._plugin, self._opts, self._prob = name, plugin, opts, prob
        self.S, self._stats_of = self._new_solver(name)
        # Zero-copy call path: numpy arrays bound once to the solver's buffers; per step
        # only the parameter and initial-guess arrays are overwritten in place.
        n_dyn = self.ng - lbg_rows.size
        self._in = {"x0": np.zeros(self.nw), "p": np.zeros(P.numel()), "lbx": lbx.astype(float),
                    "ubx": ubx.astype(float),
                    "lbg": np.concatenate([np.zeros(n_dyn), lbg_rows]),
                    "ubg": np.concatenate([np.zeros(n_dyn), ubg_rows]),
                    "lam_x0": np.zeros(self.nw), "lam_g0": np.zeros(self.ng)}
        self.n_dyn = n_dyn
        self._n_par = (N + 1) * npar
        self._has_u_prev = ocp.needs_u_prev
        self._res = {n: np.zeros(self.S.numel_out(i)) for i, n in enumerate(self.S.name_out())}
        self._bind()
        #: the KKT residual of a qpsol/nlpsol solution, bound to the solver's buffers (the
        #: dense QP's wrapper outputs its own, ``kkt``); ``None`` for the dense QP
        self._kkt_fn: ca.Function | None = None
        self._kkt = np.full(1, np.nan)
        if self._qp_data is None:
            self._kkt_fn = nlp_residual_function(prob)
            self._kkt_buf, self._kkt_eval = bind(self._kkt_fn, [
                self._res["x"], self._in["p"], self._res["lam_x"], self._res["lam_g"],
                self._in["lbx"], self._in["ubx"], self._in["lbg"], self._in["ubg"]],
                [self._kkt])
        if condensed:
            self._xs = np.zeros((N + 1) * nx)
            self._rbuf, self._reval = bind(
                self._rollout, (self._in["p"][:nx], self._res["x"][:self.nw_core],
                                self._in["p"][nx:nx + self._n_par]), (self._xs,))
        self._mem = -1
        self.build_time_s = time.perf_counter() - t0

    def _new_solver(self, name: str, dyn: bool = False,
                    error_on_fail: bool | None = None) -> tuple[ca.Function, ca.Function]:
        """A fresh solver with the ``qpsol`` signature, and the function with its stats.

        The stats come from the same function, or from the conic inside the dense QP.
        ``dyn``: the dense QP's solver also outputs the dynamics' coefficients ``dyn``
        (for :attr:`_affine_rollout` in a fused step). ``error_on_fail``: override of the
        plugin option (a failed solve raises, or in generated C returns a nonzero code).
        """
        opts = (self._opts if error_on_fail is None
                else {**self._opts, "error_on_fail": error_on_fail})
        with quiet_stdout():
            if self._qp_data is None:
                make = ca.qpsol if self.qp else ca.nlpsol
                S = make(name, self._plugin, self._prob, opts)
                return S, S
            return _dense_qpsol(name, self._plugin, self._qp_data, self.nw, opts, dyn)

    def _bind(self) -> None:
        """Bind the numpy arrays to a buffered call of the current solver object."""
        with quiet_stdout():  # a new memory: qpOASES prints its banner here
            self._buf, self._eval = bind(self.S, [self._in[n] for n in self.S.name_in()],
                                         [self._res[n] for n in self.S.name_out()])
        self._mem = -1

    #: QP plugins that need a strictly convex Hessian, and the least quadratic weight they
    #: get on slacks of soft constraints. The L1 penalty stays exact (a feasible constraint
    #: keeps zero slack for any quadratic weight); only an active slack moves, by about
    #: ``2 s / l1`` relative. Smaller weights leave DAQP's dual active set so badly
    #: conditioned (slack curvature 1e-4 beside state weights 1e4) that it returned a
    #: suboptimal plan flagged optimal.
    STRICTLY_CONVEX = {"daqp": 1.0}

    @classmethod
    def slack_min_l2(cls, solver: str) -> float:
        """Least quadratic slack weight for ``solver`` (0: the exact L1 penalty)."""
        return cls.STRICTLY_CONVEX.get(solver, 0.0)

    #: QP plugins that silently return wrong steps on an indefinite SQP subproblem.
    NEEDS_CONVEX_QP = frozenset({"daqp"})

    #: Plugins that keep warm-start state of their own between calls (not only our x0/lam).
    STATEFUL = frozenset({"osqp", "proxqp", "sqpmethod", "sqp_rti", "highs"})

    def reset(self) -> None:
        """Forget every warm start, so the next solve equals one of a fresh problem.

        Zeroes the initial guesses; for plugins that keep state of their own
        (:attr:`STATEFUL`) the solver object is recreated (a few ms).
        """
        super().reset()
        for key in ("x0", "lam_x0", "lam_g0"):
            self._in[key][:] = 0.0
        if self.solver in self.STATEFUL and self._mem >= 0:  # only once it has been used
            self.S, self._stats_of = self._new_solver(self._name)
            self._bind()
        if self._fused is not None:
            self._fused.reset()

    def _find_memory(self) -> int:
        """The memory slot the buffer evaluates in (where its stats live)."""
        return _find_memory(self._stats_of)

    def _residual(self) -> float:
        """The scaled KKT residual of the solution in the output buffers (:attr:`_kkt`)."""
        if self._kkt_fn is None:
            self._kkt[0] = self._res["kkt"][0]
        else:
            self._kkt_eval()
        return float(self._kkt[0])

    def kkt_residual_of(self, sol: dict[str, Any], p: Any, lbx: Any, ubx: Any) -> Any:
        """The scaled KKT residual of a symbolic solve ``sol`` of :attr:`S` (a fused step)."""
        if self._kkt_fn is None:
            return sol["kkt"]
        return self._kkt_fn(sol["x"], p, sol["lam_x"], sol["lam_g"], lbx, ubx,
                            self._in["lbg"], self._in["ubg"])

    # ------------------------------------------------------------------ the control step
    def bind_initial_state(self, initial_state: Callable[[Any, Any], Any],
                           fuse: bool = True) -> None:
        """Set the pose map; for QP solvers also fuse the whole step into one call.

        The fused step (:class:`FusedStep`) traces ``initial_state`` with CasADi symbols;
        a map that cannot be traced, and NLP solvers (an NLP's warm start carries duals
        and an SQP-RTI's single iteration is not a failure), keep the step-by-step path
        of :meth:`CompiledProblem.step`. Both give the same numbers.
        """
        super().bind_initial_state(initial_state, fuse)
        self._fused = None
        if self.qp and fuse and traceable(initial_state):
            self._fused = FusedStep(self, initial_state)  # any error here is a bug: raised

    _fused: FusedStep | None = None

    @property
    def fused_step(self) -> FusedStep | None:
        """The fused step bound by :meth:`bind_initial_state` (``None`` when unfused)."""
        return self._fused

    #: Constraint violation below which a stalled NLP iterate counts as feasible.
    FEASIBILITY_TOL = 1e-6

    def _feasible(self, res: dict[str, np.ndarray]) -> bool:
        """Whether the solver's ``g`` meets the bounds to :attr:`FEASIBILITY_TOL`."""
        g, lo, hi = res["g"], self._in["lbg"], self._in["ubg"]
        viol = np.maximum(lo - g, g - hi)
        return bool(viol.size == 0 or float(np.max(viol)) <= self.FEASIBILITY_TOL)

    # ------------------------------------------------------------------ layout
    def _pack(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Decision vector of a guess (slacks zero)."""
        w = np.zeros(self.nw)
        if self.transcription == "condensed":
            w[:self.nw_core] = u.ravel()
            return w
        N, nx, nu = self.horizon, self.nx, self.nu
        full = np.empty((N + 1, nx + nu))
        full[:, :nx] = x
        full[:N, nx:] = u
        w[:self.nw_core] = full.ravel()[:self.nw_core]
        return w

    def _unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        N, nx, nu = self.horizon, self.nx, self.nu
        core = w[:self.nw_core]
        if self.transcription == "condensed":
            self._reval()
            return self._xs.reshape(N + 1, nx).copy(), core.reshape(N, nu).copy()
        full = np.concatenate([core, np.zeros(nu)]).reshape(N + 1, nx + nu)
        return full[:, :nx].copy(), full[:N, nx:].copy()

    def slacks(self, w: np.ndarray) -> dict[str, np.ndarray]:
        """Slack values of each soft constraint in a decision vector, stages stacked."""
        out: dict[str, list[np.ndarray]] = {}
        i = self.nw_core
        for name, _, n in self.slack_layout:
            out.setdefault(name, []).append(np.maximum(w[i:i + n], 0.0))
            i += n
        return {k: np.concatenate(v) for k, v in out.items()}

    def _set_params(self, target: np.ndarray, params: np.ndarray,
                    u_prev: np.ndarray | None) -> None:
        """Write the stage parameters (and ``u_prev``) into a parameter buffer."""
        n = self._n_par
        if self.theta.size:  # the caller's columns, then the weights (lifting)
            stages = target[:n].reshape(self.horizon + 1, self.np)
            stages[:, :self.np_data] = params
            stages[:, self.np_data:] = self.theta
        else:
            target[:n] = params.ravel()
        if self._has_u_prev:
            target[n:] = self._u_prev(u_prev)

    def solve(self, x_init: np.ndarray, params: np.ndarray, guess: SolveResult | None = None,
              u_prev: np.ndarray | None = None) -> SolveResult:
        """Solve once; see :class:`~gmpc.backends.base.CompiledProblem`."""
        t0 = time.perf_counter()
        inp, res = self._in, self._res
        nx = self.nx
        inp["p"][:nx] = x_init
        self._set_params(inp["p"][nx:], params, u_prev)
        if guess is not None:
            inp["x0"][:] = self._pack(guess.x, guess.u)
            if not self.qp and "lam_g" in guess.warm:
                inp["lam_x0"][:] = guess.warm["lam_x"]
                inp["lam_g0"][:] = guess.warm["lam_g"]
            else:  # a primal guess only: no stale duals from an earlier solve
                inp["lam_x0"][:] = 0.0
                inp["lam_g0"][:] = 0.0
        else:
            inp["x0"][:] = 0.0
            inp["lam_x0"][:] = 0.0
            inp["lam_g0"][:] = 0.0
        try:
            if self._mem < 0:
                with quiet_stdout():
                    self._eval()
                self._mem = self._find_memory()
            elif self._noisy:
                with quiet_stdout():
                    self._eval()
            else:
                self._eval()
            stats = self._stats_of.stats(self._mem)
            status = checked(status_of(stats), self._residual(), self.kkt_tol)
            if self.rti and status is Status.MAX_ITER:  # one iteration is the design
                status = Status.OPTIMAL_INACCURATE
            elif (not status.ok and not self.qp
                  and stats.get("return_status") == "Search_Direction_Becomes_Too_Small"
                  and self._feasible(res)):
                # the step fell below min_step_size before tol_pr/tol_du were met: a
                # stationary point to the precision reachable, usable if it is feasible
                status = Status.OPTIMAL_INACCURATE
        except RuntimeError as exc:  # a plugin that raises despite error_on_fail=False
            n = self.horizon
            return SolveResult(Status.ERROR, np.full((n, self.nu), np.nan),
                               np.full((n + 1, self.nx), np.nan), float("nan"),
                               time.perf_counter() - t0, native_status=str(exc)[:200])
        w = res["x"]
        x, u = self._unpack(w)
        if status.ok and not math.isfinite(w.sum()):
            status = Status.NUMERICAL_ERROR
        warm = {}
        if not self.qp:
            block = self.nx + self.nu if self.transcription == "multiple" else self.nu
            lam_g = res["lam_g"].copy()
            if self.n_dyn:
                lam_g[:self.n_dyn] = _shift_blocks(lam_g[:self.n_dyn], self.nx)
            lam_x = res["lam_x"].copy()
            lam_x[:self.nw_core] = _shift_blocks(lam_x[:self.nw_core], block)
            warm = {"lam_x": lam_x, "lam_g": lam_g if self.ng else np.zeros(0)}
        return SolveResult(
            status=status, u=u, x=x, cost=float(res["f"][0]), slack=self.slacks(w),
            wall_time_s=time.perf_counter() - t0, kkt_residual=float(self._kkt[0]),
            solver_time_s=_solver_time(stats),
            iterations=int(stats.get("iter_count", stats.get("n_iter", -1)) or -1),
            native_status=str(stats.get("return_status", "")), warm=warm,
        )


def traceable(initial_state: Callable[[Any, Any], Any]) -> bool:
    """Whether ``initial_state(pose, ref_inv)`` can be traced with CasADi symbols.

    A fused step needs the pose map as part of its graph; a map written for numpy only
    keeps the step-by-step path. Only this trace is guarded: an error while building the
    fused step itself is raised, never turned into a silently slower controller.
    """
    X, Ri = ca.SX.sym("pose", 3, 3), ca.SX.sym("ref_inv", 3, 3)
    try:
        ca.Function("x_init", [X, Ri], [ca.vec(initial_state(X, Ri))])
    except (TypeError, ValueError, AttributeError, RuntimeError, NotImplementedError):
        return False
    return True


def _dense_qpsol(name: str, plugin: str, qp_data: ca.Function, nw: int,
                 opts: dict[str, Any], dyn: bool = False) -> tuple[ca.Function, ca.Function]:
    """A ``qpsol``-signature function solving the condensed QP.

    ``(H, g, c, A, lba, uba, dyn) = qp_data(p)`` (see :mod:`gmpc.backends.condensing`):
    ``min ½ wᵀHw + gᵀw + c`` over the box and ``lba ≤ A w ≤ uba``. Returns the wrapper
    and the ``casadi.conic`` inside it (whose stats report the solve). Beyond the
    ``qpsol`` outputs, ``kkt`` is the solution's scaled KKT residual
    (:func:`gmpc.backends.kkt.kkt_residual`). With ``dyn`` the wrapper has one more
    output, ``dyn``, the dynamics' coefficients.
    """
    conic = ca.conic(f"{name}_qp", plugin, {"h": qp_data.sparsity_out(0),
                                             "a": qp_data.sparsity_out(3)}, opts)
    x0, lam_x0 = ca.MX.sym("x0", nw), ca.MX.sym("lam_x0", nw)
    p = ca.MX.sym("p", qp_data.nnz_in(0))
    lbx, ubx = ca.MX.sym("lbx", nw), ca.MX.sym("ubx", nw)
    lbg, ubg, lam_g0 = ca.MX.sym("lbg", 0), ca.MX.sym("ubg", 0), ca.MX.sym("lam_g0", 0)
    H, g, c, A, lba, uba, coeffs = qp_data(p)
    if A.size1():
        sol = conic(h=H, g=g, a=A, lba=lba, uba=uba, lbx=lbx, ubx=ubx, x0=x0, lam_x0=lam_x0)
    else:
        sol = conic(h=H, g=g, a=ca.MX(0, nw), lbx=lbx, ubx=ubx, x0=x0, lam_x0=lam_x0)
    empty = ca.MX(0, 1)
    extra = [coeffs] if dyn else []
    w = sol["x"]
    if A.size1():
        Aw, jt = ca.mtimes(A, w), ca.mtimes(A.T, sol["lam_a"])
    else:
        Aw, jt, lba, uba = ca.MX(0, 1), ca.MX.zeros(nw), ca.MX(0, 1), ca.MX(0, 1)
    kkt = kkt_residual([ca.mtimes(H, w), g], jt, sol["lam_x"], sol["lam_a"] if A.size1()
                       else ca.MX(0, 1), w, Aw, lbx, ubx, lba, uba)
    F = ca.Function(name, [x0, p, lbx, ubx, lbg, ubg, lam_x0, lam_g0],
                    [w, sol["cost"] + c, empty, sol["lam_x"], empty, ca.MX.zeros(p.numel()),
                     kkt, *extra],
                    ["x0", "p", "lbx", "ubx", "lbg", "ubg", "lam_x0", "lam_g0"],
                    ["x", "f", "g", "lam_x", "lam_g", "lam_p", "kkt",
                     *(["dyn"] if dyn else [])])
    return F, conic


def _find_memory(S: ca.Function) -> int:
    """The memory slot a buffered call of ``S`` evaluated in (where its stats live)."""
    for mem in range(16):
        try:
            S.stats(mem)
            return mem
        except RuntimeError:
            continue
    raise RuntimeError(f"cannot find the statistics of the buffered call of {S.name()!r}")


class FusedStep(BufferedStep):
    """One control step of a QP controller as a single buffered CasADi call.

    ``(pose, ref_pose_inv, params, w0) -> (w, states, cost)``: the initial state
    ``x_init = initial_state(pose, ref_pose_inv)`` (traced from the formulation's own
    formula), the QP data and the QP solve all run inside one CasADi function, so a step
    costs one C call plus a few numpy slice copies. The numbers equal
    :meth:`CasadiProblem.solve` on the same data (same solver, same options, same warm
    start); tests pin it to 1e-9.

    Per step: write the pose and the parameter window with :meth:`solve`; the previous
    solution is shifted in place into the initial guess (``warm=True``) or a guess is
    set with :meth:`set_guess`. Results are views into the output buffers (valid until
    the next call): :attr:`u` ``(N, nu)``, :attr:`x` ``(N + 1, nx)``, :attr:`cost`.

    The status, solver time and iterations come from the solver's statistics, read
    after every call (about 15 us of the step).

    Args:
        problem: The compiled QP.
        initial_state: ``x_init`` map, see :meth:`CasadiProblem.fuse`.

    Raises:
        TypeError, RuntimeError: ``initial_state`` cannot be traced with CasADi symbols.

    """

    def __init__(self, problem: CasadiProblem, initial_state: Callable[[Any, Any], Any]) -> None:
        self.problem = problem
        P = problem
        N, nx, nu, nw = P.horizon, P.nx, P.nu, P.nw
        X, Ri = ca.SX.sym("pose", 3, 3), ca.SX.sym("ref_inv", 3, 3)
        x_init_fn = ca.Function("x_init", [X, Ri], [ca.vec(initial_state(X, Ri))])
        self._initial_state = x_init_fn
        pose, ref_inv = ca.MX.sym("pose", 9), ca.MX.sym("ref_inv", 9)  # row-major 3x3
        # the caller's stage parameters (and u_prev); the problem's data (the weights'
        # stage parameters, the box) are inputs of their own, bound once: a compiled
        # step's source depends on the problem's structure only
        n_data = (N + 1) * P.np_data
        n_u_prev = P._in["p"].size - nx - P._n_par
        par, w0 = ca.MX.sym("params", n_data + n_u_prev), ca.MX.sym("w0", nw)
        theta = ca.MX.sym("theta", P.theta.size)
        lbx, ubx = ca.MX.sym("lbx", nw), ca.MX.sym("ubx", nw)
        if P.theta.size:
            cols = ca.vertcat(ca.reshape(par[:n_data], P.np_data, N + 1),
                              ca.repmat(theta, 1, N + 1))
            p_full = ca.vertcat(ca.vec(cols), par[n_data:])
        else:
            p_full = par
        x_init = x_init_fn(ca.reshape(pose, 3, 3).T, ca.reshape(ref_inv, 3, 3).T)
        # states the pose does not give (e.g. the applied input of a lag model) come in
        # through their own input, set per step in :attr:`extra`
        n_extra = nx - x_init_fn.numel_out(0)
        if n_extra < 0:
            raise ValueError(f"initial_state gives {x_init_fn.numel_out(0)} states, the "
                             f"problem has {nx}")
        extra = ca.MX.sym("extra", n_extra)
        self.extra = np.zeros(n_extra)
        if n_extra:
            x_init = ca.vertcat(x_init, extra)
        ins = [pose, ref_inv, par, w0] + ([extra] if n_extra else []) + [theta, lbx, ubx]
        names = (["pose", "ref_inv", "params", "w0"] + (["extra"] if n_extra else [])
                 + ["theta", "lbx", "ubx"])
        self.condensed = P.transcription == "condensed"
        self.block = nu if self.condensed else nx + nu

        def make(checked: bool = False) -> ca.Function:
            """The step; ``checked``: its QP with ``error_on_fail`` (for the C step)."""
            roll = P._affine_rollout
            tag = "_checked" if checked else ""
            S, stats = P._new_solver(f"{P._name}_fused{tag}", dyn=roll is not None,
                                     error_on_fail=True if checked else None)
            if not checked:
                self.S = stats
            p_all = ca.vertcat(x_init, p_full)
            sol = S(x0=w0, p=p_all, lbx=lbx, ubx=ubx, lbg=P._in["lbg"], ubg=P._in["ubg"])
            states: Any
            if roll is not None:  # the coefficients from the QP data: no second model call
                states = roll(x_init, sol["x"][:P.nw_core], sol["dyn"])
            elif self.condensed:
                states = P._rollout(x_init, sol["x"][:P.nw_core], p_full[:P._n_par])
            else:
                states = ca.DM(0, 1)
            return ca.Function(f"{P._name}_step{tag}", ins,
                               [sol["x"], ca.vec(states), sol["f"],
                                P.kkt_residual_of(sol, p_all, lbx, ubx)],
                               names, ["w", "states", "cost", "kkt"])

        self._make = make
        self._has_u_prev = P._has_u_prev
        self._n_data = n_data
        #: the problem's data, bound once to the last inputs of the step
        self.theta, self.lbx, self.ubx = P.theta.copy(), P._in["lbx"], P._in["ubx"]
        self.pose, self.ref_inv = np.zeros(9), np.zeros(9)
        self.params, self.w0 = np.zeros(par.numel()), np.zeros(nw)
        # multiple shooting: w padded to full stages (slacks, if any, follow x_N)
        full = np.zeros(max(nw, (N + 1) * (nx + nu)))
        self.w = full[:nw] if not self.condensed else np.zeros(nw)
        self.nw_core = P.nw_core
        self._states = np.zeros((N + 1) * nx)
        self._cost = np.zeros(1)
        #: the scaled KKT residual of the last solve (:mod:`gmpc.backends.kkt`)
        self._kkt = np.full(1, np.nan)
        if self.condensed:
            self.u = self.w[:P.nw_core].reshape(N, nu)
            self.x = self._states.reshape(N + 1, nx)
        else:
            stages = full[:(N + 1) * (nx + nu)].reshape(N + 1, nx + nu)
            self.u, self.x = stages[:N, nx:], stages[:, :nx]
        self._build()
        self.solver_time_s, self.iterations, self.native_status = float("nan"), -1, ""

    def _build(self) -> None:
        """Build the step (compiled to C when the problem asks and it can), bind it.

        Compiled, two functions come from one library: the step whose QP returns a
        nonzero code on a failed solve (evaluated per step) and the plain one (:attr:`F`,
        which :func:`gmpc.batch.batch_closed_loop` maps over a batch). The interpreted
        step stays bound to the same buffers: a failed compiled solve is evaluated again
        by it, so the status, solver time and iterations of such a step are the solver's
        own, as on the interpreted path.
        """
        P = self.problem
        with quiet_stdout():
            self.F = self.F_interpreted = self._make()
            args = [self.pose, self.ref_inv, self.params, self.w0] + (
                [self.extra] if self.extra.size else []) + [self.theta, self.lbx, self.ubx]
            outs = (self.w, self._states, self._cost, self._kkt)
            self._buf_i, self._eval_i = bind(self.F, args, outs)
        self.compiled = False
        self._buf, self._eval = self._buf_i, self._eval_i
        if P.codegen:
            fns = compiled([self._make(checked=True), self.F])
            if fns is not None:
                checked, self.F = fns
                self.compiled = True
                with quiet_stdout():
                    self._buf, self._eval = bind(checked, args, outs)
        self._mem = -1

    def reset(self) -> None:
        """Forget warm starts; stateful plugins get a fresh solver object."""
        self.w0[:] = 0.0
        if self.problem.solver in CasadiProblem.STATEFUL and self._mem >= 0:
            self._build()

    def set_guess(self, u: np.ndarray, x: np.ndarray) -> None:
        """Initial guess from inputs ``(N, nu)`` and states ``(N + 1, nx)``."""
        self.w0[:] = self.problem._pack(x, u)

    def shift_guess(self) -> None:
        """Initial guess = the last solution shifted by one stage (tail repeated)."""
        b, w, w0, n = self.block, self.w, self.w0, self.nw_core
        w0[:n - b] = w[b:n]
        w0[n - b:n] = w[n - b:n]
        w0[n:] = 0.0  # slacks

    def solve(self, pose: np.ndarray, ref_pose_inv: np.ndarray, params: np.ndarray,
              u_prev: np.ndarray | None = None) -> Status:
        """Solve the step from the current guess :attr:`w0`.

        Args:
            pose: Measured pose ``(3, 3)``.
            ref_pose_inv: Inverse of the reference pose at this step ``(3, 3)``.
            params: Stage parameters of the window ``(N + 1, np)``.
            u_prev: The last applied input (input-rate terms).

        Returns:
            The shared status of the solve.

        """
        self.pose[:] = pose.ravel()
        self.ref_inv[:] = ref_pose_inv.ravel()
        if self._has_u_prev:
            self.params[:self._n_data] = params.ravel()
            self.params[self._n_data:] = self.problem._u_prev(u_prev)
        else:
            self.params[:] = params.ravel()
        if self.compiled:
            cost = self._cost
            cost[0] = math.nan  # written only by a finished call
            self._eval()
            if cost[0] == cost[0] or self._buf.ret() == 0:  # NaN: read the return code
                self.solver_time_s, self.iterations, self.native_status = math.nan, -1, ""
                if not math.isfinite(cost[0]):
                    return Status.NUMERICAL_ERROR
                return checked(Status.OPTIMAL, float(self._kkt[0]), self.problem.kkt_tol)
            # the QP failed: the interpreted step again, for the solver's own statistics
        return self._solve_interpreted()

    def _solve_interpreted(self) -> Status:
        """Evaluate the interpreted step on the bound inputs; its status from the stats."""
        evaluate = self._eval_i
        try:
            if self._mem < 0:
                with quiet_stdout():
                    evaluate()
                self._mem = _find_memory(self.S)
            else:
                evaluate()
        except RuntimeError as exc:  # a plugin that raises despite error_on_fail=False
            self.w[:] = np.nan
            self._kkt[0] = np.nan
            self.solver_time_s, self.iterations = float("nan"), -1
            self.native_status = str(exc)[:200]
            return Status.ERROR
        stats = self.S.stats(self._mem)
        status = checked(status_of(stats), float(self._kkt[0]), self.problem.kkt_tol)
        self.solver_time_s = _solver_time(stats)
        self.iterations = int(stats.get("iter_count", stats.get("n_iter", -1)) or -1)
        self.native_status = str(stats.get("return_status", ""))
        if status.ok and not math.isfinite(self._cost[0]):  # a NaN anywhere in w reaches it
            status = Status.NUMERICAL_ERROR
        return status

    def result(self, status: Status, wall_time_s: float = 0.0) -> SolveResult:
        """The last solve as a :class:`~gmpc.backends.base.SolveResult` (copies)."""
        return SolveResult(status, self.u.copy(), self.x.copy(), self.cost, wall_time_s,
                           self.solver_time_s, self.iterations, self.native_status,
                           slack=self.problem.slacks(self.w),
                           kkt_residual=float(self._kkt[0]))


#: DAQP's exit flags (its ``return_status`` is the integer flag; CasADi's own mapping
#: says only "unknown") as shared statuses.
DAQP_EXIT = {"-1": Status.INFEASIBLE, "-2": Status.NUMERICAL_ERROR,
             "-3": Status.NUMERICAL_ERROR, "-4": Status.MAX_ITER, "-5": Status.NUMERICAL_ERROR,
             "-6": Status.NUMERICAL_ERROR}


def status_of(stats: dict[str, Any]) -> Status:
    """The shared status of a CasADi solve from its statistics.

    :func:`gmpc.status.from_casadi`, except that a failed DAQP solve is mapped by its exit
    flag (``-1`` infeasible, ``-4`` iteration limit, ...; :data:`DAQP_EXIT`) rather than
    to ``error``.
    """
    status = from_casadi(stats)
    if not status.ok:
        return DAQP_EXIT.get(str(stats.get("return_status", "")), status)
    return status


def _solver_time(stats: dict[str, Any]) -> float:
    """Solver-reported wall time (s); NaN where the plugin reports none.

    NLPs called through a buffer record only their sub-timers.
    """
    t = float(stats.get("t_wall_total", 0.0) or stats.get("t_wall_solver", 0.0) or 0.0)
    return t if t > 0 else float("nan")


def _shift_blocks(v: np.ndarray, block: int) -> np.ndarray:
    """Shift a stage-blocked vector by one block, repeating the tail."""
    out = np.empty_like(v)
    if v.size <= block:
        return v.copy()
    out[:-block] = v[block:]
    out[-block:] = v[-block:]
    return out
