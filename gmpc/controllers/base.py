"""The controller interface the closed loop drives."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from gmpc.status import Status

__all__ = ["Controller", "StepInfo"]


@dataclass
class StepInfo:
    """What a controller reports about its last call.

    Attributes:
        status: Solver status (``OPTIMAL`` for feedback laws).
        fallback: ``""`` if the solution was applied, else the fallback used
            (``"shifted"`` previous plan, ``"reference"`` input, or ``"brake"`` when
            either would enter an obstacle's keep-out, :class:`~gmpc.controllers.MPC`;
            each kept within the input bounds and the rate limit).
        solver_time_s: Solver-reported time (s); NaN if unknown.
        wall_time_s: Wall time of the whole controller call (s).
        iterations: Solver iterations (-1 if unknown).

    """

    status: Status = Status.OPTIMAL
    fallback: str = ""
    solver_time_s: float = float("nan")
    wall_time_s: float = 0.0
    iterations: int = -1


@runtime_checkable
class Controller(Protocol):
    """A tracking controller: ``u = controller(k, pose)``.

    Attributes:
        name: Label for tables (e.g. ``gmpc/improved``).
        reference: The reference it tracks.
        info: :class:`StepInfo` of the last call.
        build_time_s: Time spent building solver problems (s); 0 for feedback laws.

    """

    name: str
    info: StepInfo
    build_time_s: float

    def reset(self) -> None:
        """Forget warm starts and internal state before a new run."""
        ...

    def __call__(self, k: int, pose: np.ndarray) -> np.ndarray:
        """Input ``(μ, ω)`` (m/s, rad/s) at step ``k`` for the measured pose (3x3)."""
        ...
