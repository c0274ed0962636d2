"""Backend plugin interface: an OCP compiled once, solved with per-step data.

A backend turns an :class:`~gmpc.ocp.OCP` into a :class:`CompiledProblem`. Per step the
problem takes ``x_init`` ``(nx,)``, the stage parameters ``params`` ``(N + 1, np)`` and, for
OCPs with input-rate terms, the last applied input ``u_prev`` ``(nu,)``.

The control step is one method for every backend (:meth:`CompiledProblem.step`): it maps
the measured pose to ``x_init`` with the formulation's map bound by
:meth:`CompiledProblem.bind_initial_state`, warm-starts from the shifted previous solution
(or a cold guess), solves and keeps the result. Whether that is one compiled call (the
CasADi QPs' fused step) or several is the compiled problem's business, not the
controller's.
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gmpc.backends.lifting import lift_weights
from gmpc.errors import NotConvexError
from gmpc.ocp import OCP, align_angles
from gmpc.status import Status

__all__ = ["SolveResult", "CompiledProblem", "ColdGuess", "InitialState", "shift",
           "unsupported"]

#: ``x_init = initial_state(pose (3, 3), ref_pose_inv (3, 3))`` — numpy or CasADi.
InitialState = Callable[[Any, Any], Any]
#: ``(u (N, nu), x (N + 1, nx)) = cold_guess(x_init)`` for a cold start.
ColdGuess = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass
class SolveResult:
    """One solve of a compiled problem.

    Attributes:
        status: Shared :class:`~gmpc.status.Status`.
        u: Predicted inputs ``(N, nu)`` (m/s, rad/s).
        x: Predicted states ``(N + 1, nx)``.
        cost: Objective value.
        wall_time_s: Wall time of the solve call (s), including backend Python work.
        solver_time_s: Time the solver reports (s); NaN where it reports none.
        iterations: Solver iterations (-1 where unknown).
        native_status: The solver's own status string.
        slack: Slack of every soft constraint, by term name ``(rows,)`` stacked over its
            stages (empty when the OCP has none).
        kkt_residual: Scaled KKT residual of the solution (:mod:`gmpc.backends.kkt`); a
            solve its solver calls optimal with a residual above the tolerance is
            ``OPTIMAL_INACCURATE``. NaN where the backend does not compute it.
        warm: Backend data for warm-starting the next solve (duals, ...).

    """

    status: Status
    u: np.ndarray
    x: np.ndarray
    cost: float
    wall_time_s: float
    solver_time_s: float = float("nan")
    iterations: int = -1
    native_status: str = ""
    slack: dict[str, np.ndarray] = field(default_factory=dict)
    kkt_residual: float = float("nan")
    warm: dict[str, Any] = field(default_factory=dict, repr=False)


def shift(result: SolveResult) -> SolveResult:
    """The previous solution shifted by one step (last entries repeated), for warm starts."""
    u = np.concatenate((result.u[1:], result.u[-1:]))
    x = np.concatenate((result.x[1:], result.x[-1:]))
    return SolveResult(result.status, u, x, result.cost, 0.0, warm=result.warm)


def unsupported(term: str, where: str, able: str) -> NotConvexError:
    """The one error of a backend or solver that cannot express a term."""
    return NotConvexError("ocp", f"{where} cannot express {term}; use {able}")


class CompiledProblem(ABC):
    """The solver problem of one controller, built once from an OCP.

    Attributes:
        backend: Backend name.
        solver: Solver name.
        horizon: N.
        build_time_s: Wall time spent building (s).
        ocp: The OCP it was compiled from.

    """

    backend: str
    solver: str
    horizon: int
    build_time_s: float

    def __init__(self, ocp: OCP, solver: str, options: dict[str, Any]) -> None:
        self.ocp = ocp
        self.model = ocp.model
        self.horizon = ocp.horizon
        self.nx, self.nu, self.np = ocp.model.nx, ocp.model.nu, ocp.model.np
        self.u_min, self.u_max = ocp.input_box
        self.solver = solver
        self.options = dict(options)
        self._initial_state: InitialState | None = None
        self._last: SolveResult | None = None

    #: Stage-parameter values the problem appends to the caller's, the same at every
    #: stage: its diagonal cost weights (:func:`gmpc.backends.lifting.lift_weights`);
    #: empty when the weights are constants of the compiled graph.
    theta: np.ndarray = np.zeros(0)

    def _lift(self, ocp: OCP) -> OCP:
        """The OCP to compile, its diagonal weights as stage data (see :attr:`theta`).

        :attr:`ocp` stays the OCP given (the caller's stage parameters, constant weights);
        :attr:`model` and :attr:`np` become the compiled graph's.
        """
        lifted = lift_weights(ocp)
        self.model = lifted.ocp.model
        self.np, self.theta = lifted.ocp.model.np, lifted.theta
        return lifted.ocp

    @property
    def np_data(self) -> int:
        """Stage parameters a caller gives per stage (:attr:`np` without :attr:`theta`)."""
        return self.np - int(self.theta.size)

    def full_params(self, params: np.ndarray) -> np.ndarray:
        """The caller's stage parameters ``(N + 1, np_data)`` with :attr:`theta` appended."""
        params = np.asarray(params, dtype=float)
        if not self.theta.size:
            return params
        rows = params.reshape(-1, self.np_data)
        return np.hstack([rows, np.broadcast_to(self.theta, (len(rows), self.theta.size))])

    # ------------------------------------------------------------------ solving
    def reset(self) -> None:
        """Forget warm-start state kept between solves (called by ``MPC.reset``)."""
        self._last = None
        self._fused_last = None

    @abstractmethod
    def solve(self, x_init: np.ndarray, params: np.ndarray, guess: SolveResult | None = None,
              u_prev: np.ndarray | None = None) -> SolveResult:
        """Solve for ``x_init`` and ``params``; ``guess`` (already shifted) warm-starts.

        ``u_prev`` ``(nu,)`` is the last applied input, read by input-rate terms (zeros
        when not given).
        """

    def _u_prev(self, u_prev: np.ndarray | None) -> np.ndarray:
        return np.zeros(self.nu) if u_prev is None else np.asarray(u_prev, dtype=float)

    # ------------------------------------------------------------------ the control step
    def bind_initial_state(self, initial_state: InitialState, fuse: bool = True) -> None:
        """Set the map from the measured pose to ``x_init`` (the formulation's formula).

        Backends that fuse the step (when ``fuse``) trace it with CasADi symbols; the
        others evaluate it with numpy every step.
        """
        self._initial_state = initial_state

    @property
    def fused_step(self) -> Any:
        """The fused step of this problem, or ``None`` (step by step).

        A fused step is one compiled call per control step with the interface of
        :class:`~gmpc.backends.casadi_backend.FusedStep`: ``x_init``, ``set_guess``,
        ``shift_guess``, ``extra``, ``solve(pose, ref_pose_inv, params, u_prev)``, ``u``,
        ``native_status``, ``solver_time_s``, ``iterations`` and ``result(status, wall)``.
        Backends that fuse override this; :meth:`step` then takes the fused path.
        """
        return None

    @property
    def fused(self) -> bool:
        """Whether :meth:`step` is one compiled call."""
        return self.fused_step is not None

    def x_init(self, pose: np.ndarray, ref_pose_inv: np.ndarray) -> np.ndarray:
        """``x_init`` of the bound map (without the states the pose does not give)."""
        if self._initial_state is None:
            raise RuntimeError("bind_initial_state() first")
        return np.asarray(self._initial_state(pose, ref_pose_inv), dtype=float)

    def step(self, pose: np.ndarray, ref_pose_inv: np.ndarray, params: np.ndarray, *,
             extra: np.ndarray, u_prev: np.ndarray | None, warm: bool,
             cold_guess: ColdGuess) -> Status:
        """One control step; the result is kept (:meth:`last_result`, :attr:`plan`).

        Args:
            pose: Measured pose ``(3, 3)``.
            ref_pose_inv: Inverse of the reference pose of this step ``(3, 3)``.
            params: Stage parameters of the window ``(N + 1, np)``.
            extra: States the pose does not give (e.g. the applied input of a lag
                model), appended to ``x_init``; empty for none.
            u_prev: The last applied input ``(nu,)``, for input-rate terms.
            warm: Warm-start from the shifted previous solution (it must be a success).
            cold_guess: The guess for a cold start, from the pose's ``x_init``.

        Returns:
            The shared status of the solve.

        """
        t0 = time.perf_counter()
        fs = self.fused_step
        if fs is not None:  # one compiled call: guess, initial state, QP data, solve
            if warm:
                fs.shift_guess()
            else:
                fs.set_guess(*cold_guess(fs.x_init(pose, ref_pose_inv)))
            if extra.size:
                fs.extra[:] = extra
            status: Status = fs.solve(pose, ref_pose_inv, params, u_prev)
            self._fused_last = (status, time.perf_counter() - t0)
            return status
        x0 = self.x_init(pose, ref_pose_inv)
        last = self._last
        if warm and last is not None:
            guess = shift(last)
            align_angles(guess.x, x0, self.model.angle_states)
        else:
            u, x = cold_guess(x0)
            guess = SolveResult(Status.NOT_SOLVED, u, x, 0.0, 0.0)
        if extra.size:
            x0 = np.concatenate([x0, extra])
        res = self.solve(x0, params, guess, u_prev)
        res.wall_time_s = time.perf_counter() - t0
        self._last = res
        return res.status

    @property
    def plan(self) -> np.ndarray:
        """Inputs ``(N, nu)`` planned by the last :meth:`step` (a view; valid until the next)."""
        fs = self.fused_step
        if fs is not None:
            return np.asarray(fs.u)
        assert self._last is not None
        return self._last.u

    @property
    def step_stats(self) -> tuple[str, float, int]:
        """``(native status, solver time (s), iterations)`` of the last :meth:`step`."""
        fs = self.fused_step
        if fs is not None:
            return str(fs.native_status), float(fs.solver_time_s), int(fs.iterations)
        r = self._last
        assert r is not None
        return r.native_status, r.solver_time_s, r.iterations

    _fused_last: tuple[Status, float] | None = None

    def last_result(self, status: Status | None = None) -> SolveResult | None:
        """The last step's solve (its status overridden by ``status`` when given).

        For a fused step the arrays are copies of its buffers.
        """
        fs = self.fused_step
        if fs is not None:
            if self._fused_last is None:
                return None
            st, wall = self._fused_last
            res: SolveResult = fs.result(status if status is not None else st, wall)
            return res
        if self._last is None:
            return None
        if status is not None:
            self._last.status = status
        return self._last

    @staticmethod
    def finite_or_error(status: Status, value: float) -> Status:
        """``NUMERICAL_ERROR`` for a successful status with a non-finite result."""
        return Status.NUMERICAL_ERROR if status.ok and not math.isfinite(value) else status
