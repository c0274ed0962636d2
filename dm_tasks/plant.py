"""MuJoCo plant: a :mod:`dm_tasks` environment behind the :class:`~gmpc.plants.Plant` interface.

The plant drives the environment's physics and task directly — per step the task clips
``u`` to the robot's limits and commands the wheel servos (``before_step``), the physics
advances one control period (``reference.dt / 2 ms`` substeps) and the pose is read off
the base body — so it is not bound by the episode's time limit and can run longer than
the environment's reference. It lives in :mod:`dm_tasks` (the robots-and-tasks layer),
beside the environments it adapts; the closed loop sees only the plant interface.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from dm_tasks.physics import Physics
from dm_tasks.task import TrackTrajectory
from dm_tasks.tracking import load
from gmpc.errors import ValidationError, check_finite
from gmpc.kinds import keep_outs_of as obstacles_of
from gmpc.kinds import parse
from gmpc.kinds.keepout import clearance_now
from gmpc.references import Reference, as_pose, pose_regulation
from gmpc.robots import Robot, get_robot

if TYPE_CHECKING:
    from dm_control.rl.control import Environment

__all__ = ["MujocoPlant"]


class MujocoPlant:
    """A MuJoCo robot (wheel servos, contacts, slip) with the interface of ``KinematicPlant``.

    Args:
        env_or_robot: A ``dm_control`` environment from :func:`dm_tasks.load`, or a robot
            (``"turtlebot3"``, ``"scout_mini"`` or a :class:`~gmpc.robots.Robot`) for which
            one is loaded.
        reference: With a robot: the environment's reference (its ``dt`` is the control
            period); default a 1-step standstill at the origin with ``dt = robot.dt``.
            Not allowed with an environment.
        start: Initial pose ``(x, y, θ)`` or 3x3; default the reference's start pose.
        **load_kwargs: With a robot: more :func:`dm_tasks.load` arguments (e.g.
            ``model_params``, ``obstacles``: cylinders whose contacts with the robot are
            counted in :attr:`contacts` (at the last step) and :attr:`contact_steps`).

    Attributes:
        robot: The robot (limits, geometry).
        dt: Control period (s).
        pose: Current pose, 3x3.
        applied: Input applied at the last step after clipping, ``(2,)`` (m/s, rad/s).
        saturated: Whether the last requested input reached or exceeded a limit.
        env: The environment; ``physics`` and ``task`` are its physics and task.

    """

    def __init__(
        self,
        env_or_robot: Environment | Robot | str,
        reference: Reference | None = None,
        start: Any = None,
        **load_kwargs: Any,
    ) -> None:
        if isinstance(env_or_robot, (Robot, str)):
            robot = get_robot(env_or_robot)
            if reference is None:
                reference = pose_regulation((0.0, 0.0, 0.0), dt=robot.dt, steps=1)
            load_kwargs.setdefault("start_offset", (0.0, 0.0, 0.0))
            env = load(robot, reference, **load_kwargs)
        else:
            if reference is not None or load_kwargs:
                raise ValidationError(
                    "reference", "pass reference and load arguments with a robot, not an env"
                )
            env = env_or_robot
        if not isinstance(getattr(env, "physics", None), Physics) or not isinstance(
            getattr(env, "task", None), TrackTrajectory
        ):
            raise ValidationError(
                "env_or_robot",
                "expected a robot name, a Robot or an environment from dm_tasks.load",
            )
        self.env = env
        self.physics: Physics = env.physics
        self.task: TrackTrajectory = env.task
        self.robot: Robot = self.task.robot
        self.dt: float = float(env.control_timestep())
        self._n_sub = int(round(self.dt / self.physics.timestep()))

        self.obstacles = obstacles_of(parse(list(load_kwargs.get("obstacles", ()))))
        self.reset(self.task.reference.poses[0] if start is None else start)

    def reset(self, start: Any) -> np.ndarray:
        """Place the robot at rest at ``start`` (``(x, y, θ)`` or 3x3); return the pose (3x3).

        Also resets the simulation time to 0 and the servo commands to zero.
        """
        pose = as_pose(start, "start")
        with self.physics.reset_context():
            self.physics.set_planar_pose(pose)
        self.task.reset_flags()
        self.contacts = 0
        self.contact_steps = 0
        self.applied = np.zeros(2)
        self.saturated = False
        self.pose = self.physics.pose_matrix()
        return self.pose

    def step(self, u: Any) -> np.ndarray:
        """Apply ``u = (μ, ω)`` (m/s, rad/s) for ``dt`` and return the new pose (3x3).

        Raises:
            ValidationError: ``u`` is not a finite ``(2,)`` vector.

        """
        u = check_finite("u", u)
        if u.shape != (2,):
            raise ValidationError("u", f"expected shape (2,), got {u.shape}")
        self.task.before_step(u, self.physics)
        if self.obstacles:
            self.contacts = 0
            for _ in range(self._n_sub):  # contacts at any physics substep of the period
                self.physics.move_obstacles(self.physics.data.time)
                self.physics.step(1)
                self.contacts = max(self.contacts, self.physics.obstacle_contacts())
            self.physics.move_obstacles(self.physics.data.time)
            self.contact_steps += int(self.contacts > 0)
        else:
            self.physics.step(self._n_sub)
        self.task.after_step(self.physics)
        self.applied = self.task.last_applied.copy()
        self.saturated = self.task.last_saturated
        self.pose = self.physics.pose_matrix()
        return self.pose

    @property
    def clearance(self) -> np.ndarray:
        """Geometric clearance ``‖p - c_j‖ - r_j`` (m) of the base's origin to each obstacle."""
        return clearance_now(self.pose, self.time, self.obstacles)

    @property
    def twist(self) -> np.ndarray:
        """Measured body twist ``(v_x, v_y, ω)`` (m/s, m/s, rad/s), ``(3,)``."""
        return self.physics.body_twist()

    @property
    def wheel_speeds(self) -> np.ndarray:
        """Measured wheel speeds (rad/s) in :attr:`Robot.wheel_names` order."""
        return self.physics.wheel_speeds()

    @property
    def wheel_angles(self) -> np.ndarray:
        """Measured wheel angles (rad, encoders) in :attr:`Robot.wheel_names` order."""
        return self.physics.wheel_angles()

    @property
    def time(self) -> float:
        """Simulation time since the last reset (s)."""
        return float(self.physics.time())
