"""Sampling-based planning on SE(2) with OMPL: Reeds–Shepp curves through a :class:`Field`.

**Curves.** The state space is OMPL's Reeds–Shepp space: shortest paths of a car of
minimum turning radius ``ρ`` that may reverse (arcs of radius ``ρ`` and straight lines,
forwards or backwards, joined at cusps). We take Reeds–Shepp rather than Dubins (forwards
only) because (a) a differential drive may reverse, so a reversing manoeuvre is drivable,
(b) its distance and interpolation are symmetric, which RRT*'s rewiring and the informed
planners' heuristics assume (OMPL warns on Dubins for that reason), and (c) a
differential drive's ability to turn on the spot makes ``ρ`` a free choice rather than a
property of the robot: we pick it so that an arc at cruise speed keeps a fraction of
``ω_max`` in reserve (:func:`gmpc.planning.timing.default_turning_radius`). Turning on
the spot itself (``ρ = 0``) is not a Reeds–Shepp path; small ``ρ`` comes close.

**Validity.** A state is valid when its position is inside the bounds and clears the
keep-outs (robot radius and margins included) by a ``buffer`` of half the motion-checking
step: OMPL checks a motion at states at most one step apart (path length, m), and a
signed distance changes by at most the distance moved, so every point of a checked
motion clears them. The test looks the position up in a grid of the keep-outs' exact
clearance (:meth:`Field.grid`, conservative by construction), since OMPL asks it
hundreds of thousands of times per plan (a Python call each).

**Reproducibility.** OMPL's random numbers come from one seed generator per process
(``ompl.util.RNG.setSeed``), set to ``seed + 1`` before each plan (OMPL takes seeds > 0);
its planners and samplers draw their own seeds from it when made, so the same seed gives
the same plan, in one process or another (measured; OMPL's message that the seed is
changed after random numbers were used is silenced: it concerns generators made before);
the planner stops after ``iterations`` iterations (deterministic) or at ``time_limit``
(s, a cap, wall-clock: a plan cut by the time limit depends on the machine's speed). Simplification
(``PathSimplifier.simplifyMax``) runs to its fixed point, with the same seeded RNG.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from gmpc.errors import ValidationError, require_extra, unknown_name
from gmpc.planning.field import Field

__all__ = ["PLANNERS", "PlannedPath", "NoPathError", "plan_path", "CHECK_STEP",
           "SAMPLE_STEP"]

#: Planners (asymptotically optimal) by name -> the OMPL class name in ``ompl.geometric``.
PLANNERS = {"rrtstar": "RRTstar", "informed_rrtstar": "InformedRRTstar",
            "bitstar": "BITstar"}
#: Motion-checking step (m of path) of the planner; states clear by half of it more.
CHECK_STEP = 0.01
#: Spacing (m of path) of the dense samples of the planned path.
SAMPLE_STEP = 0.001


class NoPathError(ValidationError):
    """The planner found no path within its budget."""


@dataclass(frozen=True)
class PlannedPath:
    """A planned path, sampled densely along its curves.

    Attributes:
        xytheta: Samples ``(n, 3)`` (m, m, rad), every :data:`SAMPLE_STEP` of path or less,
            from the start to the goal.
        length: Path length (m) after simplification.
        raw_length: Path length (m) before simplification.
        planning_time: Wall-clock time of planning and simplification (s).
        iterations: Planner iterations run.
        planner: Planner name (:data:`PLANNERS`).
        turning_radius: Reeds–Shepp turning radius ρ (m).
        seed: OMPL seed.
    """

    xytheta: np.ndarray
    length: float
    raw_length: float
    planning_time: float
    iterations: int
    planner: str
    turning_radius: float
    seed: int


def _ompl() -> tuple[Any, Any, Any]:
    require_extra("planning", "path planning")
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)
    return ob, og, ou


def plan_path(field: Field, start: Any, goal: Any, turning_radius: float, seed: int = 0,
              time_limit: float = 5.0, iterations: int = 2000,
              planner: str = "rrtstar") -> PlannedPath:
    """Plan a Reeds–Shepp path from ``start`` to ``goal`` through ``field`` (module docstring).

    Args:
        field: Keep-outs, bounds and robot radius; ``start`` and ``goal`` must be free.
        start: ``(x, y, θ)`` (m, m, rad).
        goal: ``(x, y, θ)``.
        turning_radius: ρ (m), > 0.
        seed: OMPL's seed (>= 0).
        time_limit: Wall-clock cap of the planner (s), > 0.
        iterations: Iteration budget (>= 1): the planner stops after that many.
        planner: A name of :data:`PLANNERS`.

    Raises:
        MissingExtraError: ``ompl`` is not installed (the ``planning`` extra).
        ValidationError: A start or goal outside the bounds or inside a keep-out.
        NoPathError: No exact path within the budget.
    """
    ob, og, ou = _ompl()
    if planner not in PLANNERS:
        raise unknown_name("planner", planner, PLANNERS)
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        raise ValidationError("seed", f"expected an integer >= 0, got {seed!r}")
    if not (isinstance(iterations, int) and iterations >= 1):
        raise ValidationError("iterations", f"expected an integer >= 1, got {iterations!r}")
    if not (math.isfinite(time_limit) and time_limit > 0):
        raise ValidationError("time_limit", f"expected seconds > 0, got {time_limit!r}")
    if not (math.isfinite(turning_radius) and turning_radius > 0):
        raise ValidationError("turning_radius", f"expected metres > 0, got {turning_radius!r}")
    s0, g0 = (np.asarray(p, dtype=float) for p in (start, goal))
    field.check_pose("start", s0)
    field.check_pose("goal", g0)

    t0 = time.perf_counter()
    ou.RNG.setSeed(int(seed) + 1)  # OMPL's seeds are > 0 (it replaces 0 by 1)
    space = ob.ReedsSheppStateSpace(float(turning_radius))
    bounds = ob.RealVectorBounds(2)
    x_min, x_max, y_min, y_max = field.bounds
    bounds.setLow(0, x_min)
    bounds.setHigh(0, x_max)
    bounds.setLow(1, y_min)
    bounds.setHigh(1, y_max)
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    grid = field.grid(0.5 * CHECK_STEP)
    free, x0, y0, inv_h = grid.free, grid.x0, grid.y0, 1.0 / grid.h

    def valid(s: Any) -> bool:
        x, y = s.getX(), s.getY()
        if not (x_min <= x <= x_max and y_min <= y <= y_max):
            return False
        return bool(free[int((x - x0) * inv_h + 0.5), int((y - y0) * inv_h + 0.5)])

    setup.setStateValidityChecker(valid)
    si = setup.getSpaceInformation()
    si.setStateValidityCheckingResolution(CHECK_STEP / space.getMaximumExtent())

    def state(q: np.ndarray) -> Any:
        s = space.allocState()
        s.setX(float(q[0]))
        s.setY(float(q[1]))
        s.setYaw(float(q[2]))
        return s

    setup.setStartAndGoalStates(state(s0), state(g0))
    algo = getattr(og, PLANNERS[planner])(si)
    setup.setPlanner(algo)
    setup.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    done = ob.PlannerTerminationCondition(lambda: algo.numIterations() >= iterations)
    status = setup.solve(ob.plannerOrTerminationCondition(
        done, ob.timedPlannerTerminationCondition(float(time_limit))))
    if not setup.haveExactSolutionPath():
        raise NoPathError("goal", f"no path found from {s0.tolist()} to {g0.tolist()} "
                                  f"({status.asString()} after {algo.numIterations()} "
                                  f"iterations, {time.perf_counter() - t0:.3g} s); raise "
                                  "--time-limit, widen --bounds or move the goal")
    path = setup.getSolutionPath()
    raw_length = float(path.length())
    og.PathSimplifier(si).simplifyMax(path)
    if not path.check():
        raise NoPathError("goal", "the simplified path is not valid (OMPL); try another "
                                  "--seed")
    length = float(path.length())
    path.interpolate(max(2, int(math.ceil(length / SAMPLE_STEP)) + 1))
    xyt = np.array([[s.getX(), s.getY(), s.getYaw()]
                    for s in (path.getState(i) for i in range(path.getStateCount()))])
    return PlannedPath(xyt, length, raw_length, time.perf_counter() - t0,
                       int(algo.numIterations()), planner, float(turning_radius), int(seed))
