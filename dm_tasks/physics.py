"""dm_control ``Physics`` of a wheeled robot on a plane, with planar accessors.

The robot's planar state is read off its base body (frame at the wheel-axle midpoint,
see :mod:`dm_tasks.models`): pose ``(x, y, θ)`` with ``θ`` the yaw of the base in
(-π, π], body twist ``(v_x, v_y, ω)`` (m/s, m/s, rad/s) in the yaw-rotated body frame,
and wheel speeds (rad/s) in :attr:`Robot.wheel_names` order.
"""

from __future__ import annotations

import copy
from typing import Any

import mujoco as mj
import numpy as np
from dm_control import mujoco

from dm_tasks.models import ModelParams, model_xml, obstacle_assets, obstacle_xml
from dm_tasks.official import (
    OfficialParams,
    is_official,
    official_command,
    official_model_xml,
    official_params_for,
)
from gmpc.errors import ValidationError
from gmpc.kinds import keep_outs_of as obstacles_of
from gmpc.kinds import parse
from gmpc.lag import FirstOrderLag, decay
from gmpc.lie import se2
from gmpc.references import as_pose
from gmpc.robots import Robot

__all__ = ["Physics"]

#: Settling time (s) used to find the robot's rest height and tilt on the floor.
_SETTLE_TIME = 1.0


def _quat_yaw(theta: float) -> np.ndarray:
    return np.array([np.cos(0.5 * theta), 0.0, 0.0, np.sin(0.5 * theta)])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty(4)
    mj.mju_mulQuat(out, a, b)
    return out


class Physics(mujoco.Physics):
    """Physics of one wheeled robot; build with :meth:`from_robot`.

    Attributes:
        robot: The :class:`~gmpc.robots.Robot` the model was generated from.

    """

    robot: Robot
    official: OfficialParams | None = None

    @classmethod
    def from_robot(cls, robot: Robot, params: ModelParams | OfficialParams | None = None,
                   obstacles: Any = ()) -> Physics:
        """Compile the MJCF for ``robot``.

        :func:`dm_tasks.official.official_model_xml` for the paper's simulated robots
        (``official_*``), :func:`dm_tasks.models.model_xml` otherwise; ``obstacles``
        (circles, static or moving) become cylinder geoms ``obstacle_j`` in either.

        Raises:
            ValidationError: ``params`` of the wrong kind for this robot.

        """
        if is_official(robot):
            if params is not None and not isinstance(params, OfficialParams):
                raise ValidationError("model_params", f"{robot.name!r} takes OfficialParams")
            official = official_params_for(robot) if params is None else params
            xml = official_model_xml(robot, official)
            if obstacles:
                xml = xml.replace("</worldbody>", obstacle_xml(obstacles) + "</worldbody>", 1)
                xml = xml.replace("<worldbody>", obstacle_assets(obstacles) + "<worldbody>", 1)
        else:
            if params is not None and not isinstance(params, ModelParams):
                raise ValidationError("model_params", f"{robot.name!r} takes ModelParams")
            xml = model_xml(robot, params, obstacles)
            official = None
        physics = cls.from_xml_string(xml)
        physics.robot = robot
        physics.official = official
        physics._set_moving(obstacles)
        return physics

    def _set_moving(self, obstacles: Any) -> None:
        """Remember the moving obstacles' mocap slots, centres and velocities."""
        m = self.model.ptr
        moving: list[tuple[int, np.ndarray, np.ndarray]] = []
        for j, ob in enumerate(obstacles_of(parse(list(obstacles)))):
            if ob.moving:
                body = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, f"obstacle_body_{j}")
                moving.append((int(m.body_mocapid[body]), np.asarray(ob.origin),
                               np.asarray(ob.velocity)))
        self._moving = moving

    def move_obstacles(self, t: float) -> None:
        """Put the moving obstacles at their centres ``c + v t`` (``t`` in s; mocap bodies).

        The geoms' world positions follow at the next kinematics pass (the next physics
        step, or :meth:`forward`).
        """
        for mid, c, v in self._moving:
            self.data.mocap_pos[mid, :2] = c + v * t

    def _reload_from_data(self, data: Any) -> None:
        super()._reload_from_data(data)
        m = self.model.ptr
        root = mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, "root")
        self._base = mj.mj_name2id(m, mj.mjtObj.mjOBJ_BODY, "base")
        self._qadr = int(m.jnt_qposadr[root])
        self._vadr = int(m.jnt_dofadr[root])
        # A wheel may have several actuators (a PI loop); its joint is listed once.
        joints = list(dict.fromkeys(int(j) for j in m.actuator_trnid[:, 0]))
        self._wheel_qadr = np.array([m.jnt_qposadr[j] for j in joints], dtype=int)
        self._wheel_vadr = np.array([m.jnt_dofadr[j] for j in joints], dtype=int)
        self._rest: tuple[float, np.ndarray, np.ndarray] | None = None
        self._command_lag: FirstOrderLag | None = None
        self._moving = getattr(self, "_moving", [])
        self._obstacle_geoms = np.array(
            [g for g in range(m.ngeom)
             if (mj.mj_id2name(m, mj.mjtObj.mjOBJ_GEOM, g) or "").startswith("obstacle_")],
            dtype=int)

    # ------------------------------------------------------------------ accessors
    def obstacle_contacts(self) -> int:
        """Active contacts between the robot and the obstacle cylinders (0 = no collision)."""
        d = self.data
        n = int(d.ncon)
        if n == 0 or not self._obstacle_geoms.size:
            return 0
        g1, g2 = d.contact.geom1[:n], d.contact.geom2[:n]
        return int(np.sum(np.isin(g1, self._obstacle_geoms) | np.isin(g2, self._obstacle_geoms)))

    def planar_pose(self) -> np.ndarray:
        """Return the base pose ``(x, y, θ)`` (m, m, rad), θ in (-π, π], shape ``(3,)``."""
        pos = self.data.xpos[self._base]
        R = self.data.xmat[self._base]  # row-major 3x3
        return np.array([pos[0], pos[1], np.arctan2(R[3], R[0])])

    def pose_matrix(self) -> np.ndarray:
        """Return the base pose as an SE(2) matrix, shape ``(3, 3)``."""
        return se2.from_xytheta(self.planar_pose())

    def body_twist(self) -> np.ndarray:
        """Planar body twist ``(v_x, v_y, ω)`` (m/s, m/s, rad/s), shape ``(3,)``.

        Velocity of the base origin (axle midpoint) in the yaw-rotated body frame and the
        yaw rate about the world z axis.
        """
        qvel = self.data.qvel[self._vadr : self._vadr + 6]
        R = self.data.xmat[self._base].reshape(3, 3)
        yaw = np.arctan2(R[1, 0], R[0, 0])
        c, s = np.cos(yaw), np.sin(yaw)
        vx, vy = qvel[0], qvel[1]
        omega = R[2] @ qvel[3:6]  # free-joint angular velocity is in the body frame
        return np.array([c * vx + s * vy, -s * vx + c * vy, omega])

    def wheel_speeds(self) -> np.ndarray:
        """Wheel angular speeds (rad/s, positive = forward), shape ``(n_wheels,)``."""
        return self.data.qvel[self._wheel_vadr].copy()

    def wheel_angles(self) -> np.ndarray:
        """Wheel rotation angles (rad, positive = forward), shape ``(n_wheels,)``.

        What wheel encoders measure: their change over a control period divided by the
        period is the mean wheel speed of that period (:mod:`gmpc.learning`).
        """
        return self.data.qpos[self._wheel_qadr].copy()

    def wheel_command(self, u: Any, dt: float) -> np.ndarray:
        """Wheel speeds (rad/s) that the servos get for the input ``u = (μ, ω)``, ``(n,)``.

        Call once per control step. :meth:`Robot.wheel_speeds` of ``u``; for an official
        model first its command stage: the first-order lag
        (:attr:`OfficialParams.command_lag`, state reset by :meth:`set_planar_pose`), then
        :func:`dm_tasks.official.official_command` (command gain, yaw fade).

        Args:
            u: The input after clipping, ``(2,)`` (m/s, rad/s).
            dt: Control period (s), for the lag.

        """
        p = self.official
        if p is not None:
            if p.command_lag > 0:
                if self._command_lag is None or self._command_lag.a != decay(p.command_lag, dt):
                    self._command_lag = FirstOrderLag(p.command_lag, dt)
                u = self._command_lag.advance(u)
            u = official_command(p, u)
        return self.robot.wheel_speeds(u)

    def wheel_commands(self) -> np.ndarray:
        """Commanded wheel speeds (rad/s) of the velocity servos, shape ``(n_wheels,)``."""
        return self.data.ctrl[: len(self._wheel_vadr)].copy()

    # ------------------------------------------------------------------ placing
    def rest_state(self) -> tuple[float, np.ndarray, np.ndarray]:
        """Height (m), tilt and joint positions of the robot resting on the floor.

        Found once per model by letting the robot settle for 1 s from the nominal height
        ``r`` with the servos holding zero speed, in a scratch ``MjData`` (the simulation
        state is untouched).

        Returns:
            ``(z, quat, qpos)``: base height, base ``(w, x, y, z)`` quaternion with its yaw
            removed ``(4,)``, and the settled ``qpos`` ``(nq,)`` (suspension deflections).

        """
        if self._rest is None:
            m = self.model.ptr
            d = mj.MjData(m)
            mj.mj_resetData(m, d)
            mj.mj_step(m, d, int(round(_SETTLE_TIME / m.opt.timestep)))
            a = self._qadr
            R = d.xmat[self._base].reshape(3, 3)
            tilt = _quat_mul(_quat_yaw(-np.arctan2(R[1, 0], R[0, 0])), d.qpos[a + 3 : a + 7])
            qpos = d.qpos.copy()
            qpos[self._wheel_qadr] = 0.0
            self._rest = (float(d.qpos[a + 2]), tilt / np.linalg.norm(tilt), qpos)
        return self._rest

    def set_planar_pose(self, pose: Any) -> None:
        """Place the robot at ``pose`` at rest: zero velocities, wheel angles and commands.

        The base gets the rest height and tilt of :meth:`rest_state` and the yaw of
        ``pose``, so :meth:`planar_pose` returns ``pose`` exactly (to rounding).

        Args:
            pose: ``(x, y, θ)`` (m, m, rad) or a 3x3 SE(2) matrix.

        """
        x, y, theta = se2.to_xytheta(as_pose(pose, "pose"))
        z, tilt, qpos = self.rest_state()
        a = self._qadr
        self.data.qpos[:] = qpos
        self.data.qpos[a : a + 3] = (x, y, z)
        self.data.qpos[a + 3 : a + 7] = _quat_mul(_quat_yaw(theta), tilt)
        self.data.qvel[:] = 0.0
        self.data.qacc_warmstart[:] = 0.0
        self.data.ctrl[:] = 0.0
        self._command_lag = None  # the command stage starts at rest too
        if self.model.na:
            self.data.act[:] = 0.0
        self.forward()

    def copy(self, share_model: bool = False) -> Physics:
        """Copy this physics (see ``mujoco.Physics.copy``), keeping :attr:`robot`.

        The official models' command stage is copied too (its lag state included).
        """
        new = super().copy(share_model=share_model)
        new.robot = self.robot
        new.official = self.official
        new._rest = self._rest
        new._command_lag = copy.deepcopy(self._command_lag)
        new._moving = self._moving
        return new
