"""Top-view pictures of runs: MuJoCo offscreen render with the path and reference drawn in.

:func:`top_view` renders the scene from straight above, framed on the run, and adds the
robot's path (blue) and the reference (green) as flat capsules on the floor,
with the start (green disc) and the final reference pose (red disc); :func:`save_png`
writes the image. The robot is drawn where the physics has it (e.g. at the end of a run
of :class:`dm_tasks.plant.MujocoPlant`), or at ``robot_pose``.

Offscreen rendering needs an OpenGL backend, chosen by ``MUJOCO_GL`` before dm_control is
imported (``import dm_tasks`` sets ``egl`` on a machine without a display): ``egl`` needs
the Debian packages ``libegl1`` and ``libgl1-mesa-dri`` (software rendering with Mesa's
llvmpipe when there is no GPU), ``osmesa`` needs ``libosmesa6``. Without one,
:func:`top_view` raises :class:`RenderError`; :func:`gl_available` tells beforehand.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path
from typing import Any

import mujoco as mj
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco.engine import MovableCamera

from dm_tasks import GL_IMPORT_ERROR
from dm_tasks.physics import Physics
from gmpc.errors import GMPCError, ValidationError
from gmpc.lie import se2
from gmpc.references import Reference

__all__ = ["RenderError", "gl_available", "top_view", "save_png", "GL_PACKAGES"]

#: Debian packages that provide headless offscreen rendering per ``MUJOCO_GL`` backend.
GL_PACKAGES = {"egl": "libegl1 libgl1-mesa-dri", "osmesa": "libosmesa6"}

_PATH_RGBA = np.array([0.10, 0.35, 0.85, 1.0], dtype=np.float32)
_REF_RGBA = np.array([0.15, 0.60, 0.25, 1.0], dtype=np.float32)
_START_RGBA = np.array([0.10, 0.70, 0.20, 1.0], dtype=np.float32)
_GOAL_RGBA = np.array([0.85, 0.15, 0.15, 1.0], dtype=np.float32)
_MAX_SEGMENTS = 600


class RenderError(GMPCError, RuntimeError):
    """MuJoCo offscreen rendering is not available (no working OpenGL backend)."""


def _backend_message(exc: BaseException) -> str:
    gl = os.environ.get("MUJOCO_GL")
    cause = f"MUJOCO_GL={gl!r} ({type(exc).__name__}: {exc})"
    if GL_IMPORT_ERROR:
        cause = f"{GL_IMPORT_ERROR}; fell back to {cause}"
    return (
        f"MuJoCo offscreen rendering failed with {cause}. Set MUJOCO_GL=egl and install "
        f"the Debian packages {GL_PACKAGES['egl']}, or MUJOCO_GL=osmesa with "
        f"{GL_PACKAGES['osmesa']}, before dm_control is imported."
    )


@functools.lru_cache(maxsize=1)
def gl_available() -> tuple[bool, str]:
    """Whether offscreen rendering works here: ``(ok, reason)``; cached per process."""
    try:
        physics = dm_mujoco.Physics.from_xml_string(
            '<mujoco model="gl_probe"><worldbody><geom name="probe" type="sphere" size="1"/>'
            "</worldbody></mujoco>"
        )
        physics.render(height=8, width=8)
    except Exception as exc:  # any backend failure (ImportError, RuntimeError, FatalError)
        return False, _backend_message(exc)
    return True, f"MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}"


def _xy(value: Any, field: str) -> np.ndarray:
    if isinstance(value, Reference):
        return value.xytheta[:, :2]
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 3 and arr.shape[1:] == (3, 3):
        return se2.to_xytheta(arr)[:, :2]
    if arr.ndim == 2 and arr.shape[1] in (2, 3):
        return arr[:, :2]
    raise ValidationError(
        field, f"expected (N, 3) poses, (N, 3, 3) matrices or a Reference, got shape {arr.shape}"
    )


def _free_geom(scene: mj.MjvScene) -> Any:
    # dm_control's MjvScene subclass slices ``geoms`` to the used ones; read the full buffer.
    return mj.MjvScene.geoms.__get__(scene)[scene.ngeom]


def _polyline(scene: mj.MjvScene, xy: np.ndarray, width: float, rgba: np.ndarray, z: float) -> None:
    if len(xy) < 2:
        return
    step = max(1, int(np.ceil((len(xy) - 1) / _MAX_SEGMENTS)))
    pts = xy[::step]
    if not np.array_equal(pts[-1], xy[-1]):
        pts = np.vstack([pts, xy[-1:]])
    for i in range(len(pts) - 1):
        if scene.ngeom >= scene.maxgeom:
            return
        a, b = pts[i], pts[i + 1]
        if np.allclose(a, b):
            continue
        g = _free_geom(scene)
        mj.mjv_initGeom(g, mj.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.zeros(9), rgba)
        mj.mjv_connector(
            g,
            mj.mjtGeom.mjGEOM_CAPSULE,
            width,
            np.array([a[0], a[1], z]),
            np.array([b[0], b[1], z]),
        )
        scene.ngeom += 1


def _disc(scene: mj.MjvScene, xy: np.ndarray, radius: float, rgba: np.ndarray, z: float) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    g = _free_geom(scene)
    mj.mjv_initGeom(
        g,
        mj.mjtGeom.mjGEOM_CYLINDER,
        np.array([radius, radius, 0.001]),
        np.array([xy[0], xy[1], z]),
        np.eye(3).ravel(),
        rgba,
    )
    scene.ngeom += 1


def top_view(
    env_or_physics: Any,
    poses: Any = None,
    reference: Any = None,
    *,
    robot_pose: Any = None,
    width: int = 800,
    height: int = 800,
    margin: float = 0.15,
) -> np.ndarray:
    """Render a run from straight above.

    Args:
        env_or_physics: An environment from :func:`dm_tasks.load`, its
            :class:`~dm_tasks.physics.Physics`, or a :class:`~dm_tasks.plant.MujocoPlant`.
        poses: The robot's path, ``(N, 3)`` ``(x, y, θ)`` or ``(N, 3, 3)``; optional.
        reference: The reference path (a Reference, ``(M, 3)`` or ``(M, 3, 3)``); default
            the environment task's reference when an environment or plant is given.
        robot_pose: Draw the robot at this pose (on a copy of the physics); default
            where the physics has it.
        width: Image width (pixels), at most 1280 (the model's offscreen buffer).
        height: Image height (pixels), at most 1280.
        margin: Extra border around the drawn paths, as a fraction of their extent.

    Returns:
        RGB image ``(height, width, 3)``, uint8; world +x to the right, +y up.

    Raises:
        RenderError: No working OpenGL backend (the message names ``MUJOCO_GL`` and the
            Debian packages to install).
        ValidationError: Bad image size or path shapes.

    """
    physics = getattr(env_or_physics, "physics", env_or_physics)
    if not isinstance(physics, Physics):
        raise ValidationError("env_or_physics", "expected a dm_tasks environment, Physics or plant")
    if reference is None and hasattr(env_or_physics, "task"):
        reference = env_or_physics.task.reference
    for name, n in (("width", width), ("height", height)):
        if not isinstance(n, (int, np.integer)) or not 1 <= n <= 1280:
            raise ValidationError(name, f"must be an integer in [1, 1280], got {n!r}")
    if robot_pose is not None:
        physics = physics.copy()
        physics.set_planar_pose(robot_pose)
    paths = [
        p
        for p in (
            _xy(poses, "poses") if poses is not None else None,
            _xy(reference, "reference") if reference is not None else None,
        )
        if p is not None and len(p)
    ]
    robot_xy = physics.planar_pose()[:2]
    pts = np.vstack(paths + [robot_xy[None]])
    lo, hi = pts.min(0), pts.max(0)
    size = float(max(physics.robot.size[:2]) if hasattr(physics, "robot") else 0.2)
    extent = max(float(np.max(hi - lo)), 2 * size)
    half = 0.5 * extent * (1 + 2 * margin) + size
    fovy = np.radians(float(physics.model.vis.global_.fovy))
    aspect = width / height
    distance = max(half / np.tan(0.5 * fovy) / min(1.0, aspect), 0.5)
    pixel = 2.0 * half / min(width, height)  # world size of a pixel at the floor (m)
    line = max(0.006 * extent, 1.5 * pixel)  # capsule radius (m)
    z = 0.003

    def draw(_: Any, scene: mj.MjvScene) -> None:
        if reference is not None:
            ref = _xy(reference, "reference")
            _polyline(scene, ref, line, _REF_RGBA, z)
            _disc(scene, ref[-1], 4 * line, _GOAL_RGBA, z)
        if poses is not None:
            path = _xy(poses, "poses")
            _polyline(scene, path, 1.3 * line, _PATH_RGBA, z + 0.001)
            _disc(scene, path[0], 4 * line, _START_RGBA, z + 0.002)

    ok, reason = gl_available()
    if not ok:
        raise RenderError(reason)
    camera = MovableCamera(
        physics, height=height, width=width, max_geom=4 * _MAX_SEGMENTS + 200, scene_callback=draw
    )
    try:
        camera.set_pose(np.array([*(0.5 * (lo + hi)), 0.0]), distance, 90.0, -90.0)
        image = camera.render()
    finally:
        camera._scene.free()  # as dm_control's own Physics.render does
    return np.asarray(image)


def save_png(path: str | os.PathLike[str], image: np.ndarray) -> Path:
    """Write an RGB image ``(H, W, 3)`` uint8 as PNG; returns the path."""
    import matplotlib.image

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    matplotlib.image.imsave(out, np.asarray(image, dtype=np.uint8))
    return out
