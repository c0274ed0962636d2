"""Backend plugin interface: a compiled problem built once, solved with per-step data."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gmpc.status import Status
from problems.base import StageModel

__all__ = ["SolveResult", "CompiledProblem"]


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
    warm: dict[str, Any] = field(default_factory=dict, repr=False)


class CompiledProblem(ABC):
    """The solver problem of one controller, built once.

    Per-step data: ``x_init`` ``(nx,)`` and stage parameters ``params`` ``(N + 1, np)``.

    Attributes:
        backend: Backend name.
        solver: Solver name.
        horizon: N.
        build_time_s: Wall time spent building (s).

    """

    backend: str
    solver: str
    horizon: int
    build_time_s: float

    def __init__(self, model: StageModel, horizon: int, Q: np.ndarray, R: np.ndarray,
                 Qf: np.ndarray, u_min: np.ndarray, u_max: np.ndarray, solver: str,
                 options: dict[str, Any]) -> None:
        self.model = model
        self.horizon = horizon
        self.nx, self.nu, self.np = model.nx, model.nu, model.np
        self.Q, self.R, self.Qf = Q, R, Qf
        self.u_min, self.u_max = np.asarray(u_min, float), np.asarray(u_max, float)
        self.solver = solver
        self.options = dict(options)

    def reset(self) -> None:  # noqa: B027 - optional hook, stateless problems keep it
        """Forget warm-start state kept between solves (called by ``MPC.reset``)."""

    @abstractmethod
    def solve(self, x_init: np.ndarray, params: np.ndarray,
              guess: SolveResult | None = None) -> SolveResult:
        """Solve for ``x_init`` and ``params``; ``guess`` (already shifted) warm-starts."""


def shift(result: SolveResult) -> SolveResult:
    """The previous solution shifted by one step (last entries repeated), for warm starts."""
    u = np.concatenate((result.u[1:], result.u[-1:]))
    x = np.concatenate((result.x[1:], result.x[-1:]))
    return SolveResult(result.status, u, x, result.cost, 0.0, warm=result.warm)
