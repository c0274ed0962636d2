"""Compatibility names: the declaration kinds now live in :mod:`gmpc.kinds`.

Constraints and costs are plug-ins, one class per kind in its own module of
:mod:`gmpc.kinds`, registered in :mod:`gmpc.kinds.registry`; this module only re-exports
the names scripts written against ``problems.constraints`` use (each documented on the
page of the module that defines it; no ``__all__`` here, so that the API pages do not
describe them twice).
"""

from __future__ import annotations

from gmpc.kinds import Cbf as Cbf
from gmpc.kinds import Corridor as Corridor
from gmpc.kinds import Declaration as Declaration
from gmpc.kinds import Obstacle as Obstacle
from gmpc.kinds import RateCost as RateCost
from gmpc.kinds import RateLimit as RateLimit
from gmpc.kinds.keepout import check_start as check_start
from gmpc.kinds.keepout import clearance_now as clearance_now
from gmpc.kinds.linearization import LinearizationUpdate as LinearizationUpdate
from gmpc.kinds.linearization import position_linearization_bound as position_linearization_bound
from gmpc.kinds.linearization import rollout_function as rollout_function
from gmpc.kinds.measure import evaluate as evaluate
from gmpc.kinds.obstacle import DETOUR_WEIGHT as DETOUR_WEIGHT
from gmpc.kinds.obstacle import LINE_OF_TRAVEL_BAND as LINE_OF_TRAVEL_BAND
from gmpc.kinds.obstacle import LINE_OF_TRAVEL_SHELL as LINE_OF_TRAVEL_SHELL
from gmpc.kinds.obstacle import NORMALS as NORMALS
from gmpc.kinds.obstacle import detour_targets as detour_targets
from gmpc.kinds.registry import CONSTRAINTS as CONSTRAINTS
from gmpc.kinds.registry import check_formulation as check_formulation
from gmpc.kinds.registry import parse as parse
from gmpc.kinds.registry import to_dicts as to_dicts
from gmpc.kinds.terms import REAL_TIME_SOLVERS as REAL_TIME_SOLVERS
from gmpc.kinds.terms import Geometry as Geometry
from gmpc.kinds.terms import Layout as Layout
from gmpc.kinds.terms import add_terms as add_terms
from gmpc.kinds.terms import extend_model as extend_model
from gmpc.kinds.terms import keep_outs_of as keep_outs_of
from gmpc.kinds.terms import stage_params as stage_params

#: The keep-outs among declarations (:func:`gmpc.kinds.terms.keep_outs_of`).
obstacles_of = keep_outs_of
#: The constraint kinds by name (:data:`gmpc.kinds.registry.CONSTRAINTS`).
KINDS = CONSTRAINTS
