r"""Fused SQP real-time iteration (RTI) for any nonlinear OCP: one compiled call per step.

An RTI step linearizes the OCP along a guess trajectory ``(x̄, ū)`` — the previous
solution shifted by one stage — and solves the resulting QP once (a Gauss–Newton SQP
step with full step length). Every cost term of an :class:`~gmpc.ocp.OCP` is a residual
``r(x, u, p)ᵀ W r(x, u, p)``, so linearizing the residuals,

.. math::

    r(x, u, p) \approx \bar r + J_x (x - x̄) + J_u (u - ū), \qquad
    x_{k+1} = f(x̄_k, ū_k, p_k) + A_k (x_k - x̄_k) + B_k (u_k - ū_k),

gives the Gauss–Newton Hessian ``Jᵀ W J`` (positive semidefinite: any QP solver, DAQP
included, takes it) and affine constraints ``lb ≤ ḡ + G_x (x - x̄) + G_u (u - ū) ≤ ub``.

That linearized problem is itself an OCP (:func:`linearized_ocp`): the same states,
inputs and terms, affine in ``(x, u)``, with the stage parameters extended by the
linearization point, ``p' = [p; x̄; ū]``. It is compiled once by the CasADi backend like
any convex OCP — condensed by the cost-to-go recursion of
:mod:`gmpc.backends.condensing` for dense solvers (DAQP, the default for short horizons),
multiple shooting for HPIPM and PIQP. For long horizons the dense QP's factorization
(cubic in N) dominates, and a stage-separable OCP's QP is instead solved by Riccati sweeps
inside an active-set loop (:mod:`gmpc.backends.riccati`, linear in N; the default from
N = 20 compiled, N = 50 interpreted), handing the steps whose active set does not settle
to PIQP (measured at N = 50 on the bench's Fig. 5 start: none of 300 for GMPC and the
Euler NMPC, 10 for the Lie NMPC, all within the first 2.1 s, where the inputs saturate
over much of the horizon; 34 before each SQP iteration's active set was started from the
previous step's, see ``warm_active_set``). That QP is the same stage data placed into a
sparse multiple-shooting QP (:meth:`~gmpc.backends.riccati.RiccatiQP.sparse_qp`), built with
the problem in milliseconds, so no step pays for a build (the whole-OCP ``qpsol`` built at
the first hand-over took 55-80 ms of that step before); a handed-over step takes 3-4 ms at
N = 50. The guess's first state is the measured ``x_init``
(the first stage is linearized exactly where the robot is), the others come from the
shifted previous plan; the new plan is the QP's solution and its states are those of
the linearized dynamics (the gaps ``f(x̄_k, ū_k) - x̄_{k+1}`` of the guess are closed by the
step).

One control step is ONE buffered CasADi call (:class:`RTIStep`): pose → ``x_init`` → shift
of the previous trajectory → linearization → condensed QP data → QP solve → new
trajectory, optionally repeated ``iterations`` times (an SQP with that many full steps).
Optionally the call is generated as C and compiled once (:mod:`gmpc.backends.codegen`).

Options (``solver_options`` of the spec, solver ``rti``):

* ``qpsol`` — the QP solver: ``auto`` (default) takes the Riccati active-set step of
  :mod:`gmpc.backends.riccati` for stage-separable OCPs (stage and terminal costs, the
  input box) from N = 20 with ``codegen`` and from N = 50 without
  (:data:`RICCATI_MIN_HORIZON`, measured), and DAQP on the condensed QP otherwise
  (PIQP with ``transcription = "multiple"``); ``riccati`` asks for the Riccati step (a
  ValidationError for an OCP it cannot take); or any CasADi QP plugin;
* ``qpsol_options`` — its options (merged over the library's defaults; with the Riccati
  step, those of the PIQP QP it hands unsettled steps to);
* ``iterations`` — SQP iterations per control step (default 2, see below; 1 for an OCP
  that is a convex QP, e.g. GMPC's, whose linearization is exact: a second iteration
  would solve the same QP again);
* ``cold_iterations`` — SQP iterations of a cold-started step (the first one, and after a
  failure; default 3: the first plan starts closer to the optimum at three QPs' cost; a
  convex QP's too: the Riccati step restarts its active set from each iterate, and a cold
  GMPC step at N = 50 settles in three where one handed over to the sparse QP, 23 ms
  for its first build; a dense solver solves the same QP again, once);
* ``tol`` — SQP step tolerance (default 0: always ``iterations``; the Euler NMPC's
  default is 5e-3 with ``iterations = 8``, see below). With ``tol > 0`` an
  iteration after the first runs only while the last one moved the trajectory by at least
  ``tol`` (max norm over all states and inputs, their units), ``iterations`` /
  ``cold_iterations`` at most; each later iteration is a ``casadi.Function.conditional``
  inside the one call, and the count of the last step is
  :attr:`RTIStep.sqp_iterations` (the step-by-step path applies the same rule);
* ``warm_active_set`` — the Riccati step starts each SQP iteration's active set from the
  same iteration's final set of the previous control step, shifted by one stage (default
  ``True``); ``False``: from the inputs the shifted plan holds at a bound. Measured on the
  bench's Fig. 5 start, Lie NMPC, N = 50: 10 of 300 steps handed to PIQP instead of 34
  (the Gauss–Newton iterations of a step alternate between two plans there, so the first
  QP's set is far from the last one's: 10–27 bounds differ). The batch functions
  (:meth:`RTIStep.batch_functions`) carry them too (:func:`gmpc.batch.batch_closed_loop`
  copies each run's ``sets_out`` into its ``sets`` as it shifts the plan);
* ``active_set_sweeps`` — the Riccati step's active-set sweeps per QP at most (default
  15 on a warm step, 30 on a cold one);
* ``unsettled`` — what a Riccati QP whose active set is still changing after them ends in:
  ``sparse_qp`` (default) hands the step to the sparse QP (the exact minimizer, 3-4 ms at
  N = 50); ``clip`` ends it in the feasible point of one more solve whose forward sweep
  keeps the feedback law in the box (bounded work per step, not the minimizer; such steps
  are counted in :attr:`RTIStep.capped`);
* ``codegen`` — generate and compile C for the fused step (default: ``True`` when a C
  compiler is found, :mod:`gmpc.backends.codegen_policy`; the compiled step equals the
  interpreted one to 1e-12; ``False`` keeps the interpreted CasADi call; the first
  compilation takes seconds at N = 10 and about a minute at N = 20 with DAQP, larger
  dense steps are not compiled; the Riccati step compiles in about 2 s at N = 50; cached
  by a hash of the problem, see :mod:`gmpc.backends.codegen`);
* ``solver_stats`` — read the QP solver's statistics (its time, iterations) after every
  step (default ``False``: about 8 us per step; a failed solve is always reported).

**Iterations and accuracy.** Closed-loop position RMSE of the RTI minus that of the
converged NLP (IPOPT), N = 10, kinematic Turtlebot 3 (Fig. 5 circle from (-0.06, -0.06, 0)
for 33 s; Fig. 6 circle, the worst of three starts, 20 s; butterfly from the reference,
20 s), in metres:

====================  ===========  ===========  ===========
case                  1 iteration  2            3
====================  ===========  ===========  ===========
nmpc_lie Fig. 5       1.4e-4       2.2e-5       1.8e-5
nmpc_lie Fig. 6       2.7e-4       5.9e-5       6.6e-5
nmpc_lie butterfly    4.6e-9       6.5e-9       8.2e-9
nmpc_euler Fig. 5     3.2e-4       6.4e-5       2.2e-5
nmpc_euler Fig. 6     4.1e-5       1.9e-5       4.8e-6
nmpc_euler butterfly  9.4e-3       1.0e-2       4.8e-4
====================  ===========  ===========  ===========

Two iterations (the default) are the fewest within 1e-4 m on every case but the Euler
NMPC's butterfly. There the cause is a second local solution: the official weights put
no cost on the heading, so driving backwards tracks the positions as well. With two
Gauss–Newton steps per control step the plan stays ~1e-2 in the inputs from the NLP's
(the Gauss–Newton iteration contracts slowly on this case: about 8 iterations to a step
of 1e-6), and from about step 550 the closed loop follows the reverse branch (378 of 1000
steps with a negative velocity; IPOPT, warm started, none). Iterating each control step
to a step of ``tol = 5e-3`` (``iterations = 8``) keeps it on the NLP's branch: 6.0e-5 m
(mean 3.1 iterations per step, p95 7; Fig. 5: 5.7e-6; the Lie NMPC: Fig. 5 1.9e-5,
butterfly 1.6e-9). It is the Euler NMPC's default (``tol = 5e-3, iterations = 8`` from
:attr:`problems.base.Formulation.default_solver_options`, merged under the spec's own
options by :meth:`gmpc.spec.Spec.resolved`; measured worst-case gaps to IPOPT: Fig. 5
5.8e-6, Fig. 6 9.0e-7, butterfly 6.0e-5 m), not the library's: on the bench's Fig. 5
poses the Lie NMPC's
full-step Gauss–Newton iteration does not contract at all on most steps (it cycles
between two plans of saturated tail inputs, the first input changing by ~1e-2), so it
runs to the cap there (median 8 iterations: 0.077 ms per compiled step at N = 10 instead
of ~0.03); a stop when the step stops contracting cuts that to 2.3 but also the Euler
NMPC's non-monotone iterations that matter (9.9e-3 m again). A globalized step (a merit
line search) would be needed for one default that does both. Re-integrating the last
stage of the shifted guess changed nothing.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from gmpc.backends.base import CompiledProblem, SolveResult
from gmpc.backends.buffers import BufferedStep, bind
from gmpc.backends.casadi_backend import (
    DAQP_EXIT,
    CasadiProblem,
    _find_memory,
    _merge,
    _solver_time,
    default_options,
    quiet_stdout,
    traceable,
)
from gmpc.backends.codegen import compiled
from gmpc.backends.codegen_policy import compiler_found, wants_codegen
from gmpc.backends.registry import CASADI_QP_SOLVERS, RTI_FROM_HORIZON
from gmpc.backends.riccati import RiccatiQP, unsupported_reason
from gmpc.errors import ValidationError, unknown_name
from gmpc.ocp import (
    OCP,
    PathConstraint,
    StageCost,
    StageModel,
    TerminalConstraint,
    TerminalCost,
)
from gmpc.status import Status, from_casadi

__all__ = ["RTIProblem", "RTIStep", "linearized_ocp", "rti_native", "RTI_OPTIONS", "RTI_QP_SOLVERS",
           "RICCATI_MIN_HORIZON", "DEFAULT_ITERATIONS"]

#: Options of the ``rti`` solver and their defaults.
RTI_OPTIONS: dict[str, Any] = {"qpsol": "auto", "qpsol_options": {}, "iterations": None,
                               "cold_iterations": None, "tol": None,
                               "warm_active_set": True, "active_set_sweeps": None,
                               "unsettled": "sparse_qp", "codegen": None,
                               "solver_stats": False}
#: What the Riccati step does with a QP whose active set is still changing after its
#: sweeps: hand the step to the sparse QP (exact), or end it in the feasible point of one
#: more solve with the feedback law kept in the box (bounded work; not the minimizer).
UNSETTLED = ("sparse_qp", "clip")
#: SQP iterations per step when ``iterations`` / ``cold_iterations`` are not given: for a
#: nonlinear OCP (measured, see the module docstring) and for a convex QP (one is exact
#: when warm; three on a cold step, see ``cold_iterations``).
DEFAULT_ITERATIONS = {"nonlinear": (2, 3), "qp": (1, 3)}
#: Step tolerance of the SQP iterations when ``tol`` is not given: an iteration after the
#: first runs only while the last step moved the trajectory by at least this (max norm,
#: the states' and inputs' units); 0 = always ``iterations``.
DEFAULT_TOL = {"nonlinear": 0.0, "qp": 0.0}


#: QP solvers of the ``rti`` step: ``auto`` (see :data:`RICCATI_MIN_HORIZON`), the Riccati
#: active-set step (:mod:`gmpc.backends.riccati`) and CasADi's QP plugins.
RTI_QP_SOLVERS = ("auto", "riccati", *CASADI_QP_SOLVERS)
#: ``qpsol = "auto"`` takes the Riccati step from this horizon on (stage-separable OCPs,
#: default transcription), the condensed DAQP QP below it; by whether the step is
#: compiled to C. Measured (median per step, interpreted, Riccati vs DAQP, ms): N = 20
#: GMPC 0.17 vs 0.11, Lie NMPC 0.54 vs 0.22; N = 40 GMPC 0.33 vs 0.34, Euler 0.21 vs 0.40;
#: N = 50 GMPC 0.27 vs 0.35, Lie 1.8 vs 3.9. Compiled, the Riccati step takes 0.04-0.06 ms
#: at N = 20 and builds in seconds, while the dense DAQP step's C takes about a minute to
#: compile at N = 20 and is not compiled beyond (:data:`~gmpc.backends.codegen.MAX_SOURCE_BYTES`).
RICCATI_MIN_HORIZON = {"compiled": RTI_FROM_HORIZON, "interpreted": 50}
#: Active-set iterations of the Riccati step at most, for a warm and a cold step.
RICCATI_ITERATIONS = {False: 15, True: 30}


def linearized_ocp(ocp: OCP) -> OCP:
    """The OCP linearized along a trajectory that enters as stage parameters.

    The model's parameters become ``p' = [p; x̄; ū]`` (``np + nx + nu``); the dynamics,
    every cost residual and every constraint expression ``e(x, u, p)`` are replaced by
    their first-order expansion at ``(x̄, ū)``: ``e(x̄, ū, p) + ∂e/∂x (x - x̄) + ∂e/∂u (u - ū)``.
    The result is affine in ``(x, u)`` (a convex QP; its quadratic cost is the
    Gauss–Newton model of the original one) and has the same terms in the same order.

    Args:
        ocp: Any OCP.

    Returns:
        The linearized OCP (``convex_declared=True``).

    """
    m = ocp.model
    xb, ub = ca.SX.sym("x_bar", m.nx), ca.SX.sym("u_bar", m.nu)
    z, zb = ca.vertcat(m.x, m.u), ca.vertcat(xb, ub)

    def lin(e: ca.SX) -> ca.SX:
        J = ca.jacobian(e, z)
        e0, J0 = ca.substitute([e, J], [z], [zb])
        return e0 + ca.mtimes(J0, z - zb)

    model = StageModel(x=m.x, u=m.u, p=ca.vertcat(m.p, xb, ub), f=lin(m.f), r_x=lin(m.r_x),
                       r_u=lin(m.r_u), state_names=m.state_names,
                       param_names=m.param_names + tuple(f"{n}_bar" for n in m.state_names)
                       + tuple(f"u{i}_bar" for i in range(m.nu)),
                       angle_states=m.angle_states)
    costs = [dataclasses.replace(t, residual=lin(t.residual))
             if isinstance(t, (StageCost, TerminalCost)) else t for t in ocp.costs]
    cons = [dataclasses.replace(c, expr=lin(c.expr))
            if isinstance(c, (PathConstraint, TerminalConstraint)) else c
            for c in ocp.constraints]
    return dataclasses.replace(ocp, model=model, costs=tuple(costs), constraints=tuple(cons),
                               name=f"{ocp.name}_rti", convex_declared=True)


def _rti_options(options: dict[str, Any]) -> dict[str, Any]:
    """Validated ``rti`` options merged over :data:`RTI_OPTIONS`."""
    unknown = sorted(set(options) - set(RTI_OPTIONS))
    if unknown:
        raise unknown_name("solver_options (solver 'rti')", unknown[0], RTI_OPTIONS)
    opts = {**RTI_OPTIONS, **options}
    if opts["qpsol"] not in RTI_QP_SOLVERS:
        raise unknown_name("solver_options.qpsol", str(opts["qpsol"]), RTI_QP_SOLVERS)
    for key in ("iterations", "cold_iterations"):
        it = opts[key]
        if it is None:  # the default, by whether the OCP is a QP (RTIProblem)
            continue
        if not isinstance(it, (int, np.integer)) or isinstance(it, bool) or it < 1:
            raise ValidationError(f"solver_options.{key}", "must be an integer >= 1 (SQP "
                                                           f"iterations per step), got {it!r}")
    sweeps = opts["active_set_sweeps"]
    if sweeps is not None and (not isinstance(sweeps, (int, np.integer)) or isinstance(sweeps, bool)
                               or sweeps < 1):
        raise ValidationError("solver_options.active_set_sweeps", "must be an integer >= 1 "
                              f"(active-set sweeps per QP of the Riccati step), got {sweeps!r}")
    if opts["unsettled"] not in UNSETTLED:
        raise unknown_name("solver_options.unsettled", str(opts["unsettled"]), UNSETTLED)
    if not isinstance(opts["warm_active_set"], bool):
        raise ValidationError("solver_options.warm_active_set",
                              f"must be True or False, got {opts['warm_active_set']!r}")
    tol = opts["tol"]
    if tol is not None and (isinstance(tol, bool) or not isinstance(tol, (int, float))
                            or not math.isfinite(tol) or tol < 0):
        raise ValidationError("solver_options.tol", "must be a number >= 0 (the SQP "
                              f"step tolerance; 0 = fixed iterations), got {tol!r}")
    if not isinstance(opts["qpsol_options"], dict):
        raise ValidationError("solver_options.qpsol_options", "must be a dict of options of "
                                                              f"{opts['qpsol']!r}")
    return opts


class RTIProblem(CompiledProblem):
    """An OCP compiled once for the SQP real-time iteration (solver name ``rti``).

    Args:
        ocp: Any OCP (nonlinear or not).
        solver: ``"rti"``.
        options: See the module docstring (``qpsol``, ``qpsol_options``, ``iterations``,
            ``codegen``, ``solver_stats``).
        transcription: Of the QP: ``condensed`` (default for dense solvers) or
            ``multiple`` (default for HPIPM); ``None`` = the QP solver's default.

    Attributes:
        iterations: SQP iterations per control step.
        riccati: The Riccati QP step (:class:`~gmpc.backends.riccati.RiccatiQP`), or
            ``None`` when the QP goes to :attr:`qp`.

    """

    backend = "casadi"

    def __init__(self, ocp: OCP, solver: str, options: dict[str, Any], *,
                 transcription: str | None = None) -> None:
        t0 = time.perf_counter()
        super().__init__(ocp, solver, options)
        opts = _rti_options(self.options)
        # the weights as data (compiled or not: the same graph), so one compiled library
        # serves every weight (:mod:`gmpc.backends.lifting`)
        ocp = self._lift(ocp)
        warm, cold = DEFAULT_ITERATIONS["qp" if ocp.is_qp else "nonlinear"]
        self.iterations = int(opts["iterations"] if opts["iterations"] is not None else warm)
        self.cold_iterations = int(opts["cold_iterations"] if opts["cold_iterations"]
                                   is not None else cold)
        self.warm_active_set = bool(opts["warm_active_set"])
        sweeps = opts["active_set_sweeps"]
        #: active-set sweeps per QP of the Riccati step at most, (warm, cold) step
        self.active_set_sweeps = ((int(sweeps), int(sweeps)) if sweeps is not None
                                  else (RICCATI_ITERATIONS[False], RICCATI_ITERATIONS[True]))
        self.unsettled = str(opts["unsettled"])
        kind = "qp" if ocp.is_qp else "nonlinear"
        self.tol = float(opts["tol"] if opts["tol"] is not None else DEFAULT_TOL[kind])
        self.sqp_iterations = 0
        # compiled by default: the C step is pinned to the interpreted one (1e-12)
        self.codegen = wants_codegen(opts["codegen"], True) and compiler_found()
        self.solver_stats = bool(opts["solver_stats"])
        qpsol = str(opts["qpsol"])
        why = unsupported_reason(ocp)
        if qpsol == "riccati" and why is not None:
            raise ValidationError("solver_options.qpsol", f"'riccati' cannot take "
                                  f"{ocp.name!r} ({why}); use one of "
                                  f"{', '.join(CASADI_QP_SOLVERS)}")
        if qpsol == "auto":
            least = RICCATI_MIN_HORIZON["compiled" if self.codegen else "interpreted"]
            qpsol = ("riccati" if why is None and transcription is None
                     and self.horizon >= least else "daqp")
        self.riccati = (RiccatiQP(ocp, expand=not self.codegen,
                                  clip=opts["unsettled"] == "clip") if qpsol == "riccati"
                        else None)
        self.lin = linearized_ocp(ocp)
        if self.riccati is not None:
            # the QP solver of the steps the active set does not settle (and of the
            # step-by-step path): PIQP, a sparse interior point method (see below)
            qpsol, transcription = "piqp", "multiple"
        elif transcription == "multiple" and opts["qpsol"] == "auto":
            # the multiple-shooting QP's Hessian is only semidefinite in the states (a zero
            # state weight, e.g. the official NMPC's heading), which DAQP cannot take: the
            # sparse interior point PIQP is the default there
            qpsol = "piqp"
        self.qpsol = qpsol
        self._qp_args = (qpsol, dict(opts["qpsol_options"]), transcription)
        self._qp: CasadiProblem | None = None
        if self.riccati is None:
            self.transcription = self.qp.transcription
        else:
            self.transcription = "riccati"
            # the QP of the steps whose active set does not settle, and of the step-by-step
            # path: the same stage data placed into a sparse QP (built in milliseconds,
            # here, so the first such step does not pay for it)
            qopts = _merge(default_options(qpsol, self.horizon, self.nx, self.nu),
                           dict(opts["qpsol_options"]))
            self._lin = self.riccati.linearization()
            self._sparse_data, self._sparse = self.riccati.sparse_qp(qpsol, qopts)
        self._step: RTIStep | None = None
        self.build_time_s = time.perf_counter() - t0

    @property
    def qp(self) -> CasadiProblem:
        """The compiled linearized QP (built at first use; the Riccati step never uses it).

        A :class:`~gmpc.backends.casadi_backend.CasadiProblem` of :func:`linearized_ocp`,
        parameters ``[x_init, p'_0..p'_N, (u_prev)]``. With the Riccati step the QPs go to
        :meth:`RiccatiQP.sparse_qp <gmpc.backends.riccati.RiccatiQP.sparse_qp>` instead
        (the same QP; building this one takes ~60 ms at N = 50, most of it CasADi
        differentiating the whole OCP).
        """
        if self._qp is None:
            qpsol, qpopts, transcription = self._qp_args
            self._qp = CasadiProblem(self.lin, qpsol, {**qpopts, "codegen": False},
                                     transcription=transcription)
        return self._qp

    # ------------------------------------------------------------------ step by step
    def linearization_params(self, x_init: np.ndarray, params: np.ndarray, x_bar: np.ndarray,
                             u_bar: np.ndarray) -> np.ndarray:
        """Stage parameters ``p'_k = [p_k; x̄_k; ū_k]`` ``(N + 1, np + nx + nu)``.

        ``x̄_0`` is replaced by ``x_init`` and ``ū_N`` is zero (stage N has no input).
        """
        N = self.horizon
        out = np.zeros((N + 1, self.np + self.nx + self.nu))
        out[:, :self.np] = params
        out[:, self.np:self.np + self.nx] = x_bar
        out[0, self.np:self.np + self.nx] = x_init
        out[:N, self.np + self.nx:] = u_bar
        return out

    def solve(self, x_init: np.ndarray, params: np.ndarray, guess: SolveResult | None = None,
              u_prev: np.ndarray | None = None) -> SolveResult:
        """RTI from the guess (already shifted): linearize, build the QP, solve, repeat.

        Without a guess the linearization point is ``x̄ = x_init`` at every stage and
        ``ū = 0``.
        """
        t0 = time.perf_counter()
        N = self.horizon
        x_init = np.asarray(x_init, dtype=float)
        full = self.full_params(params)  # with the lifted weights
        if guess is None:
            x_bar, u_bar = np.tile(x_init, (N + 1, 1)), np.zeros((N, self.nu))
        else:
            x_bar, u_bar = np.asarray(guess.x, dtype=float), np.asarray(guess.u, dtype=float)
        res: SolveResult | None = None
        cold = guess is None or guess.status is Status.NOT_SOLVED
        self.sqp_iterations = 0
        for _ in range(self.cold_iterations if cold else self.iterations):
            if self.riccati is not None:
                res = self._sparse_solve(x_init, params, x_bar, u_bar)
            else:
                pl = self.linearization_params(x_init, full, x_bar, u_bar)
                qp_guess = SolveResult(Status.NOT_SOLVED, u_bar, x_bar, 0.0, 0.0)
                res = self.qp.solve(x_init, pl, qp_guess, u_prev)
            self.sqp_iterations += 1
            if not res.status.ok:
                break
            step = max(np.abs(res.x[1:] - x_bar[1:]).max(initial=0.0),
                       np.abs(res.x[0] - x_init).max(), np.abs(res.u - u_bar).max())
            x_bar, u_bar = res.x, res.u
            if step < self.tol:
                break
        assert res is not None
        res.status = _rti_status(res.status, res.native_status)
        if res.status.ok and self.riccati is None:
            res.native_status = rti_native(self.sqp_iterations, res.kkt_residual,
                                           self.qp.kkt_tol, f"{self.qp.solver}: "
                                                            f"{res.native_status}")
        res.wall_time_s = time.perf_counter() - t0
        return res

    def _sparse_solve(self, x_init: np.ndarray, params: np.ndarray, x_bar: np.ndarray,
                      u_bar: np.ndarray) -> SolveResult:
        """One Gauss–Newton QP of a Riccati problem by the sparse QP (:meth:`RiccatiQP.sparse_qp`).

        The linearization point ``(x̄, ū)`` ``(N + 1, nx)``, ``(N, nu)`` (``x̄_0`` replaced by
        ``x_init``); returns the new trajectory as a result with the QP solver's status.
        """
        N, nx, nu = self.horizon, self.nx, self.nu
        X = np.asarray(x_bar, dtype=float).T
        U = np.asarray(u_bar, dtype=float)[:N].T
        lin = self._lin(x_init, X, U, self.full_params(params).reshape(N + 1, self.np).T)
        t0 = time.perf_counter()
        with quiet_stdout():
            sol = self._sparse(**self._sparse_data(*lin[:12]))
        stats = self._sparse.stats()
        status = from_casadi(stats)
        dz = np.concatenate([np.array(sol["x"]).ravel(), np.zeros(nu)]).reshape(N + 1, nx + nu)
        x_new = np.column_stack([x_init, X[:, 1:]]).T + dz[:, :nx]
        u_new = U.T + dz[:N, nx:]
        cost = float(sol["cost"]) + float(lin[12])
        return SolveResult(status, u_new, x_new, cost, time.perf_counter() - t0,
                           _solver_time(stats), int(stats.get("iter_count", -1) or -1),
                           str(stats.get("return_status", "")))

    def reset(self) -> None:
        """Forget the warm start (and the QP solver's own state)."""
        super().reset()
        if self._qp is not None:
            self._qp.reset()
        if self._step is not None:
            self._step.reset()

    # ------------------------------------------------------------------ the fused step
    def bind_initial_state(self, initial_state: Callable[[Any, Any], Any],
                           fuse: bool = True) -> None:
        """Set the pose map and, when ``fuse``, build the one-call step (:class:`RTIStep`)."""
        super().bind_initial_state(initial_state, fuse)
        self._step = None
        if fuse and traceable(initial_state):  # else step by step
            self._step = RTIStep(self, initial_state)  # any error here is a bug: raised

    @property
    def fused_step(self) -> RTIStep | None:
        """The fused step (``None`` when unfused)."""
        return self._step


def rti_native(qps: int, residual: float, tol: float, qp_native: str = "") -> str:
    """What a solved RTI step is, as its native status text.

    An RTI step is not a converged NLP solution: it is the solution of ``qps`` QPs of a
    Gauss–Newton iteration from the shifted plan, so its status is always
    ``optimal_inaccurate``; what can be checked is the last QP, whose scaled KKT
    residual (:mod:`gmpc.backends.kkt`) is compared with the tolerance here and recorded
    in ``kkt_residual``. E.g. ``"RTI: 1 Gauss-Newton QP, last QP's KKT residual within
    1e-06"``. The texts are formatted once (this is read every control step).
    """
    key = (qps, residual <= tol, tol, qp_native)
    text = _RTI_TEXT.get(key)
    if text is None:
        within = "within" if residual <= tol else "ABOVE"
        text = (f"RTI: {qps} Gauss-Newton QP{'s' if qps != 1 else ''}, last QP's KKT "
                f"residual {within} {tol:g}")
        text = _RTI_TEXT[key] = f"{text}; {qp_native}" if qp_native else text
    return text


_RTI_TEXT: dict[tuple[int, bool, float, str], str] = {}


def _rti_status(qp_status: Status, native: str = "") -> Status:
    """An RTI step's status from its QP's: a solved QP is a usable, unconverged iterate.

    A failure DAQP reports by its exit flag (``-1`` infeasible, ``-4`` iteration limit,
    ...) is mapped to the matching shared status
    (:data:`~gmpc.backends.casadi_backend.DAQP_EXIT`).
    """
    if qp_status is Status.OPTIMAL:
        return Status.OPTIMAL_INACCURATE
    if not qp_status.ok:
        return DAQP_EXIT.get(native, qp_status)
    return qp_status


class RTIStep(BufferedStep):
    """One RTI control step of an :class:`RTIProblem` as a single buffered CasADi call.

    ``(pose, ref_inv, params, z0, shift, [u_prev], [extra]) -> (z, w, cost)`` with the
    trajectory ``z = [x_0..x_N, u_0..u_{N-1}]`` (stage-major): ``x_init`` from the pose
    (the formulation's own formula, traced), the guess ``z0`` shifted by one stage when
    ``shift = 1`` (last stage repeated), the linearized QP's data and solve, and the new
    trajectory, ``iterations`` times. Equal to :meth:`RTIProblem.solve` on the same data
    (tests pin it to 1e-9).

    The QP plugin runs with ``error_on_fail``: a failed solve raises inside the call (or,
    compiled to C, returns a nonzero code) and only then are its statistics read for the
    shared status; a successful step reads none unless ``solver_stats`` is set.

    Args:
        problem: The compiled RTI problem.
        initial_state: ``x_init = initial_state(pose, ref_pose_inv)``, traceable with
            CasADi symbols.

    """

    def __init__(self, problem: RTIProblem, initial_state: Callable[[Any, Any], Any]) -> None:
        self.problem = P = problem
        N, nx, nu, npar = P.horizon, P.nx, P.nu, P.np
        X, Ri = ca.SX.sym("pose", 3, 3), ca.SX.sym("ref_inv", 3, 3)
        x_init_fn = ca.Function("x_init", [X, Ri], [ca.vec(initial_state(X, Ri))])
        self._initial_state = x_init_fn
        n_extra = nx - x_init_fn.numel_out(0)
        if n_extra < 0:
            raise ValueError(f"initial_state gives {x_init_fn.numel_out(0)} states, the "
                             f"problem has {nx}")
        pose, ref_inv = ca.MX.sym("pose", 9), ca.MX.sym("ref_inv", 9)  # row-major 3x3
        # the caller's stage parameters; the weights' (the problem's data, the same at
        # every stage) are an input of their own, bound once
        par = ca.MX.sym("params", (N + 1) * P.np_data)
        theta = ca.MX.sym("theta", P.theta.size)
        nz = (N + 1) * nx + N * nu
        z0, shift = ca.MX.sym("z0", nz), ca.MX.sym("shift")
        u_prev = ca.MX.sym("u_prev", nu if P.ocp.needs_u_prev else 0)
        extra = ca.MX.sym("extra", n_extra)
        x_init = x_init_fn(ca.reshape(pose, 3, 3).T, ca.reshape(ref_inv, 3, 3).T)
        if n_extra:
            x_init = ca.vertcat(x_init, extra)
        Xg = ca.reshape(z0[:(N + 1) * nx], nx, N + 1)
        Ug = ca.reshape(z0[(N + 1) * nx:], nu, N)
        Xs = shift * ca.horzcat(Xg[:, 1:], Xg[:, N]) + (1 - shift) * Xg
        Us = shift * ca.horzcat(Ug[:, 1:], Ug[:, N - 1]) + (1 - shift) * Ug
        Pm = ca.reshape(par, P.np_data, N + 1)
        if P.theta.size:
            Pm = ca.vertcat(Pm, ca.repmat(theta, 1, N + 1))
        ins = [pose, ref_inv, par, z0, shift, u_prev, extra]
        names = ["pose", "ref_inv", "params", "z0", "shift", "u_prev", "extra"]

        tol = P.tol

        def adaptive(body: ca.Function, first: list[Any], iterations: int,
                     summed: tuple[int, ...] = ()) -> list[Any]:
            """Repeat ``body`` while the SQP step is not below ``tol``.

            ``body(X, U, x_init, Pm, u_prev) -> (X', U', outputs..., step)``; ``first`` is its
            result at the guess (the first iteration). Each later iteration, ``iterations``
            in all at most, is a ``casadi.Function.conditional``, skipped once the step fell
            below ``tol``. Returns the last result with the count of iterations appended;
            the outputs at the indices ``summed`` are summed over the iterations instead.
            """
            n_out = body.n_out()
            syms = [ca.MX.sym(f"s{i}", body.sparsity_out(i)) for i in range(n_out)]
            cnt = ca.MX.sym("count")
            xi, pmi, upi = (ca.MX.sym("x_init", nx), ca.MX.sym("Pm", npar, N + 1),
                            ca.MX.sym("u_prev", u_prev.numel()))
            nxt = list(body(syms[0], syms[1], xi, pmi, upi))
            for i in summed:
                nxt[i] = nxt[i] + syms[i]
            done = nxt[n_out - 1] < tol
            args = [*syms, cnt, xi, pmi, upi]
            again = ca.Function("sqp_again", args, [*nxt, cnt + 1, done])
            keep = ca.Function("sqp_keep", args, [*syms, cnt, 1])
            step = ca.Function.conditional("sqp_iteration", [again], keep)
            state = [*first, 1, first[n_out - 1] < tol]
            for _ in range(iterations - 1):
                state = list(step(state[-1], *state[:-1], x_init, Pm, u_prev))
            return state[:-1]

        def sqp_body(one_iteration: Callable[..., list[Any]]) -> ca.Function:
            """``one_iteration(X, U, x_init, Pm, u_prev)`` as a function of fresh symbols."""
            xi, Xi, Ui = ca.MX.sym("x", nx), ca.MX.sym("X", nx, N + 1), ca.MX.sym("U", nu, N)
            pmi, upi = ca.MX.sym("Pm", npar, N + 1), ca.MX.sym("up", u_prev.numel())
            return ca.Function("sqp_body", [Xi, Ui, xi, pmi, upi],
                               one_iteration(Xi, Ui, xi, pmi, upi))

        def step_norm(X: Any, U: Any, Xl: Any, Ul: Any) -> Any:
            return ca.fmax(ca.mmax(ca.fabs(ca.vec(X - Xl))), ca.mmax(ca.fabs(ca.vec(U - Ul))))

        def make(S: ca.Function, iterations: int, tag: str) -> ca.Function:
            """The step through the QP solver ``S`` (of the linearized OCP's QP)."""
            qp = P.qp
            core, condensed = qp.nw_core, qp.transcription == "condensed"
            n_slack = qp.nw - core
            lbx, ubx = qp._in["lbx"], qp._in["ubx"]
            lbg, ubg = qp._in["lbg"], qp._in["ubg"]

            def one(X: Any, U: Any, x_init: Any, Pm: Any, u_prev: Any) -> list[Any]:
                Xl = ca.horzcat(x_init, X[:, 1:])
                Pext = ca.vertcat(Pm, Xl, ca.horzcat(U, ca.MX.zeros(nu, 1)))
                p = ca.vertcat(x_init, ca.vec(Pext), u_prev)
                if condensed:
                    w0 = ca.vertcat(ca.vec(U), ca.MX.zeros(n_slack, 1))
                else:
                    w0 = ca.vertcat(ca.vec(ca.vertcat(Xl[:, :N], U)), Xl[:, N],
                                    ca.MX.zeros(n_slack, 1))
                sol = S(x0=w0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
                w, cost, kkt = sol["x"], sol["f"], qp.kkt_residual_of(sol, p, lbx, ubx)
                if condensed:  # the dynamics' coefficients from the QP data (one evaluation)
                    assert qp._affine_rollout is not None
                    Un = ca.reshape(w[:core], nu, N)
                    Xn = qp._affine_rollout(x_init, w[:core], sol["dyn"])
                else:
                    full = ca.reshape(ca.vertcat(w[:core], ca.MX.zeros(nu, 1)), nx + nu, N + 1)
                    Xn, Un = full[:nx, :], full[nx:, :N]
                return [Xn, Un, w, cost, kkt, step_norm(Xn, Un, Xl, U)]

            if tol > 0 and iterations > 1:
                body = sqp_body(one)
                X, U, w, cost, kkt, _, count = adaptive(body, one(Xs, Us, x_init, Pm, u_prev),
                                                        iterations)
            else:
                X, U = Xs, Us
                for _ in range(iterations):
                    X, U, w, cost, kkt, _ = one(X, U, x_init, Pm, u_prev)
                count = iterations
            z = ca.vertcat(ca.vec(X), ca.vec(U))
            # kkt: the scaled KKT residual of the last Gauss-Newton QP (gmpc.backends.kkt)
            return ca.Function(f"{P.ocp.name}_rti_{tag}", [*ins, theta],
                               [z, w, cost, count, kkt], [*names, "theta"],
                               ["z", "w", "cost", "iterations", "kkt"])

        # the Riccati step's active sets: per SQP iteration, the final set of the previous
        # control step (inputs held at the lower / upper bound), shifted by one stage in the
        # call; the last entry is 1 when they are valid (a warm step after a Riccati step)
        n_sets = max(P.iterations, P.cold_iterations)
        sets = ca.MX.sym("sets", 2 * nu * N * n_sets + 1)

        def make_riccati(iterations: int, tag: str) -> ca.Function:
            """The step through the Riccati active-set QP step.

            Outputs also ``conv`` (1 when the last QP's active set settled) and the sets.
            """
            R = P.riccati
            assert R is not None
            cold = tag.startswith("cold")
            lo, hi = ca.DM(R.lo), ca.DM(R.hi)
            cap = P.active_set_sweeps[int(cold)]
            end_clipped = P.unsettled == "clip"
            valid = shift * sets[-1]
            carry = P.warm_active_set

            def warm(i: int) -> tuple[Any, Any, Any]:
                """The stored set of SQP iteration ``i``, shifted by one stage."""
                block = ca.reshape(sets[2 * nu * N * i:2 * nu * N * (i + 1)], nu, 2 * N)
                at_lo, at_hi = block[:, :N], block[:, N:]
                return (valid, ca.horzcat(at_lo[:, 1:], at_lo[:, N - 1]),
                        ca.horzcat(at_hi[:, 1:], at_hi[:, N - 1]))

            def one(X: Any, U: Any, x_init: Any, Pm: Any, clip: bool,
                    ws: tuple[Any, Any, Any] | None = None) -> list[Any]:
                if clip:  # only a linearization point: keep it in the box
                    U = ca.fmin(ca.fmax(U, lo), hi)
                Xn, Un, cost, conv, _, _, sweeps = R.step(x_init, X, U, Pm, cap, ws,
                                                          end_clipped)
                return [Xn, Un, cost, conv, sweeps,
                        step_norm(Xn, Un, ca.horzcat(x_init, X[:, 1:]), U)]

            out_sets: Any = sets
            if tol > 0 and iterations > 1:  # the sets start from U's bounds
                body = sqp_body(lambda X, U, x, Pm, up: one(X, U, x, Pm, True))
                X, U, cost, conv, sweeps, _, count = adaptive(
                    body, one(Xs, Us, x_init, Pm, False), iterations, summed=(4,))
                out_sets = ca.vertcat(sets[:-1], 0)
            else:
                X, U = Xs, Us
                new_sets = []
                sweeps = 0
                for i in range(iterations):
                    if i > 0:  # only a linearization point: keep it in the box
                        U = ca.fmin(ca.fmax(U, lo), hi)
                    X, U, cost, conv, at_lo, at_hi, n = R.step(x_init, X, U, Pm, cap,
                                                               warm(i) if carry else None,
                                                               end_clipped)
                    new_sets.append(ca.vec(ca.horzcat(at_lo, at_hi)))
                    sweeps = sweeps + n
                count = iterations
                out_sets = ca.vertcat(*new_sets, sets[2 * nu * N * iterations:-1], 1)
            z = ca.vertcat(ca.vec(X), ca.vec(U))
            return ca.Function(f"{P.ocp.name}_rti_riccati_{tag}", [*ins, sets, theta],
                               [z, ca.vec(U), cost, conv, count, out_sets, sweeps],
                               [*names, "sets", "theta"],
                               ["z", "w", "cost", "conv", "iterations", "sets_out", "sweeps"])

        self._make = make
        self._make_riccati = make_riccati
        self.structured = P.riccati is not None
        self.compiled = False
        self.codegen_notice = ""
        # preallocated buffers
        self.pose, self.ref_inv = np.zeros(9), np.zeros(9)
        self.params = np.zeros((N + 1) * P.np_data)
        self.theta = P.theta.copy()  # bound once (the weights' stage parameters)
        self.z0, self.shift = np.zeros(nz), np.zeros(1)
        self.u_prev, self.extra = np.zeros(u_prev.numel()), np.zeros(n_extra)
        nw = N * nu if self.structured else P.qp.nw
        self.z, self.w, self._cost = np.zeros(nz), np.zeros(nw), np.zeros(1)
        self._conv = np.ones(1)  # the Riccati step's "active set settled" flag
        self._count = np.zeros(1)  # SQP iterations of the last call
        # the scaled KKT residual of the last call's last QP (NaN: the Riccati step, which
        # keeps no multipliers; gmpc.backends.kkt)
        self._kkt = np.full(1, np.nan)
        self._sweeps = np.zeros(1)  # the Riccati step's active-set sweeps of the last call
        n_sets = 2 * nu * N * max(P.iterations, P.cold_iterations) + 1
        self._sets_in, self._sets_out = np.zeros(n_sets), np.zeros(n_sets)
        self.fallbacks = 0  # steps the Riccati step handed to the QP solver
        self.capped = 0  # steps whose last QP ended in the clipped point (unsettled="clip")
        self._clip = P.unsettled == "clip"
        self.x = self.z[:(N + 1) * nx].reshape(N + 1, nx)
        self.u = self.z[(N + 1) * nx:].reshape(N, nu)
        self._x0 = self.z0[:(N + 1) * nx].reshape(N + 1, nx)
        self._u0 = self.z0[(N + 1) * nx:].reshape(N, nu)
        self._build()
        self.solver_time_s, self.qp_iterations, self.native_status = float("nan"), -1, ""

    def _build(self) -> None:
        """Build the warm and cold step functions (C when asked and possible), bind them."""
        P = self.problem
        if self.structured:
            self.F_interpreted = self._make_riccati(P.iterations, "step")
            self.F_cold_interpreted = self._make_riccati(P.cold_iterations, "cold")
            # no QP plugin inside: no statistics to read (never used for the Riccati step)
            self._stats_warm, self._stats_cold = self.F_interpreted, self.F_cold_interpreted
        else:
            with quiet_stdout():  # one solver object each: their statistics stay apart
                S, self._stats_warm = _failing_solver(P.qp, f"{P.ocp.name}_rti")
                self.F_interpreted = self._make(S, P.iterations, "step")
                S, self._stats_cold = _failing_solver(P.qp, f"{P.ocp.name}_rti_cold")
                self.F_cold_interpreted = self._make(S, P.cold_iterations, "cold")
        F, Fc = self.F_interpreted, self.F_cold_interpreted
        self.compiled = False
        if P.codegen:

            Fs = compiled([F, Fc])
            if Fs is not None:
                (F, Fc), self.compiled = Fs, True
        self.F, self.F_cold = F, Fc
        args = [self.pose, self.ref_inv, self.params, self.z0, self.shift, self.u_prev,
                self.extra] + ([self._sets_in] if self.structured else []) + [self.theta]
        outs = ([self.z, self.w, self._cost] + ([self._conv] if self.structured else [])
                + [self._count] + ([self._sets_out, self._sweeps] if self.structured
                                   else [self._kkt]))
        with quiet_stdout():
            self._buf_warm, self._eval_warm = bind(F, args, outs)
            self._buf_cold, self._eval_cold = bind(Fc, args, outs)
            # a failed compiled QP is evaluated again by the interpreted step (bound to
            # the same buffers), whose QP solver's statistics give its own status
            # (the buffers are kept: an evaluation needs its buffer alive)
            self._interpreted = (
                {"warm": bind(self.F_interpreted, args, outs),
                 "cold": bind(self.F_cold_interpreted, args, outs)}
                if self.compiled and not self.structured else {})
        self._mems = {"warm": -1, "cold": -1}
        self._use("cold")

    def batch_functions(self, instance: int = 0) -> tuple[ca.Function, ca.Function, bool]:
        """Warm and cold step functions whose QP does not raise on a failure, for mapping.

        A mapped call (:func:`gmpc.batch.batch_closed_loop`) cannot stop at one failed
        instance; its results are checked a posteriori instead. Compiled to C when the
        problem asks for it (the C step returns a nonzero code on a failed QP, so a
        failing batch step is re-run instance by instance; ``instance`` picks a separate
        copy of the library, one per calling thread, see
        :func:`gmpc.backends.codegen.compiled`). Returns ``(warm, cold, compiled)``.
        """
        P = self.problem
        if self.structured:  # outputs (z, w, cost, conv): see :meth:`qp_step`
            warm = self._make_riccati(P.iterations, "batch")
            cold = self._make_riccati(P.cold_iterations, "cold_batch")
        else:
            dense = P.qp._affine_rollout is not None
            with quiet_stdout():
                S, _ = P.qp._new_solver(f"{P.ocp.name}_rti_batch", dyn=dense)
                warm = self._make(S, P.iterations, "batch")
                S, _ = P.qp._new_solver(f"{P.ocp.name}_rti_batch_cold", dyn=dense)
                cold = self._make(S, P.cold_iterations, "batch_cold")
        if P.codegen:

            fns = compiled([warm, cold], instance)
            if fns is not None:
                return fns[0], fns[1], True
        return warm, cold, False

    def _use(self, which: str) -> None:
        """Make the warm or the cold step function the one :meth:`solve` evaluates."""
        self._which = which
        if which == "warm":
            self._buf, self._eval, self.S = self._buf_warm, self._eval_warm, self._stats_warm
        else:
            self._buf, self._eval, self.S = self._buf_cold, self._eval_cold, self._stats_cold
        self._mem = self._mems[which]

    def reset(self) -> None:
        """Forget the trajectory; stateful QP plugins get a fresh solver object."""
        self.z0[:] = 0.0
        self.z[:] = 0.0
        self._sets_in[:] = 0.0
        self._sets_out[:] = 0.0
        if self.problem.qpsol in CasadiProblem.STATEFUL and max(self._mems.values()) >= 0:
            self._build()

    def set_guess(self, u: np.ndarray, x: np.ndarray) -> None:
        """The linearization trajectory: inputs ``(N, nu)``, states ``(N + 1, nx)``."""
        self._u0[:] = u
        self._x0[:] = x
        self.shift[0] = 0.0
        self._use("cold")

    def shift_guess(self) -> None:
        """Linearize along the last solution shifted by one stage (done inside the call)."""
        self.z0[:] = self.z
        self._sets_in[:] = self._sets_out  # the Riccati step's active sets (see _build)
        self.shift[0] = 1.0
        if self._which != "warm":
            self._use("warm")

    def solve(self, pose: np.ndarray, ref_pose_inv: np.ndarray, params: np.ndarray,
              u_prev: np.ndarray | None = None) -> Status:
        """Run the step from the current guess; returns the shared status."""
        self._describe = False
        self.pose[:] = pose.ravel()
        self.ref_inv[:] = ref_pose_inv.ravel()
        self.params[:] = params.ravel()
        if self.u_prev.size:
            self.u_prev[:] = self.problem._u_prev(u_prev)
        z = self.z
        z[-1] = math.nan  # written only by a finished call (every z depends on the QP)
        if self.structured:
            self._eval()
            if math.isfinite(self._cost[0]) and (self._conv[0] == 1.0 or self._clip):
                self.solver_time_s, self.qp_iterations = float("nan"), int(self._sweeps[0])
                self.native_status = ""
                if self._conv[0] != 1.0:  # unsettled="clip": the feasible point, counted
                    self.capped += 1
                    self.native_status = "active set capped (clipped feedback law)"
                return Status.OPTIMAL_INACCURATE
            return self._fallback(pose, ref_pose_inv, params, u_prev)
        try:
            if self._mem < 0:
                with quiet_stdout():
                    self._eval()
                self._mem = 0 if self.compiled else _find_memory(self.S)
                self._mems[self._which] = self._mem
            else:
                self._eval()
        except RuntimeError as exc:  # the QP failed (error_on_fail) or a plugin raised
            return self._failed(str(exc))
        if self.compiled and z[-1] != z[-1] and self._buf.ret() != 0:  # NaN: check the code
            try:  # the interpreted step on the same inputs raises with the QP's own status
                with quiet_stdout():
                    self._interpreted[self._which][1]()
            except RuntimeError as exc:
                return self._failed(str(exc), interpreted=True)
            return self._failed("the compiled QP solve returned failure")
        if self.problem.solver_stats and not self.compiled:
            stats = self.S.stats(self._mem)
            self.solver_time_s = _solver_time(stats)
            self.qp_iterations = int(stats.get("iter_count", stats.get("n_iter", -1)) or -1)
            self.native_status = str(stats.get("return_status", ""))
        if not math.isfinite(self._cost[0]):  # a NaN anywhere in the step reaches it
            return Status.NUMERICAL_ERROR
        if not self.problem.solver_stats or self.compiled:
            self._native = ""
        self._describe = True  # native_status says what the step is (formatted when read)
        return Status.OPTIMAL_INACCURATE

    _native = ""
    _describe = False

    @property
    def native_status(self) -> str:
        """The last step's native status.

        For a solved step, what an RTI step is (:func:`rti_native`: its Gauss–Newton QPs
        and the last QP's KKT residual).
        """
        if self._describe:
            return rti_native(self.sqp_iterations, float(self._kkt[0]),
                              self.problem.qp.kkt_tol, self._native)
        return self._native

    @native_status.setter
    def native_status(self, value: str) -> None:
        self._native, self._describe = value, False

    def _fallback(self, pose: np.ndarray, ref_pose_inv: np.ndarray, params: np.ndarray,
                  u_prev: np.ndarray | None) -> Status:
        """The same step by the general QP solver (the Riccati active set did not settle)."""
        self.fallbacks += 1
        res = self.qp_step(pose, ref_pose_inv, params, self.z0, bool(self.shift[0]),
                           self._which == "cold", self.extra, u_prev)
        self.x[:], self.u[:] = res.x, res.u
        self.w[:] = res.u.ravel()
        self._count[0] = self.problem.sqp_iterations
        self._cost[0] = res.cost
        self.solver_time_s, self.qp_iterations = res.solver_time_s, res.iterations
        self.native_status = res.native_status
        return res.status

    def qp_step(self, pose: np.ndarray, ref_pose_inv: np.ndarray, params: np.ndarray,
                z0: np.ndarray, shift: bool, cold: bool, extra: np.ndarray,
                u_prev: np.ndarray | None = None) -> SolveResult:
        """One step of the Riccati step's inputs by the general QP, step by step.

        For the steps whose active set did not settle (``conv = 0``): the same
        linearization point (``z0``, shifted when ``shift``), :meth:`RTIProblem.solve`
        (each SQP iteration's QP by the sparse QP built with the problem, PIQP by
        default: 3-4 ms per handed-over step at N = 50, measured). Used by :meth:`solve`
        and by :func:`gmpc.batch.batch_closed_loop` for such instances.
        """
        P = self.problem
        N, nx = P.horizon, P.nx
        x0 = np.concatenate([self.x_init(pose, ref_pose_inv), extra])
        X = np.array(z0[:(N + 1) * nx]).reshape(N + 1, nx)
        U = np.array(z0[(N + 1) * nx:]).reshape(N, P.nu)
        if shift:
            X[:-1], U[:-1] = X[1:].copy(), U[1:].copy()
        guess = SolveResult(Status.NOT_SOLVED if cold else Status.OPTIMAL_INACCURATE, U, X,
                            0.0, 0.0)
        res = P.solve(x0, np.asarray(params).reshape(N + 1, P.np_data), guess, u_prev)
        res.native_status = f"active set unsettled; {P.qpsol}: {res.native_status}"
        return res

    def _failed(self, message: str, interpreted: bool = False) -> Status:
        """Status of a failed call: the QP solver's own, from its statistics.

        ``interpreted``: the failure is that of the interpreted step (also after a failed
        compiled call), whose QP solver holds the statistics.
        """
        self.z[:] = np.nan
        self._kkt[0] = np.nan
        self.solver_time_s, self.qp_iterations = float("nan"), -1
        status = Status.ERROR
        self.native_status = message[:200]
        if interpreted or not self.compiled:
            try:
                if interpreted and self.compiled:  # its one memory: the buffered call's
                    stats = self.S.stats(_find_memory(self.S))
                else:
                    if self._mem < 0:
                        self._mem = self._mems[self._which] = _find_memory(self.S)
                    stats = self.S.stats(self._mem)
            except RuntimeError:
                return status
            self.native_status = str(stats.get("return_status", "")) or self.native_status
            status = _rti_status(from_casadi(stats), self.native_status)
            if status.ok:  # the plugin reported success but the call failed later
                status = Status.ERROR
        return status

    @property
    def sqp_iterations(self) -> int:
        """SQP iterations (QP solves) of the last step."""
        return int(self._count[0])

    @property
    def iterations(self) -> int:
        """QP iterations of the last step (-1 where unknown)."""
        return self.qp_iterations

    def result(self, status: Status, wall_time_s: float = 0.0) -> SolveResult:
        """The last step as a :class:`~gmpc.backends.base.SolveResult` (copies)."""
        return SolveResult(status, self.u.copy(), self.x.copy(), self.cost, wall_time_s,
                           self.solver_time_s, self.qp_iterations, self.native_status,
                           slack={} if self.structured else self.problem.qp.slacks(self.w),
                           kkt_residual=float(self._kkt[0]))


def _failing_solver(qp: CasadiProblem, name: str) -> tuple[ca.Function, ca.Function]:
    """A fresh solver of the QP with ``error_on_fail`` set (failures raise in the call)."""
    saved = qp._opts
    qp._opts = {**saved, "error_on_fail": True}
    try:
        return qp._new_solver(name, dyn=qp._affine_rollout is not None)
    finally:
        qp._opts = saved
