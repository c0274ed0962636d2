"""Compatibility names: the declaration kinds now live in :mod:`gmpc.kinds`.

Constraints and costs are plug-ins, one class per kind in its own module of
:mod:`gmpc.kinds`, registered in :mod:`gmpc.kinds.registry`; this module only re-exports
the names scripts written against ``problems.constraints`` use.
"""

from __future__ import annotations

from gmpc.kinds import Cbf, Corridor, Declaration, Obstacle, RateCost, RateLimit
from gmpc.kinds.keepout import check_start, clearance_now
from gmpc.kinds.linearization import (
    LinearizationUpdate,
    position_linearization_bound,
    rollout_function,
)
from gmpc.kinds.measure import evaluate
from gmpc.kinds.obstacle import (
    DETOUR_WEIGHT,
    LINE_OF_TRAVEL_BAND,
    LINE_OF_TRAVEL_SHELL,
    NORMALS,
    detour_targets,
)
from gmpc.kinds.registry import CONSTRAINTS as KINDS
from gmpc.kinds.registry import check_formulation, parse, to_dicts
from gmpc.kinds.terms import (
    REAL_TIME_SOLVERS,
    Geometry,
    Layout,
    add_terms,
    extend_model,
    keep_outs_of,
    stage_params,
)

#: The keep-outs among declarations (:func:`gmpc.kinds.terms.keep_outs_of`).
obstacles_of = keep_outs_of

__all__ = ["Geometry", "RateLimit", "RateCost", "Corridor", "Obstacle", "Cbf", "Declaration",
           "KINDS", "NORMALS", "parse", "to_dicts", "check_formulation", "check_start",
           "clearance_now", "obstacles_of", "Layout", "extend_model", "add_terms",
           "stage_params", "LinearizationUpdate", "rollout_function", "evaluate",
           "position_linearization_bound", "REAL_TIME_SOLVERS", "LINE_OF_TRAVEL_SHELL",
           "LINE_OF_TRAVEL_BAND", "detour_targets", "DETOUR_WEIGHT"]
