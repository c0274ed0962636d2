"""Plants the closed loop drives: the exact kinematic plant, later the MuJoCo robots.

Every plant has the interface of :class:`Plant`: ``reset(start) -> pose``,
``step(u) -> pose`` (3x3 matrices), and after each step ``applied`` (the input actually
applied after saturation, ``(2,)``) and ``saturated`` (bool).
"""

from gmpc.plants._base import Plant as Plant
from gmpc.plants.kinematic import KinematicPlant as KinematicPlant
from gmpc.plants.mujoco import MujocoPlant as MujocoPlant

__all__ = ["Plant", "KinematicPlant", "MujocoPlant"]
