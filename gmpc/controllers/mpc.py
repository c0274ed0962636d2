"""Receding-horizon MPC over a compiled problem, built once per controller."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

import problems
from gmpc.backends import CompiledProblem, SolveResult, compile_problem
from gmpc.backends.base import shift
from gmpc.controllers.base import StepInfo
from gmpc.errors import SolverError, ValidationError, check_shape
from gmpc.lie import se2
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
    input ``u_d,k``, and records status and fallback in :attr:`info`.

    Args:
        spec: The controller spec; its ``dt`` must equal the reference's.
        reference: The reference to track.
        strict: Raise :class:`~gmpc.errors.SolverError` on the first failure instead of
            falling back.
        problem: A prebuilt compiled problem for ``spec`` (to share one across runs).

    """

    def __init__(self, spec: Spec, reference: Reference, *, strict: bool = False,
                 problem: CompiledProblem | None = None) -> None:
        self.spec = spec.resolved()
        if not np.isclose(self.spec.dt, reference.dt, rtol=1e-9, atol=0):
            raise ValidationError("dt", f"spec.dt = {self.spec.dt} s differs from the "
                                        f"reference's dt = {reference.dt} s")
        self.reference = reference
        self.strict = strict
        self.formulation = problems.get(self.spec.formulation)
        self.problem = problem if problem is not None else compile_problem(self.spec)
        self.build_time_s = self.problem.build_time_s
        self.name = f"{self.spec.formulation}/{self.spec.scheme}"
        N = self.spec.horizon
        params = self.formulation.reference_params(reference)  # (K + 1, np)
        self._params = np.vstack([params, np.repeat(params[-1:], N, axis=0)])
        self._u_d = np.vstack([reference.u_d, np.repeat(reference.u_d[-1:], N, axis=0)])
        self._ref_inv = se2.inverse(reference.poses)
        self.info = StepInfo()
        self.reset()

    def reset(self) -> None:
        """Drop the warm start and the stored plan."""
        self._guess: SolveResult | None = None
        self._plan: np.ndarray | None = None
        self._plan_age = 0
        self.last_result: SolveResult | None = None

    def __call__(self, k: int, pose: np.ndarray) -> np.ndarray:
        """Input ``(μ, ω)`` at step ``k`` (0 <= k < reference.steps) for ``pose`` (3x3)."""
        t0 = time.perf_counter()
        if not 0 <= k < self.reference.steps:
            last = self.reference.steps - 1
            raise ValidationError("k", f"step {k} outside the reference (0..{last})")
        pose = check_shape("pose", pose, (3, 3))
        N = self.spec.horizon
        params = self._params[k:k + N + 1]
        x_init = self.formulation.initial_state(pose, self.reference.poses[k], self._ref_inv[k])
        guess = self._guess
        if guess is None:
            guess = SolveResult(Status.NOT_SOLVED, self._u_d[k:k + N].copy(),
                                self.formulation.initial_guess(x_init, params), 0.0, 0.0)
        res = self.problem.solve(x_init, params, guess)
        self.last_result = res
        if res.status.ok:
            u = res.u[0]
            self._plan, self._plan_age = res.u, 0
            self._guess = shift(res) if self.spec.warm_start else None
            fallback = ""
        else:
            if self.strict:
                raise SolverError(f"{self.name} ({self.spec.backend}/{self.spec.solver}) failed "
                                  f"at step {k}: {res.status} ({res.native_status})")
            self._guess = None
            if self._plan is not None and self._plan_age + 1 < len(self._plan):
                self._plan_age += 1
                u, fallback = self._plan[self._plan_age], "shifted"
            else:
                u, fallback = self._u_d[k], "reference"
        self.info = StepInfo(res.status, fallback, res.solver_time_s,
                             time.perf_counter() - t0, res.iterations)
        return np.array(u, dtype=float)

    def describe(self) -> dict[str, Any]:
        """Metadata for run records."""
        return {"controller": self.name, "spec": self.spec.to_dict(),
                "backend": self.spec.backend, "solver": self.spec.solver}
