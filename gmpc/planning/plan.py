"""Start → goal through keep-outs → a :class:`~gmpc.references.Reference` any formulation tracks.

:func:`plan` runs the OMPL planner (:func:`~gmpc.planning.sampling.plan_path`), the time
parameterization (:func:`~gmpc.planning.timing.time_parameterize`) and checks the result
before returning it: every reference pose clears the keep-outs (margins and robot radius
included) and every input is within the robot's bounds (and the rate limits, when given).
A plan that fails a check is an error, never returned. :func:`write_plan` writes the
reference as ``t, x, y, theta, mu, omega`` (one row per step), which
:func:`gmpc.reference_files.read_reference` (``gmpc run --reference file:PATH``) reads back
into the same reference.

Example:
    >>> from gmpc.robots import TURTLEBOT3
    >>> f = Field.from_tables([{"kind": "obstacle", "centre": [0.6, 0.0], "radius": 0.15}],
    ...                       bounds=(-0.3, 1.5, -0.8, 0.8), robot_radius=0.1)
    >>> p = plan(f, (0.0, 0.0, 0.0), (1.2, 0.0, 0.0), TURTLEBOT3, iterations=300)  # doctest: +SKIP
    >>> bool(p.min_clearance >= 0)  # doctest: +SKIP
    True

"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gmpc.errors import ValidationError
from gmpc.planning.field import Field
from gmpc.planning.sampling import PlannedPath, plan_path
from gmpc.planning.timing import HEADROOM, default_turning_radius, time_parameterize
from gmpc.reference_files import write_reference
from gmpc.references import Reference
from gmpc.robots import SATURATION_TOL, Robot

__all__ = ["Plan", "plan", "write_plan", "PlanningError", "END_TOL"]

#: Largest distance (m) of the timed path's last pose from the goal: the group integrator
#: drops the lateral part of a step that straddles a change of curvature, and corrects it
#: at the next step; the last step has none after it (measured: about 1e-5 m).
END_TOL = 1e-4


class PlanningError(ValidationError):
    """A plan failed its own check (a pose in a keep-out, an input out of bounds)."""


@dataclass(frozen=True)
class Plan:
    """A planned, time-parameterized path.

    Attributes:
        reference: Poses and inputs every ``dt`` (s), at rest at both ends.
        path: The planner's path (dense samples, length, planning time, ...).
        field: The field it was planned in.
        robot: The robot whose limits it keeps.
        max_rate: The rate limits kept (m/s², rad/s²), or ``None``.
    """

    reference: Reference
    path: PlannedPath
    field: Field
    robot: Robot
    max_rate: tuple[float, float] | None = None

    @property
    def clearance(self) -> np.ndarray:
        """Free distance (m) of every reference pose ``(K + 1,)`` (:meth:`Field.clearance`)."""
        return self.field.clearance(self.reference.xytheta[:, :2])

    @property
    def min_clearance(self) -> float:
        """The smallest :attr:`clearance` (m); >= 0 for every plan returned."""
        return float(np.min(self.clearance))

    def summary(self) -> dict[str, Any]:
        """Plain numbers: planning time (s), path length (m), duration (s), ..."""
        r = self.reference
        return {"planning_time": self.path.planning_time, "path_length": self.path.length,
                "raw_length": self.path.raw_length, "duration": r.duration, "steps": r.steps,
                "iterations": self.path.iterations, "planner": self.path.planner,
                "seed": self.path.seed, "turning_radius": self.path.turning_radius,
                "min_clearance": self.min_clearance,
                "max_abs_mu": float(np.max(np.abs(r.u_d[:, 0]))),
                "max_abs_omega": float(np.max(np.abs(r.u_d[:, 1])))}


def _check(p: Plan, goal: np.ndarray) -> None:
    r, robot = p.reference, p.robot
    c = p.clearance
    if np.min(c) < -1e-9:
        k = int(np.argmin(c))
        raise PlanningError("plan", f"pose {k} of the timed path is {-c[k]:.3g} m inside a "
                                    "keep-out (robot radius included); report this")
    tol = SATURATION_TOL * max(1.0, float(np.max(np.abs(robot.u_max))))
    if np.any(r.u_d < robot.u_min - tol) or np.any(r.u_d > robot.u_max + tol):
        raise PlanningError("plan", "an input of the timed path is outside the robot's "
                                    "bounds; report this")
    if p.max_rate is not None:
        jump = np.abs(np.diff(np.vstack([np.zeros((1, 2)), r.u_d, np.zeros((1, 2))]), axis=0))
        if np.any(jump > np.asarray(p.max_rate) * r.dt * (1 + 1e-6)):
            raise PlanningError("plan", "the timed path exceeds the rate limits; report this")
    end = r.xytheta[-1]
    if np.hypot(*(end[:2] - goal[:2])) > END_TOL:
        raise PlanningError("plan", f"the timed path ends {np.hypot(*(end[:2] - goal[:2])):.3g}"
                                    " m from the goal; report this")


def plan(field: Field, start: Sequence[float], goal: Sequence[float], robot: Robot,
         seed: int = 0, time_limit: float = 5.0, iterations: int = 2000,
         planner: str = "rrtstar", turning_radius: float | None = None,
         dt: float | None = None, max_rate: Sequence[float] | None = None,
         headroom: float = HEADROOM, path: PlannedPath | None = None) -> Plan:
    """Plan from ``start`` to ``goal`` and time the path within ``robot``'s limits.

    Args:
        field: Keep-outs, bounds and robot radius.
        start: ``(x, y, θ)`` (m, m, rad).
        goal: ``(x, y, θ)``.
        robot: Bounds (and control period) the reference keeps.
        seed: OMPL seed; the same seed and budget give the same plan.
        time_limit: Planner cap (s).
        iterations: Planner iteration budget.
        planner: ``rrtstar``, ``informed_rrtstar`` or ``bitstar``.
        turning_radius: Reeds–Shepp ρ (m); default
            :func:`~gmpc.planning.timing.default_turning_radius`.
        dt: Sample period (s); default the robot's.
        max_rate: Rate limits ``(a_μ, a_ω)`` (m/s², rad/s²) or ``None``.
        headroom: Fraction of each bound used.
        path: The planner's path for these arguments, made before (a cache): the planner
            is skipped, the path timed and checked as a new one.

    Raises:
        MissingExtraError: The ``planning`` extra (OMPL) is not installed.
        ValidationError: A bad argument, a start or goal outside the bounds or in a
            keep-out (field ``start`` / ``goal``).
        NoPathError: No path within the budget.
        PlanningError: The result failed its check.
    """
    rho = default_turning_radius(robot, headroom) if turning_radius is None else turning_radius
    s0, g0 = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    for name, q in (("start", s0), ("goal", g0)):
        if q.shape != (3,) or not np.all(np.isfinite(q)):
            raise ValidationError(name, f"expected X,Y,THETA (m, m, rad), got {q.tolist()}")
    if path is None:
        path = plan_path(field, s0, g0, float(rho), seed, time_limit, iterations, planner)
    elif not np.allclose(path.xytheta[[0, -1]], [s0, g0], rtol=0, atol=1e-9):
        raise ValidationError("path", "the given path does not run from the start to the goal")
    rate = None if max_rate is None else (float(max_rate[0]), float(max_rate[1]))
    params = {"start": s0.tolist(), "goal": g0.tolist(), "seed": seed, "planner": planner,
              "turning_radius": float(rho), "robot": robot.name}
    ref = time_parameterize(path.xytheta, robot, dt, rate, headroom, params=params)
    out = Plan(ref, path, field, robot, rate)
    _check(out, g0)
    return out


def write_plan(p: Plan | Reference, path: str | Path) -> Path:
    """Write a plan's reference as ``t, x, y, theta, mu, omega`` (CSV or parquet), atomically."""
    ref = p.reference if isinstance(p, Plan) else p
    return write_reference(ref, path, columns="both")
