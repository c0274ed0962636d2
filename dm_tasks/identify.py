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
"""

from __future__ import annotations

import math

import numpy as np

from dm_tasks.plant import MujocoPlant
from gmpc.errors import GMPCError, ValidationError, check_positive, check_shape
from gmpc.lie import se2
from gmpc.references import pose_regulation
from gmpc.robots import Robot, get_robot

__all__ = ["step_response", "step_gain", "mean_delay", "input_lag"]


def step_response(robot: Robot | str, command: tuple[float, float],
                  steps: int = 100, *, before: tuple[float, float] = (0.0, 0.0),
                  lead_steps: int = 0) -> np.ndarray:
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

    Returns:
        ``(steps, 2)``: the mean forward speed and yaw rate over each step after it.

    """
    rob = get_robot(robot)
    steps = check_positive("steps", steps, integer=True)
    if isinstance(lead_steps, bool) or not isinstance(lead_steps, int) or lead_steps < 0:
        raise ValidationError("lead_steps", f"must be an integer >= 0, got {lead_steps!r}")
    ref = pose_regulation((0.0, 0.0, 0.0), dt=rob.dt, steps=steps + lead_steps + 1)
    plant = MujocoPlant(rob, ref)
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
