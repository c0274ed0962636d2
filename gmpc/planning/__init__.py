"""Path planning: start → goal through keep-outs, timed within a robot's limits.

Needs the optional ``planning`` extra (OMPL's Python wheels, ``pip install
'gmpc[planning]'``); without it, planning raises one
:class:`~gmpc.errors.MissingExtraError` naming the extra.

* :mod:`gmpc.planning.field` — the keep-outs, the bounds and the robot's radius;
* :mod:`gmpc.planning.sampling` — OMPL's Reeds–Shepp planning (RRT*, informed RRT*, BIT*);
* :mod:`gmpc.planning.timing` — the time parameterization within the limits;
* :mod:`gmpc.planning.plan` — both, checked, into a :class:`~gmpc.references.Reference`.
"""

from gmpc.planning.field import Field as Field
from gmpc.planning.field import footprint_radius as footprint_radius
from gmpc.planning.plan import Plan as Plan
from gmpc.planning.plan import PlanningError as PlanningError
from gmpc.planning.plan import plan as plan
from gmpc.planning.plan import write_plan as write_plan
from gmpc.planning.sampling import PLANNERS as PLANNERS
from gmpc.planning.sampling import NoPathError as NoPathError
from gmpc.planning.timing import time_parameterize as time_parameterize

__all__ = ["Field", "footprint_radius", "Plan", "PlanningError", "plan", "write_plan",
           "PLANNERS", "NoPathError", "time_parameterize"]
