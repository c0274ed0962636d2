"""Drive any plant of the library in wheel speeds, with the wheel map a controller believes.

A plant (:class:`gmpc.plants.Plant`: the kinematic plant, :class:`dm_tasks.MujocoPlant`)
takes ``u = (μ, ω)`` and turns it into wheel speeds with its *own* robot — the physical
truth, ``plant.robot.wheel_map = E(r, l)``. :class:`WheelDrive` puts a motor interface
in front of it:

* :meth:`WheelDrive.step_wheels` commands the side wheel speeds ``w = (ω_L, ω_R)``
  (rad/s) directly (the plant receives the ``(μ, ω)`` its own mixing turns back into
  ``w``), which is what the learning loop needs;
* :meth:`WheelDrive.step` takes a controller's ``(μ, ω)`` and mixes it into wheel speeds
  with the ``model`` robot, ``w = E(r̂, l̂)⁺ C u`` — a robot's firmware configured with
  the nominal, the learned or the true parameters. With ``model`` = the plant's robot the
  command reaches the plant unchanged; with other wheels the robot moves with
  ``E(r, l) E(r̂, l̂)⁺ C u``, the mismatch that learning removes.

A :class:`WheelDrive` has the :class:`~gmpc.plants.Plant` interface (its ``robot`` is
``model``), so :func:`gmpc.closed_loop` runs every controller on it unchanged.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gmpc.errors import ValidationError, check_finite
from gmpc.plants import Plant
from gmpc.robots import Robot

__all__ = ["WheelDrive", "mixing", "unmixing"]


def mixing(robot: Robot) -> np.ndarray:
    """``M⁻¹``: ``(μ, ω)`` to side wheel speeds ``(ω_L, ω_R)`` (rad/s), ``(2, 2)``."""
    return np.linalg.inv(unmixing(robot))


def unmixing(robot: Robot) -> np.ndarray:
    """``M``: side wheel speeds ``(ω_L, ω_R)`` to ``(μ, ω)``; rows 1 and 3 of ``E``, ``(2, 2)``."""
    return robot.wheel_map[[0, 2]]


class WheelDrive:
    """A plant commanded in wheel speeds; ``(μ, ω)`` commands mixed with a model's wheels.

    Args:
        plant: Any :class:`~gmpc.plants.Plant`; its robot holds the true wheels.
        model: The robot whose wheel map mixes :meth:`step`'s ``(μ, ω)`` (its limits are
            the ones a controller sees); default the plant's own robot.

    Attributes:
        plant: The wrapped plant.
        robot: ``model``.
        dt: The plant's control period (s).
        applied_wheels: Side wheel speeds (rad/s) the plant applied at the last step, after
            its saturation, ``(2,)``.
        applied: The same as ``(μ, ω)`` through the model's wheels, ``(2,)``.
        saturated: Whether the plant saturated the last command.

    Raises:
        ValidationError: A plant or model without wheels.

    """

    def __init__(self, plant: Plant, model: Robot | None = None) -> None:
        if not isinstance(plant, Plant):
            raise ValidationError("plant", f"expected a plant (reset, step, pose, applied), "
                                           f"got {type(plant).__name__}")
        self.plant = plant
        self.robot = plant.robot if model is None else model
        if plant.robot.drive == "unicycle" or self.robot.drive == "unicycle":
            raise ValidationError("robot", "a wheel drive needs robots with wheels, got "
                                           f"{plant.robot.name!r} / {self.robot.name!r}")
        self.dt = plant.dt
        self._plant_mix, self._plant_unmix = mixing(plant.robot), unmixing(plant.robot)
        self._model_mix, self._model_unmix = mixing(self.robot), unmixing(self.robot)
        self.applied_wheels = np.zeros(2)
        self.applied = np.zeros(2)
        self.saturated = False

    @property
    def pose(self) -> np.ndarray:
        """The plant's pose, 3x3."""
        return self.plant.pose

    @pose.setter
    def pose(self, value: np.ndarray) -> None:
        self.plant.pose = value

    @property
    def has_encoders(self) -> bool:
        """Whether the plant measures its wheel angles (the MuJoCo plant does)."""
        return hasattr(self.plant, "wheel_angles")

    def encoders(self) -> np.ndarray:
        """Measured side wheel angles (rad), ``(2,)`` (a skid steer's sides averaged).

        Raises:
            ValidationError: The plant does not measure its wheel angles.

        """
        if not self.has_encoders:
            raise ValidationError("wheel_input", f"{type(self.plant).__name__} has no wheel "
                                                 "encoders (wheel_angles); use 'applied'")
        a = check_finite("wheel angles", self.plant.wheel_angles)  # type: ignore[attr-defined]
        return a if a.shape == (2,) else np.array([a[0::2].mean(), a[1::2].mean()])

    def reset(self, start: Any) -> np.ndarray:
        """Reset the plant to ``start`` (``(x, y, θ)`` or 3x3); return the pose."""
        self.applied_wheels = np.zeros(2)
        self.applied = np.zeros(2)
        self.saturated = False
        return self.plant.reset(start)

    def step_wheels(self, w: Any) -> np.ndarray:
        """Command side wheel speeds ``w = (ω_L, ω_R)`` (rad/s) for ``dt``; the new pose."""
        w = check_finite("w", w)
        if w.shape != (2,):
            raise ValidationError("w", f"expected side wheel speeds of shape (2,), got {w.shape}")
        pose = self.plant.step(self._plant_unmix @ w)
        self.applied_wheels = self._plant_mix @ self.plant.applied
        self.applied = self._model_unmix @ self.applied_wheels
        self.saturated = bool(self.plant.saturated)
        return pose

    def step(self, u: Any) -> np.ndarray:
        """Apply a controller's ``u = (μ, ω)`` mixed with the model's wheels; the new pose."""
        u = check_finite("u", u)
        if u.shape != (2,):
            raise ValidationError("u", f"expected shape (2,), got {u.shape}")
        return self.step_wheels(self._model_mix @ u)
