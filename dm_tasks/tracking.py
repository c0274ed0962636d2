"""Tracking tasks: robot × reference, loaded as ``dm_control.rl.control.Environment``.

:func:`load` builds the physics from the robot (:mod:`dm_tasks.models`), the
:class:`~dm_tasks.task.TrackTrajectory` task and the environment, with the control
period ``reference.dt`` (``reference.dt / TIMESTEP`` physics substeps, 10 at 50 Hz) and
the time limit ``reference.duration``, so an episode has ``reference.steps`` steps.

Named references use the paper's settings: ``circle`` with ``μ = 0.15`` m/s,
``ω = 0.2`` rad/s (20 s), ``butterfly`` with scale 0.2 m (Turtlebot 3) or 1.8 m (Scout
mini) over one 50 s period. :data:`ALL_TASKS` lists every ``(robot, reference)`` pair.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from dm_control.rl import control

from dm_tasks.models import ModelParams
from dm_tasks.official import OfficialParams
from dm_tasks.physics import Physics
from dm_tasks.task import TrackTrajectory
from gmpc import references
from gmpc.errors import ValidationError, unknown_name
from gmpc.references import Reference
from gmpc.robots import ROBOTS, Robot, get_robot

__all__ = ["ALL_TASKS", "REFERENCES", "load", "make_reference"]


def _circle(robot: Robot, **kwargs: Any) -> Reference:
    return references.circle(**{**references.paper_defaults("circle", robot), "dt": robot.dt,
                                **kwargs})


def _butterfly(robot: Robot, **kwargs: Any) -> Reference:
    return references.butterfly(**{**references.paper_defaults("butterfly", robot),
                                   "dt": robot.dt, **kwargs})


#: Named references: ``name -> builder(robot, **overrides) -> Reference``.
REFERENCES: Mapping[str, Callable[..., Reference]] = {
    "circle": _circle,
    "butterfly": _butterfly,
}

#: Every ``(robot, reference)`` name pair, as in dm_control's ``suite.ALL_TASKS``.
ALL_TASKS: tuple[tuple[str, str], ...] = tuple(
    (robot, ref) for robot in ROBOTS for ref in REFERENCES
)


def make_reference(robot: Robot | str, name: str, **kwargs: Any) -> Reference:
    """Build a named reference with the paper's defaults for ``robot``.

    Args:
        robot: Robot or name; picks the butterfly scale and the default ``dt``.
        name: ``"circle"`` or ``"butterfly"``.
        **kwargs: Overrides passed to :func:`gmpc.references.circle` / ``butterfly``
            (e.g. ``steps=50``).

    Raises:
        UnknownNameError: ``name`` is not a named reference.

    """
    if name not in REFERENCES:
        raise unknown_name("reference", name, REFERENCES)
    return REFERENCES[name](get_robot(robot), **kwargs)


def load(
    robot: Robot | str = "turtlebot3",
    reference: Reference | str = "circle",
    *,
    reference_kwargs: Mapping[str, Any] | None = None,
    model_params: ModelParams | OfficialParams | None = None,
    environment_kwargs: Mapping[str, Any] | None = None,
    obstacles: Any = (),
    **task_kwargs: Any,
) -> control.Environment:
    """Load a tracking task.

    Args:
        robot: A name of :data:`gmpc.robots.ROBOTS` or a :class:`~gmpc.robots.Robot`
            (its ``name`` selects the model: :mod:`dm_tasks.official` for ``official_*``,
            :mod:`dm_tasks.models` otherwise).
        reference: A :class:`~gmpc.references.Reference` or ``"circle"`` / ``"butterfly"``.
        reference_kwargs: Overrides of a named reference's parameters (e.g.
            ``{"steps": 50}``); not allowed with a Reference object.
        model_params: Physical model parameters; default per robot.
        environment_kwargs: Extra ``control.Environment`` arguments (e.g.
            ``flat_observation=True``).
        obstacles: Circular obstacles, static or moving (:class:`gmpc.kinds.Obstacle` or
            tables): cylinder geoms in the world; the observation then has
            ``obstacle_contacts``.
        **task_kwargs: :class:`~dm_tasks.task.TrackTrajectory` arguments: ``random``,
            ``start_offset``, ``n_lookahead``, ``position_margin``, ``heading_margin``.

    Returns:
        The environment; ``env.physics`` is a :class:`~dm_tasks.physics.Physics`,
        ``env.task`` the :class:`~dm_tasks.task.TrackTrajectory`.

    Raises:
        UnknownNameError: Unknown robot or reference name.
        ValidationError: ``reference_kwargs`` with a Reference object, or a reference
            ``dt`` that is not a multiple of the physics timestep.

    """
    robot = get_robot(robot)
    if isinstance(reference, str):
        reference = make_reference(robot, reference, **dict(reference_kwargs or {}))
    elif reference_kwargs:
        raise ValidationError("reference_kwargs", "only allowed with a reference name")
    if not isinstance(reference, Reference):
        raise ValidationError("reference", f"expected a Reference or a name, got {reference!r}")
    physics = Physics.from_robot(robot, model_params, obstacles)
    timestep = float(physics.timestep())  # TIMESTEP, or the official models' own
    n_sub = reference.dt / timestep
    if abs(n_sub - round(n_sub)) > 1e-8 or round(n_sub) < 1:
        raise ValidationError(
            "reference.dt",
            f"{reference.dt} s is not a positive multiple of the physics timestep {timestep} s",
        )
    task = TrackTrajectory(reference, robot, **task_kwargs)
    return control.Environment(
        physics,
        task,
        time_limit=reference.duration,
        n_sub_steps=int(round(n_sub)),
        **dict(environment_kwargs or {}),
    )
