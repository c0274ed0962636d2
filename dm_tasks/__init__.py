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
runs from a top view (MuJoCo offscreen rendering); :class:`dm_tasks.plant.MujocoPlant`
adapts an environment to the closed loop.

Rendering backend: on a machine without a display (no ``DISPLAY``) and without
``MUJOCO_GL`` set, importing this package sets ``MUJOCO_GL=egl`` before dm_control is
imported (headless EGL; Debian packages ``libegl1`` and ``libgl1-mesa-dri``). Set
``MUJOCO_GL`` yourself (``egl``, ``osmesa``, ``glfw``) to choose another. If that backend
fails to load, the package warns, records why in :data:`GL_IMPORT_ERROR` and falls back to
no rendering (the physics works; :mod:`dm_tasks.render` raises a clear error).
"""

import os as _os
import warnings as _warnings

from gmpc.errors import require_extra as _require_extra

_require_extra("mujoco", "dm_tasks (the MuJoCo robots)")

if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
    _os.environ["MUJOCO_GL"] = "egl"

#: Why dm_control's OpenGL backend failed to load (rendering disabled), or None.
GL_IMPORT_ERROR: str | None = None
try:  # dm_control raises at import time if the MUJOCO_GL backend it was told to use fails
    import dm_control._render  # noqa: F401
except Exception as _exc:  # ImportError, AttributeError (PyOpenGL without libOSMesa), ...
    GL_IMPORT_ERROR = f"MUJOCO_GL={_os.environ.get('MUJOCO_GL')!r}: {type(_exc).__name__}: {_exc}"
    _warnings.warn(
        f"dm_tasks: OpenGL backend unavailable ({GL_IMPORT_ERROR}); physics works, rendering "
        "is disabled. Install libegl1 libgl1-mesa-dri (MUJOCO_GL=egl) or libosmesa6 "
        "(MUJOCO_GL=osmesa).",
        RuntimeWarning,
        stacklevel=2,
    )
    _os.environ["MUJOCO_GL"] = "disable"
    import dm_control._render  # noqa: F401

from dm_tasks.models import TIMESTEP as TIMESTEP  # noqa: E402
from dm_tasks.physics import Physics as Physics  # noqa: E402
from dm_tasks.plant import MujocoPlant as MujocoPlant  # noqa: E402
from dm_tasks.task import TrackTrajectory as TrackTrajectory  # noqa: E402
from dm_tasks.tracking import ALL_TASKS as ALL_TASKS  # noqa: E402
from dm_tasks.tracking import load as load  # noqa: E402
from dm_tasks.tracking import make_reference as make_reference  # noqa: E402

__all__ = [
    "MujocoPlant",
    "ALL_TASKS",
    "GL_IMPORT_ERROR",
    "load",
    "make_reference",
    "Physics",
    "TrackTrajectory",
    "TIMESTEP",
]
