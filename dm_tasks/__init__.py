"""dm_tasks — Turtlebot 3 and Scout mini as MuJoCo models in dm_control tracking tasks.

A domain in the shape of dm_control's suite::

    robot (gmpc.robots) -> models.model_xml -> Physics (planar accessors)
    reference (gmpc.references) -> TrackTrajectory (action (μ, ω), observations, reward)
    load(robot, reference) -> dm_control.rl.control.Environment (50 Hz, 10 substeps of 2 ms)

Example::

    import dm_tasks
    env = dm_tasks.load("turtlebot3", "circle", random=0)
    ts = env.reset()
    ts = env.step([0.15, 0.2])

:data:`ALL_TASKS` lists every ``(robot, reference)`` pair; :mod:`dm_tasks.render` draws
runs from a top view (MuJoCo offscreen rendering); :class:`gmpc.plants.mujoco.MujocoPlant`
adapts an environment to the closed loop.

Rendering backend: on a machine without a display (no ``DISPLAY``) and without
``MUJOCO_GL`` set, importing this package sets ``MUJOCO_GL=egl`` before dm_control is
imported (headless EGL; Debian packages ``libegl1`` and ``libgl1-mesa-dri``). Set
``MUJOCO_GL`` yourself (``egl``, ``osmesa``, ``glfw``) to choose another.
"""

import os as _os

if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
    _os.environ["MUJOCO_GL"] = "egl"

from dm_tasks.models import TIMESTEP as TIMESTEP  # noqa: E402
from dm_tasks.physics import Physics as Physics  # noqa: E402
from dm_tasks.task import TrackTrajectory as TrackTrajectory  # noqa: E402
from dm_tasks.tracking import ALL_TASKS as ALL_TASKS  # noqa: E402
from dm_tasks.tracking import load as load  # noqa: E402
from dm_tasks.tracking import make_reference as make_reference  # noqa: E402

__all__ = ["ALL_TASKS", "load", "make_reference", "Physics", "TrackTrajectory", "TIMESTEP"]
