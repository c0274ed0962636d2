"""Cost kind ``lateral``: the cross-track error ``w e_y²`` summed over the stages.

``e_y`` is the robot's lateral offset from the reference in the reference pose's body
frame (m; :func:`gmpc.kinds.terms.world`). It weighs leaving the path sideways more than
falling behind along it.

A convex formulation (GMPC) gets ``e_y`` to first order about the zero error state (the
reference), where its error dynamics are linearized too, so each step stays a QP.
Expanding it about the guess instead (as the keep-outs are) was measured worse: with the
exact ``e_y = [V(ψ_θ) ψ_ρ]_y`` the QP believed that turning on the spot reduces the
lateral error (its linear error dynamics move ``ψ_θ`` alone), and at weight ``2e4`` the
lateral RMS on the Fig. 6 circle grew from 3.6 to 6.0 cm; about the reference it is
2.0 cm, as a weight on ``ψ_y``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from gmpc.kinds import values
from gmpc.kinds.registry import Declaration, Key, register
from gmpc.kinds.terms import TermContext
from gmpc.ocp import StageCost

__all__ = ["LateralCost"]


@register
@dataclass(frozen=True)
class LateralCost(Declaration):
    """Cross-track cost ``weight e_y²`` at stages 0..N-1 (``weight`` per m², >= 0).

    With the spec's ``scale_by_dt`` the weight is multiplied by ``dt`` as the tracking
    weights are.
    """

    weight: float
    kind = "lateral"
    role = "cost"
    unique = True
    needs = ("geometry",)
    summary = "cross-track (lateral) error cost weight * e_y^2 at every stage"
    keys = (Key("weight", values.number(), "weight of e_y^2 (1/m^2), >= 0"),)

    def terms(self, ctx: TermContext) -> list[Any]:
        """``lateral``: one :class:`~gmpc.ocp.StageCost` on ``e_y``."""
        _, ty, _ = ctx.world()
        if ctx.layout.linearize:  # expanded where the error dynamics are: the reference
            zero = ca.DM.zeros(ctx.x.shape)
            ty = ca.substitute(ty, ctx.x, zero) + ca.mtimes(
                ca.substitute(ca.jacobian(ty, ctx.x), ctx.x, zero), ctx.x)
        scale = bool(ctx.spec.scale_by_dt) if ctx.spec is not None else False
        return [StageCost("lateral", ty, np.array([[self.weight]]), scale_by_dt=scale)]
