"""Plants the closed loop drives: the interface and the exact kinematic plant.

Every plant has the interface of :class:`Plant`: ``reset(start) -> pose``,
``step(u) -> pose`` (3x3 matrices), and after each step ``applied`` (the input actually
applied after saturation, ``(2,)``) and ``saturated`` (bool). The MuJoCo robots'
plant, :class:`dm_tasks.MujocoPlant`, lives with the MuJoCo models in :mod:`dm_tasks`.
"""

from gmpc.plants._base import Plant as Plant
from gmpc.plants.kinematic import KinematicPlant as KinematicPlant

__all__ = ["Plant", "KinematicPlant"]
