"""The plant interface shared by the kinematic and MuJoCo plants."""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from gmpc.robots import Robot


@runtime_checkable
class Plant(Protocol):
    """What :func:`gmpc.closed_loop` needs from a plant.

    Attributes:
        robot: The robot (limits, geometry).
        dt: Control period (s).
        pose: Current pose, 3x3.
        applied: Input applied at the last step after saturation (and delay), ``(2,)``.
        saturated: Whether the last requested input reached or exceeded a limit.

    """

    robot: Robot
    dt: float
    pose: np.ndarray
    applied: np.ndarray
    saturated: bool

    def reset(self, start: Any) -> np.ndarray:
        """Place the robot at ``start`` (``(x, y, θ)`` or 3x3) and return the pose."""
        ...

    def step(self, u: np.ndarray) -> np.ndarray:
        """Apply ``u = (μ, ω)`` for one period and return the new pose."""
        ...
