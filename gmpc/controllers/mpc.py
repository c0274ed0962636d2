"""Receding-horizon MPC over a compiled problem, built once per controller."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

import problems
from gmpc.backends import CompiledProblem, SolveResult
from gmpc.compile import compile_problem
from gmpc.controllers.base import StepInfo
from gmpc.controllers.fallback import InputLimits
from gmpc.controllers.window import ReferenceWindows
from gmpc.errors import SolverError, ValidationError, check_positive, check_se2
from gmpc.horizons import StatePoses
from gmpc.kinds import keep_outs_of
from gmpc.kinds.corridor import check_start_in_corridor
from gmpc.kinds.keepout import check_start
from gmpc.lag import FirstOrderLag
from gmpc.lie import se2
from gmpc.ocp import OCP
from gmpc.references import Reference
from gmpc.spec import Spec
from gmpc.status import Status

__all__ = ["MPC"]


class MPC:
    """Model predictive tracking controller for any registered formulation.

    At step ``k`` it forms ``x_init = formulation.initial_state(X_k, X_d,k)`` (for GMPC
    ``ψ₀ = Log(X_d,k⁻¹ X_k)``) and the stage parameters of the window ``k .. k+N``
    (precomputed once for the whole reference), solves the compiled problem warm-started
    from the shifted previous solution and returns the first input. On a solver failure it
    falls back to the shifted previous plan while one is left, else to the reference
    input ``u_d,k``, and records status and fallback in :attr:`info`. A fallback keeps
    the hard input limits: its inputs are projected onto the input bounds and the rate
    limit from the last applied input (:class:`~gmpc.controllers.fallback.InputLimits`).
    With obstacles among the constraints that open-loop fallback (projected the same way
    over its remaining steps) is first rolled out on the unicycle from the measured pose;
    if it would enter a keep-out (radius + margin) within the horizon the controller
    brakes instead (fallback ``brake``: each input driven to rest at the declared rate
    limit, or at once without one) unless braking, rolled out the same way, comes closer
    still (a moving obstacle). With
    ``spec.input_lag > 0`` the applied input is part of the model's state; the controller
    estimates it by running the same lag on the (saturated) commands it returns, starting
    from rest at :meth:`reset`.

    Args:
        spec: The controller spec; its ``dt`` must equal the reference's.
        reference: The reference to track.
        strict: Raise :class:`~gmpc.errors.SolverError` on the first failure instead of
            falling back.
        problem: A prebuilt compiled problem for ``spec`` (to share one across runs).
        time_budget_s: Wall-time budget of one controller call (s). A solve that returns
            later counts as ``TIME_LIMIT`` (its plan arrived too late for a real-time
            loop) and the fallback is applied; ``None`` = no budget.
        allow_reference_outside_bounds: Accept a reference whose inputs ``u_d`` leave the
            input bounds (it cannot be tracked exactly); by default that is an error.
        fused: Let the compiled problem run the whole step (initial state, QP data,
            solve) as one compiled call where it can (CasADi QP solvers,
            :class:`~gmpc.backends.casadi_backend.FusedStep`); same numbers as the
            step-by-step path, a fraction of the Python overhead.
        ocp: An OCP to compile instead of the formulation's own (e.g. with more cost
            terms or constraints, :meth:`gmpc.ocp.OCP.add`).

    Raises:
        ValidationError: ``dt`` mismatch, or reference inputs outside the bounds.
    """

    def __init__(self, spec: Spec, reference: Reference, *, strict: bool = False,
                 problem: CompiledProblem | None = None, time_budget_s: float | None = None,
                 allow_reference_outside_bounds: bool = False, fused: bool = True,
                 ocp: OCP | None = None) -> None:
        self.spec = spec.resolved()
        if not np.isclose(self.spec.dt, reference.dt, rtol=1e-9, atol=0):
            raise ValidationError("dt", f"spec.dt = {self.spec.dt} s differs from the "
                                        f"reference's dt = {reference.dt} s")
        lo, hi = np.array(self.spec.u_min), np.array(self.spec.u_max)
        bad = np.flatnonzero(np.any((reference.u_d < lo - 1e-12) | (reference.u_d > hi + 1e-12),
                                    axis=1))
        if bad.size and not allow_reference_outside_bounds:
            k = int(bad[0])
            raise ValidationError(
                "reference.u_d", f"step {k} needs (mu, omega) = {reference.u_d[k].tolist()}, "
                f"outside the bounds u_min {lo.tolist()}, u_max {hi.tolist()} "
                f"({bad.size} steps); widen u_min/u_max, slow the reference, or pass "
                "allow_reference_outside_bounds=True")
        self.reference = reference
        self.strict = strict
        self.time_budget_s = (None if time_budget_s is None
                              else check_positive("time_budget_s", time_budget_s))
        self.formulation = problems.get(self.spec.formulation)
        self.problem = problem if problem is not None else compile_problem(self.spec, ocp)
        self.build_time_s = self.problem.build_time_s
        self.name = f"{self.spec.formulation}/{self.spec.scheme}"
        N = self.spec.horizon
        windows = ReferenceWindows(self.formulation, reference, N, self.spec)
        # convex formulations linearize geometric constraints about the previous plan
        self._param_update = self.formulation.param_update(self.spec)
        self._params, self._u_d, self._ref_inv = windows.params, windows.u_d, windows.ref_inv
        self._lo, self._hi = lo, hi
        # input-lag model: the applied input is a state the pose does not give; it is
        # estimated by running the same lag on the commands sent
        self._lag = (FirstOrderLag(self.spec.input_lag, self.spec.dt)
                     if self.spec.input_lag > 0 else None)
        self.problem.bind_initial_state(self._initial_state, fuse=fused)
        # a fallback keeps the input box and the rate limit from the last applied input
        self._limits = InputLimits.of(lo, hi, self.spec.constraints, self.spec.dt)
        ocp = getattr(self.problem, "ocp", None)
        self._track_applied = (self._lag is not None or self._limits.rate_limited
                               or bool(ocp is not None and ocp.needs_u_prev))
        # with obstacles an infeasible step's open-loop fallback is checked on the unicycle
        # and replaced by braking (Δu per step: the rate limit, or at once) if it collides
        self._obstacles = keep_outs_of(self.spec.constraints)
        self._k = 0
        self.info = StepInfo()
        self.reset()

    def _initial_state(self, pose: Any, ref_pose_inv: Any) -> Any:
        """``x_init`` from the pose and the reference pose's inverse (numpy or CasADi)."""
        return self.formulation.initial_state(pose, None, ref_pose_inv)

    def reset(self) -> None:
        """Drop the warm start, the stored plan and the solver's own warm-start state."""
        self.problem.reset()
        self._warm = False  # the problem holds a successful solution to shift
        if self._lag is not None:
            self._lag.reset()  # lag model: the robot starts at rest
        self._u_last = np.zeros(2)  # the last applied (saturated) command, u_{-1}
        self._plan: np.ndarray | None = None
        self._plan_age = 0
        self._status: Status | None = None

    @property
    def fused(self) -> bool:
        """Whether a step is one compiled call (see :meth:`CasadiProblem.bind_initial_state`)."""
        return self.problem.fused

    @property
    def last_result(self) -> SolveResult | None:
        """The last solve (predicted inputs and states, status, times), or ``None``."""
        if self._status is None:
            return None
        res = self.problem.last_result(self._status)
        if res is not None:
            res.wall_time_s = self.info.wall_time_s  # the whole controller call
        return res

    def __call__(self, k: int, pose: np.ndarray) -> np.ndarray:
        """Input ``(μ, ω)`` at step ``k`` (0 <= k < reference.steps) for ``pose`` (3x3).

        Raises:
            ValidationError: ``k`` outside the reference, ``pose`` not in SE(2), or at
                ``k = 0`` (before any solve) a start inside a keep-out or farther from a
                hard corridor than one step can cover
                (:func:`gmpc.kinds.corridor.check_start_in_corridor`).
        """
        t0 = time.perf_counter()
        if not 0 <= k < self.reference.steps:
            last = self.reference.steps - 1
            raise ValidationError("k", f"step {k} outside the reference (0..{last})")
        pose = check_se2("pose", pose)  # finite, 3x3, in SE(2); about 1 µs
        N = self.spec.horizon
        params = self._params[k:k + N + 1]
        if self.spec.constraints:
            if k == 0:  # the start pose is known now: refused before the first solve
                check_start(self.spec.constraints, pose[:2, 2])
                check_start_in_corridor(self.spec.constraints, se2.to_xytheta(pose),
                                        self.reference.xytheta[1],
                                        np.maximum(np.abs(self._lo), np.abs(self._hi))
                                        * self.spec.dt)
        extra = self._lag.value if self._lag is not None else self._no_extra
        if self._param_update is not None:
            params = self._linearization(k, pose, params, extra)
        self._k = k
        status = self.problem.step(pose, self._ref_inv[k], params, extra=extra,
                                   u_prev=self._u_last, warm=self._warm,
                                   cold_guess=self._cold_guess)
        native, solver_time, iterations = self.problem.step_stats
        if (self.time_budget_s is not None and status.ok
                and time.perf_counter() - t0 > self.time_budget_s):
            status, native = Status.TIME_LIMIT, "over the per-step time budget"
        self._status = status
        if status.ok:
            plan = self.problem.plan
            u = plan[0].copy()
            self._plan, self._plan_age = plan.copy(), 0
            self._warm = self.spec.warm_start
            fallback = ""
        else:
            if self.strict:
                raise SolverError(f"{self.name} ({self.spec.backend}/{self.spec.solver}) failed "
                                  f"at step {k}: {status} ({native})")
            self._warm = False
            if self._plan is not None and self._plan_age + 1 < len(self._plan):
                self._plan_age += 1
                ahead, fallback = self._plan[self._plan_age:], "shifted"
            else:
                ahead, fallback = self._u_d[k:k + N], "reference"
            # within the input box and the rate limit from the last applied input (with
            # obstacles: every step of the open-loop rollout below, else the first only)
            ahead = self._limits.project(ahead if self._obstacles else ahead[:1],
                                         self._u_last)
            u = ahead[0].copy()
            if self._obstacles:
                # if the open-loop inputs would enter an obstacle's keep-out, stop instead
                # (within the rate limit) unless stopping comes closer still (a moving
                # obstacle); the braking profile is then the next guess
                clear = self._open_loop_clearance(k, pose, ahead)
                if clear < 0.0:
                    brake = self._brake_profile()
                    if self._open_loop_clearance(k, pose, brake) >= clear:
                        self._plan, self._plan_age = brake, 0
                        u, fallback = brake[0].copy(), "brake"
        if self._track_applied:  # only rate terms and the lag model read the applied input
            applied = np.clip(u, self._lo, self._hi)
            self._u_last = applied
            if self._lag is not None:
                self._lag.advance(applied)
        self.info = StepInfo(status, fallback, solver_time, time.perf_counter() - t0,
                             iterations)
        return u

    _no_extra = np.zeros(0)

    def _open_loop_clearance(self, k: int, pose: np.ndarray, u: np.ndarray) -> float:
        """Smallest clearance to a keep-out (radius + margin, m) of inputs run open loop.

        The inputs ``(n, 2)`` from step ``k``, saturated, are run on the unicycle (exact
        arcs) from the measured ``pose``; the obstacles are where they are at each step.
        """
        u = np.clip(u, self._lo, self._hi)
        X, dt = pose, self.spec.dt
        xy = np.empty((len(u), 2))
        for i, (mu, om) in enumerate(u):
            X = X @ se2.exp(np.array([mu * dt, 0.0, om * dt]))
            xy[i] = X[:2, 2]
        t = (k + 1 + np.arange(len(u))) * dt
        cl = [o.distance(xy, t) for o in self._obstacles]
        return float(min(c.min() for c in cl)) if cl and len(xy) else np.inf

    def _brake_profile(self) -> np.ndarray:
        """``(N, 2)``: from the last applied input to rest, each step within the rate limit."""
        return self._limits.brake(self._u_last, self.spec.horizon)

    _state_poses: StatePoses | None = None

    def prediction(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The plan applied at the last call: inputs ``(N, 2)`` and poses ``(N + 1, 3)``.

        The poses ``(x, y, θ)`` are the model's predicted states mapped to the plane
        (:class:`gmpc.horizons.StatePoses`). ``None`` when the last call fell back (no
        solution of its own was applied) or before the first call.
        """
        if self._status is None or not self._status.ok or self.info.fallback:
            return None
        res = self.problem.last_result()
        if res is None:
            return None
        if self._state_poses is None:  # built on first use: runs without it pay nothing
            self._state_poses = StatePoses(self.formulation, self.reference,
                                           self.spec.horizon)
        return np.array(res.u, dtype=float), self._state_poses(self._k, res.x)

    def _linearization(self, k: int, pose: np.ndarray, params: np.ndarray,
                       extra: np.ndarray) -> np.ndarray:
        """The window's parameters with the constraint linearization data of step ``k``.

        The guess is the stored plan shifted to this step (tail repeated; also after
        failed steps) or the reference inputs
        (:class:`gmpc.kinds.linearization.LinearizationUpdate`).
        """
        assert self._param_update is not None
        N = self.spec.horizon
        if self._plan is not None:
            a = min(self._plan_age + 1, N - 1)
            guess = np.vstack([self._plan[a:], np.repeat(self._plan[-1:], a, axis=0)])
        else:
            guess = self._u_d[k:k + N]
        if self._param_update.rollout is None:
            ok = self._status is not None and self._status.ok
            prev = self.problem.last_result() if ok else None
            return self._param_update(params, None if prev is None else prev.x)
        return self._param_update(params, None, (pose, self._ref_inv[k], extra), guess)

    def _cold_guess(self, x_init: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cold-start guess of the current step: the reference inputs and state guess."""
        k, N = self._k, self.spec.horizon
        return self._u_d[k:k + N].copy(), self._cold_states(k, x_init, self._params[k:k + N + 1])

    def _cold_states(self, k: int, x_init: np.ndarray, params: np.ndarray) -> np.ndarray:
        """Cold-start state guess ``(N + 1, nx)``.

        The formulation's guess, plus the reference inputs for the applied-input states
        of a lag model.
        """
        x = self.formulation.initial_guess(x_init, params)
        if self._lag is None:
            return x
        return np.hstack([x, self._u_d[k:k + len(x)]])

    @property
    def compiled(self) -> bool:
        """Whether a step is one call of generated C (:mod:`gmpc.backends.codegen_policy`)."""
        return bool(getattr(self.problem.fused_step, "compiled", False))

    @property
    def step_kind(self) -> str:
        """How a step runs: ``compiled`` (C), ``interpreted`` (one CasADi call) or ``steps``."""
        return "compiled" if self.compiled else "interpreted" if self.fused else "steps"

    def describe(self) -> dict[str, Any]:
        """Metadata for run records (``step``: :attr:`step_kind`)."""
        return {"controller": self.name, "spec": self.spec.to_dict(),
                "backend": self.spec.backend, "solver": self.spec.solver,
                "step": self.step_kind}
