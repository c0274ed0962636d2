"""Exact kinematic plant: ``X <- X Exp(C u dt)`` with saturation, noise, delay and lag."""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from gmpc import kinds as constraint_decls
from gmpc.errors import (
    ValidationError,
    check_finite,
    check_positive,
    check_shape,
    check_time_constant,
)
from gmpc.kinds.keepout import clearance_now
from gmpc.lag import FirstOrderLag
from gmpc.lie import se2
from gmpc.references import as_pose
from gmpc.robots import Robot, get_robot

__all__ = ["KinematicPlant"]


class KinematicPlant:
    """Exact integration of the unicycle on SE(2) under a zero-order-held input.

    Each step saturates the requested input to the robot's limits, optionally delays it
    by ``delay`` steps (the queue starts at zero input), optionally passes it through a
    first-order lag (the applied input ``ū`` drives the step, then follows the command:
    ``ū <- a ū + (1 - a) u``, ``a = exp(-dt / input_lag)``, the discretization of
    :mod:`gmpc.lag`), adds seeded Gaussian noise to the body twist
    and integrates exactly: ``X <- X Exp((C u + n) dt)``.

    Args:
        robot: A :class:`~gmpc.robots.Robot` or its registry name.
        dt: Control period (s); default the robot's ``1 / rate_hz``.
        start: Initial pose ``(x, y, θ)`` or 3x3.
        twist_noise_std: Standard deviations ``(σ_vx, σ_vy, σ_ω)`` (m/s, m/s, rad/s) of
            additive body-twist noise; ``None`` = noiseless.
        delay: Input delay in control steps (>= 0).
        seed: Seed of the noise generator.
        input_lag: Time constant (s) of a first-order input lag (>= 0; 0 = none); the
            robot starts at rest.
        gain: Actuator gains ``(g_μ, g_ω)`` (> 0): the robot moves with ``(g_μ μ̄, g_ω ω̄)``
            for the applied input ``ū`` — a model mismatch (the paper's simulated Scout
            mini drives at 0.46 and yaws at about 0.1 of its command); ``applied`` stays
            the input the controller's command became after saturation, delay and lag.
        obstacles: Circular obstacles (:mod:`gmpc.kinds` keep-outs, or a spec's
            ``constraints``, whose obstacles are taken); the plant reports its geometric
            :attr:`clearance` to them (it does not stop the robot).

    """

    def __init__(
        self,
        robot: Robot | str,
        dt: float | None = None,
        start: Any = (0.0, 0.0, 0.0),
        twist_noise_std: Any = None,
        delay: int = 0,
        seed: int | None = 0,
        input_lag: float = 0.0,
        gain: Any = (1.0, 1.0),
        obstacles: Any = (),
    ) -> None:
        self.robot = get_robot(robot)
        self.dt = check_positive("dt", self.robot.dt if dt is None else dt)
        if twist_noise_std is None:
            self.noise_std = None
        else:
            std = check_shape("twist_noise_std", np.broadcast_to(twist_noise_std, (3,)), (3,))
            if np.any(std < 0):
                raise ValidationError("twist_noise_std", f"must be >= 0, got {std}")
            self.noise_std = std
        if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or delay < 0:
            raise ValidationError("delay", f"must be an integer >= 0, got {delay!r}")
        self.delay = int(delay)
        self.input_lag = check_time_constant("input_lag", input_lag)
        g = check_shape("gain", np.broadcast_to(np.asarray(gain, dtype=float), (2,)), (2,))
        if not np.all(g > 0):
            raise ValidationError("gain", f"actuator gains must be > 0, got {g}")
        self.gain = g
        self.seed = seed
        self.obstacles = constraint_decls.keep_outs_of(constraint_decls.parse(obstacles))
        self.reset(start)

    def reset(self, start: Any) -> np.ndarray:
        """Place the robot at ``start``, clear the delay queue, reseed the noise."""
        self.pose = as_pose(start, "start")
        self.applied = np.zeros(2)
        self._lag = FirstOrderLag(self.input_lag, self.dt)
        self.saturated = False
        self._queue: deque[np.ndarray] = deque([np.zeros(2)] * self.delay)
        self._rng = np.random.default_rng(self.seed)
        self.time = 0.0
        return self.pose

    @property
    def clearance(self) -> np.ndarray:
        """Signed distance (m) to each keep-out's shape now, ``(M,)``; < 0 = collision."""
        return clearance_now(self.pose, self.time, self.obstacles)

    def step(self, u: Any) -> np.ndarray:
        """Apply ``u = (μ, ω)`` (m/s, rad/s) for ``dt`` and return the new pose (3x3)."""
        u = check_finite("u", u)
        if u.shape != (2,):
            raise ValidationError("u", f"expected shape (2,), got {u.shape}")
        clipped, saturated = self.robot.clip(u)
        self.saturated = bool(saturated)
        if self.delay:
            self._queue.append(clipped)
            clipped = self._queue.popleft()
        clipped = self._lag.advance(clipped)
        self.applied = clipped
        zeta = np.array([self.gain[0] * clipped[0], 0.0, self.gain[1] * clipped[1]])
        if self.noise_std is not None:
            zeta = zeta + self._rng.normal(0.0, 1.0, 3) * self.noise_std
        self.pose = self.pose @ se2.exp(zeta * self.dt)
        self.time += self.dt
        return self.pose
