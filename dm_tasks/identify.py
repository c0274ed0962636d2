"""System identification on the MuJoCo robots: the input lag the wheel servos add.

The wheel speed servos (:mod:`dm_tasks.models`) make the body twist follow a commanded
``(μ, ω)`` with a lag the kinematic models do not have. :func:`input_lag` measures it the
way one would on the robot: from rest, command a step, read the body twist of every control
step from consecutive poses (``Log(X_k⁻¹ X_{k+1}) / dt``), and take the mean delay — the
area between the unit step and the normalized response, ``D = Σ_k (1 - y_k) dt``. The
first-order lag of :func:`gmpc.lag.with_input_lag` (``ū_{k+1} = a ū_k + (1 - a) u``,
``ū_k`` driving step ``k``) has mean delay ``dt / (1 - a)``; matching it gives
``a = 1 - dt / D`` and the time constant ``τ = -dt / ln a`` to put into
``Spec(input_lag=τ)``.

:func:`yaw_fade_speed` fits the one mapping parameter of the official Scout mini model
(:attr:`dm_tasks.official.OfficialParams.yaw_fade_speed`) to yaw gains measured while
cruising.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dm_tasks.plant import MujocoPlant
from gmpc.errors import GMPCError, ValidationError, check_positive, check_shape
from gmpc.lie import se2
from gmpc.references import pose_regulation
from gmpc.robots import Robot, get_robot

__all__ = ["step_response", "step_gain", "mean_delay", "input_lag", "yaw_fade_speed"]


def step_response(robot: Robot | str, command: tuple[float, float],
                  steps: int = 100, *, before: tuple[float, float] = (0.0, 0.0),
                  lead_steps: int = 0, model_params: Any = None) -> np.ndarray:
    """Body velocities ``(μ, ω)`` per control step after a step command.

    Protocol (as measured on the paper's simulator): place the robot at rest, hold
    ``before`` for ``lead_steps`` steps (settling at zero, or cruising), then hold
    ``command`` for ``steps`` steps.

    Args:
        robot: Robot or its name (its MuJoCo model, its control period).
        command: The commanded ``(μ, ω)`` (m/s, rad/s) of the step.
        steps: Control steps to record after the step.
        before: The command ``(μ, ω)`` held before the step.
        lead_steps: Steps ``before`` is held (>= 0); 0 = the step starts from rest.
        model_params: Physical model parameters (:func:`dm_tasks.load`); default per robot.

    Returns:
        ``(steps, 2)``: the mean forward speed and yaw rate over each step after it.

    """
    rob = get_robot(robot)
    steps = check_positive("steps", steps, integer=True)
    if isinstance(lead_steps, bool) or not isinstance(lead_steps, int) or lead_steps < 0:
        raise ValidationError("lead_steps", f"must be an integer >= 0, got {lead_steps!r}")
    ref = pose_regulation((0.0, 0.0, 0.0), dt=rob.dt, steps=steps + lead_steps + 1)
    plant = MujocoPlant(rob, ref, model_params=model_params)
    poses = [plant.reset((0.0, 0.0, 0.0))]
    u0 = check_shape("before", before, (2,))
    for _ in range(lead_steps):
        poses = [plant.step(u0)]
    u = check_shape("command", command, (2,))
    for _ in range(steps):
        poses.append(plant.step(u))
    P = np.array(poses)
    twist = se2.log(se2.inverse(P[:-1]) @ P[1:]) / rob.dt
    return twist[:, [0, 2]]


def step_gain(response: np.ndarray, command: float, settle: int = 20) -> float:
    """Gain of a step from zero: final value (mean of the last ``settle`` samples) / command.

    Raises:
        ValidationError: A zero command.

    """
    if command == 0:
        raise ValidationError("command", "a step gain needs a non-zero command")
    return float(np.mean(np.asarray(response)[-settle:])) / float(command)


def mean_delay(response: np.ndarray, dt: float, settle: int = 20) -> float:
    """Mean delay ``Σ (1 - y_k) dt`` (s) of a step response normalized by its final value.

    Args:
        response: Response per step ``(K,)``, starting from rest.
        dt: Step (s).
        settle: The final value is the mean of the last ``settle`` samples.

    Raises:
        GMPCError: The response does not settle away from zero.

    """
    final = float(np.mean(response[-settle:]))
    if not math.isfinite(final) or abs(final) < 1e-9:
        raise GMPCError("step response has no final value to normalize by")
    return float(np.sum(1.0 - np.asarray(response) / final) * dt)


def input_lag(robot: Robot | str, steps: int = 100) -> float:
    """Time constant τ (s) of the first-order input lag that matches the robot's servos.

    Steps of ``μ`` (half its limit) and of ``ω`` (a third of its limit) from rest; the mean
    delay of the two responses is averaged and converted to τ as in the module docstring.

    Raises:
        GMPCError: A mean delay no longer than one step (no lag to model).

    """
    rob = get_robot(robot)
    dt = rob.dt
    mu = 0.5 * float(rob.u_max[0])
    om = float(rob.u_max[1]) / 3.0
    delays = [mean_delay(step_response(rob, (mu, 0.0), steps)[:, 0], dt),
              mean_delay(step_response(rob, (0.0, om), steps)[:, 1], dt)]
    D = float(np.mean(delays))
    if D <= dt:
        raise GMPCError(f"mean delay {D:.4f} s is not longer than one step ({dt} s)")
    return -dt / math.log(1.0 - dt / D)


def yaw_fade_speed(speeds: Any, rest_gains: Any, cruise_gains: Any) -> float:
    """Fit ``v0`` (m/s) of the yaw fade ``g(μ) = 1 / (1 + |μ| / v0)`` to cruising yaw gains.

    Each target is a yaw step gain measured while cruising at ``speeds[i]``
    (``cruise_gains[i]``, e.g. the paper's simulator); ``rest_gains[i]`` is the model's own
    gain of the same ``ω`` step from rest, without a fade. The fade must scale one into the
    other: ``1 / g(μ_i) - 1 = |μ_i| / v0 = 1 / ρ_i - 1`` with ``ρ_i = cruise_i / rest_i``,
    a line through the origin in ``|μ|`` whose slope ``1 / v0`` is fitted by least squares.

    Args:
        speeds: Cruising speeds ``μ_i`` (m/s), ``(n,)``, not all zero.
        rest_gains: The model's yaw gains from rest, ``(n,)``, > 0.
        cruise_gains: The target yaw gains while cruising, ``(n,)``, > 0, below the rest
            gains on average (a fade, not a boost).

    Returns:
        ``v0`` (m/s), > 0.

    Raises:
        ValidationError: Shapes that differ, non-positive gains, all speeds zero, or
            targets that are not a fade.

    """
    mu = np.abs(np.asarray(speeds, dtype=float).reshape(-1))
    rest = check_shape("rest_gains", rest_gains, mu.shape)
    cruise = check_shape("cruise_gains", cruise_gains, mu.shape)
    if np.any(rest <= 0) or np.any(cruise <= 0):
        raise ValidationError("rest_gains, cruise_gains", "gains must be > 0")
    if not np.any(mu > 0):
        raise ValidationError("speeds", "at least one cruising speed must be non-zero")
    slope = float(mu @ (rest / cruise - 1.0)) / float(mu @ mu)
    if not slope > 0:
        raise ValidationError("cruise_gains", "must be below rest_gains (a fade), "
                                              f"fitted slope {slope:.4g} s/m")
    return 1.0 / slope
