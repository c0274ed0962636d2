r"""Kind ``cbf``: a circular keep-out as a discrete-time control barrier function.

``h(x_{k+1}) ≥ (1 - γ) h(x_k)`` with ``h = ‖p - c‖ - r - m`` (the exact distance for an
NLP formulation, the half-plane form about the guess for a convex one, as for
:class:`~gmpc.kinds.obstacle.Obstacle`); the condition reads the next stage's data.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from gmpc.kinds import values
from gmpc.kinds.obstacle import CIRCLE_KEYS, Obstacle
from gmpc.kinds.registry import Key, register
from gmpc.kinds.terms import TermContext
from gmpc.ocp import PathConstraint

__all__ = ["Cbf"]


@register
@dataclass(frozen=True)
class Cbf(Obstacle):
    """A circular keep-out held by the CBF condition ``h(x_{k+1}) ≥ (1 - γ) h(x_k)``.

    Attributes are those of :class:`~gmpc.kinds.obstacle.Obstacle`, and:
        gamma: Decay rate in ``(0, 1]`` (required).
    """

    gamma: float | None = None
    kind = "cbf"
    reads_next_stage = True
    summary = "circular keep-out as a discrete-time CBF h(x_{k+1}) >= (1 - gamma) h(x_k)"
    keys = (*CIRCLE_KEYS[:4],
            Key("gamma", values.number(strict=True, high=1.0), "decay rate in (0, 1]"),
            *CIRCLE_KEYS[4:])

    def terms(self, ctx: TermContext) -> list[Any]:
        """``cbf_j`` at stages 0..N-1 (the next stage's ``h`` on the model's ``x_{k+1}``)."""
        assert self.gamma is not None
        j = ctx.keep_out_index
        h = self.barrier(ctx, ctx.stage)
        x_next = ctx.ocp.model.f[:ctx.layout.nx]
        h_next = ca.substitute(self.barrier(ctx, ctx.next), ctx.x, x_next)
        return [PathConstraint(f"cbf_{j}", h_next - (1.0 - self.gamma) * h, lb=0.0,
                               ub=np.inf, stages=tuple(range(ctx.ocp.horizon)),
                               soft=self.soft)]
