"""Declaration kinds: constraints and costs as plug-ins, one class per kind, one module each.

A spec's ``constraints`` hold small frozen declarations (or tables with a ``kind`` key),
each an instance of a registered kind (:mod:`gmpc.kinds.registry`). The kinds shipped:

* ``rate_limit`` — ``|u_k - u_{k-1}| ≤ Δu_max dt`` (:mod:`gmpc.kinds.rate_limit`);
* ``corridor`` — ``|e_y| ≤ w``, optionally ``|e_θ| ≤ θ_max`` (:mod:`gmpc.kinds.corridor`);
* ``obstacle`` — a circular keep-out ``‖p - c(t)‖ ≥ r + m`` (:mod:`gmpc.kinds.obstacle`);
* ``cbf`` — the same keep-out as a discrete-time control barrier function
  (:mod:`gmpc.kinds.cbf`);
* ``polygon`` — a convex polygonal keep-out (:mod:`gmpc.kinds.polygon`);
* ``ellipse`` — an elliptical keep-out (:mod:`gmpc.kinds.ellipse`).

and the cost kinds (``spec.costs``):

* ``input_rate`` — ``Δu_kᵀ W Δu_k`` (:mod:`gmpc.kinds.rate_cost`);
* ``lateral`` — the cross-track error ``w e_y²`` (:mod:`gmpc.kinds.lateral`);
* ``tracking``, ``input``, ``terminal`` — more weight on the residuals
  (:mod:`gmpc.kinds.tracking`).

Keep-outs share :class:`~gmpc.kinds.keepout.KeepOut` on a convex shape
(:mod:`gmpc.kinds.shapes`).

A new kind is one module: a frozen dataclass subclassing
:class:`~gmpc.kinds.registry.Declaration`, decorated with
:func:`~gmpc.kinds.registry.register`, imported here (docs: how-to "Add your own
constraint").
"""

from gmpc.kinds import cbf as cbf
from gmpc.kinds import corridor as corridor
from gmpc.kinds import ellipse as ellipse
from gmpc.kinds import lateral as lateral
from gmpc.kinds import obstacle as obstacle
from gmpc.kinds import polygon as polygon
from gmpc.kinds import rate_cost as rate_cost
from gmpc.kinds import rate_limit as rate_limit
from gmpc.kinds import tracking as tracking
from gmpc.kinds.cbf import Cbf as Cbf
from gmpc.kinds.corridor import Corridor as Corridor
from gmpc.kinds.describe import describe as describe
from gmpc.kinds.ellipse import EllipseKeepOut as EllipseKeepOut
from gmpc.kinds.keepout import KeepOut as KeepOut
from gmpc.kinds.obstacle import Obstacle as Obstacle
from gmpc.kinds.polygon import PolygonKeepOut as PolygonKeepOut
from gmpc.kinds.rate_cost import RateCost as RateCost
from gmpc.kinds.rate_limit import RateLimit as RateLimit
from gmpc.kinds.registry import CAPABILITIES as CAPABILITIES
from gmpc.kinds.registry import CONSTRAINTS as CONSTRAINTS
from gmpc.kinds.registry import COSTS as COSTS
from gmpc.kinds.registry import Declaration as Declaration
from gmpc.kinds.registry import Key as Key
from gmpc.kinds.registry import check_formulation as check_formulation
from gmpc.kinds.registry import get_kind as get_kind
from gmpc.kinds.registry import parse as parse
from gmpc.kinds.registry import register as register
from gmpc.kinds.registry import to_dicts as to_dicts
from gmpc.kinds.terms import keep_outs_of as keep_outs_of

__all__ = ["CAPABILITIES", "CONSTRAINTS", "COSTS", "Declaration", "Key", "check_formulation",
           "describe", "get_kind", "parse", "register", "to_dicts", "keep_outs_of",
           "Cbf", "Corridor", "EllipseKeepOut", "KeepOut", "Obstacle", "PolygonKeepOut",
           "RateCost", "RateLimit",
           "cbf", "corridor", "ellipse", "lateral", "obstacle", "polygon", "rate_cost",
           "rate_limit", "tracking"]
