"""The trajectory-tracking task: follow a :class:`~gmpc.references.Reference` with ``(μ, ω)``.

Action ``u = (μ, ω)`` (m/s, rad/s), bounded by the robot's limits (paper Table I). Out of
bounds actions are clipped (``task.last_saturated`` and the ``saturated`` observation say
so) and mixed by :meth:`Physics.wheel_command` (:meth:`Robot.wheel_speeds`, plus the
official Scout mini's yaw fade) into the wheels' velocity servos.

Observations (an ``OrderedDict``), at control step ``k = round(t / dt)``:

==========================  =========  =================================================
key                         shape      content
==========================  =========  =================================================
``pose``                    (3,)       robot ``(x, y, θ)`` (m, m, rad)
``twist``                   (3,)       body twist ``(v_x, v_y, ω)`` (m/s, m/s, rad/s)
``wheel_speeds``            (n,)       wheel speeds (rad/s)
``reference_pose``          (3,)       ``X_d[k]`` as ``(x, y, θ)``
``reference_input``         (2,)       ``u_d[k]`` (last input repeated past the end)
``reference_lookahead``     (N, 3)     ``X_d[k+1 .. k+N]`` (last pose repeated past the end)
``tracking_error``          (2,)       ``(e_p, e_R)`` (m, rad) between pose and ``X_d[k]``
``saturated``               (1,)       1.0 if the last action reached a limit, else 0.0
==========================  =========  =================================================

Reward in [0, 1]: ``tolerance(e_p, margin=position_margin) * tolerance(e_R,
margin=heading_margin)`` (dm_control's Gaussian tolerance, 0.1 at the margin, 1 at zero
error). The episode ends (discount 1) after ``reference.steps`` steps.
"""

from __future__ import annotations

import collections
from typing import Any

import numpy as np
from dm_control.suite import base
from dm_control.utils import rewards
from dm_env import specs

from dm_tasks.physics import Physics
from gmpc.errors import ValidationError, check_finite, check_positive, check_shape
from gmpc.lie import se2
from gmpc.references import Reference
from gmpc.robots import Robot, get_robot

__all__ = ["TrackTrajectory", "START_OFFSET_RANGE"]

#: Half-widths ``(x, y, θ)`` (m, m, rad) of the uniform start offset sampled when none is given.
START_OFFSET_RANGE = (0.1, 0.1, 0.2)


class TrackTrajectory(base.Task):
    """Track a reference trajectory with a wheeled robot.

    Args:
        reference: The reference; its ``dt`` is the control period and its length the
            episode length.
        robot: The robot (or its name); must be the one the physics was built from.
        random: A ``numpy.random.RandomState``, a seed, or ``None`` (dm_control convention).
        start_offset: Start pose offset ``(x, y, θ)`` (m, m, rad), in the frame of the
            reference start: ``X_0 = X_d[0] · from_xytheta(offset)``. ``None`` samples it
            from ``random`` each episode, uniform in ±:data:`START_OFFSET_RANGE`.
        n_lookahead: Number ``N >= 1`` of future reference poses observed.
        position_margin: Position error (m) at which the position reward drops to 0.1.
        heading_margin: Heading error (rad) at which the heading reward drops to 0.1.

    Attributes:
        last_applied: The action applied at the last step after clipping, ``(2,)``.
        last_saturated: Whether the last action reached or exceeded a limit.
        start_pose: The start pose of the current episode, 3x3.

    """

    def __init__(
        self,
        reference: Reference,
        robot: Robot | str,
        random: Any = None,
        start_offset: Any = None,
        n_lookahead: int = 10,
        position_margin: float = 0.1,
        heading_margin: float = 0.5,
    ) -> None:
        if not isinstance(reference, Reference):
            raise ValidationError("reference", f"expected a Reference, got {type(reference)}")
        self.reference = reference
        self.robot = get_robot(robot)
        self.start_offset = (
            None if start_offset is None else check_shape("start_offset", start_offset, (3,))
        )
        self.n_lookahead = check_positive("n_lookahead", n_lookahead, integer=True)
        self.position_margin = check_positive("position_margin", position_margin)
        self.heading_margin = check_positive("heading_margin", heading_margin)
        self.last_applied = np.zeros(2)
        self.last_saturated = False
        self.start_pose = reference.poses[0].copy()
        super().__init__(random=random)

    # ------------------------------------------------------------------ helpers
    def step_index(self, physics: Physics) -> int:
        """Control step ``k = round(t / dt)`` of the physics time."""
        return int(round(physics.time() / self.reference.dt))

    def reset_flags(self) -> None:
        """Forget the last action (zero, not saturated)."""
        self.last_applied = np.zeros(2)
        self.last_saturated = False

    # ------------------------------------------------------------------ dm_control API
    def action_spec(self, physics: Physics) -> specs.BoundedArray:
        """``(μ, ω)`` bounded by the robot's ``u_min`` / ``u_max``."""
        return specs.BoundedArray(
            (2,), np.float64, self.robot.u_min, self.robot.u_max, name="mu_omega"
        )

    def initialize_episode(self, physics: Physics) -> None:
        """Place the robot at rest at ``X_d[0]`` composed with the start offset.

        Raises:
            ValidationError: The physics has another number of wheel actuators than the
                task's robot has wheels.

        """
        n_driven = len(physics.wheel_speeds())
        if n_driven != self.robot.n_wheels or physics.model.nu % n_driven:
            raise ValidationError(
                "robot",
                f"{self.robot.name!r} has {self.robot.n_wheels} wheels but the physics "
                f"has {physics.model.nu} actuators on {n_driven} wheels",
            )
        if self.start_offset is None:
            lim = np.asarray(START_OFFSET_RANGE)
            offset = self.random.uniform(-lim, lim)
        else:
            offset = self.start_offset
        self.start_pose = self.reference.poses[0] @ se2.from_xytheta(offset)
        physics.set_planar_pose(self.start_pose)
        self.reset_flags()
        super().initialize_episode(physics)

    def before_step(self, action: Any, physics: Physics) -> None:
        """Clip ``action = (μ, ω)`` to the limits and command the wheel speeds.

        Raises:
            ValidationError: NaN/inf or a shape other than ``(2,)``.

        """
        action = getattr(action, "continuous_actions", action)
        u = check_finite("action", action)
        if u.shape != (2,):
            raise ValidationError("action", f"expected (mu, omega) of shape (2,), got {u.shape}")
        clipped, saturated = self.robot.clip(u)
        self.last_saturated = bool(saturated)
        self.last_applied = clipped
        w = physics.wheel_command(clipped, self.reference.dt)
        physics.set_control(np.tile(w, physics.model.nu // len(w)))  # one per actuator group
        physics.move_obstacles(physics.data.time)  # moving obstacles, once per control step

    def tracking_error(self, physics: Physics) -> np.ndarray:
        """``(e_p, e_R)`` (m, rad) between the robot and ``X_d[k]``, shape ``(2,)``."""
        q = physics.planar_pose()
        k = min(self.step_index(physics), self.reference.steps)
        qd = self.reference.xytheta[k]
        d = q[2] - qd[2]
        e_p = np.hypot(q[0] - qd[0], q[1] - qd[1])
        return np.array([e_p, abs(np.arctan2(np.sin(d), np.cos(d)))])

    def get_observation(self, physics: Physics) -> collections.OrderedDict[str, np.ndarray]:
        """Return the observations listed in the module docstring."""
        ref = self.reference
        k = self.step_index(physics)
        K = ref.steps
        look = np.minimum(np.arange(k + 1, k + 1 + self.n_lookahead), K)
        obs: collections.OrderedDict[str, np.ndarray] = collections.OrderedDict()
        obs["pose"] = physics.planar_pose()
        obs["twist"] = physics.body_twist()
        obs["wheel_speeds"] = physics.wheel_speeds()
        obs["reference_pose"] = ref.xytheta[min(k, K)].copy()
        obs["reference_input"] = ref.u_d[min(k, K - 1)].copy()
        obs["reference_lookahead"] = ref.xytheta[look].copy()
        obs["tracking_error"] = self.tracking_error(physics)
        obs["saturated"] = np.array([float(self.last_saturated)])
        if physics._obstacle_geoms.size:  # a model with obstacles
            obs["obstacle_contacts"] = np.array([float(physics.obstacle_contacts())])
        return obs

    def get_reward(self, physics: Physics) -> float:
        """Product of the position and heading tolerances, in [0, 1]."""
        e_p, e_R = self.tracking_error(physics)
        r_p = rewards.tolerance(e_p, margin=self.position_margin)
        r_R = rewards.tolerance(e_R, margin=self.heading_margin)
        return float(r_p * r_R)

    def get_termination(self, physics: Physics) -> float | None:
        """Discount 1.0 once the reference is used up (``k >= K``), else ``None``."""
        return 1.0 if self.step_index(physics) >= self.reference.steps else None
