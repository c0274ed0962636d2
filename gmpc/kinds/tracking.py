"""Cost kinds ``tracking``, ``input`` and ``terminal``: more weight on the residuals.

Each adds a quadratic term on the formulation's own residuals (:class:`~gmpc.ocp.StageModel`:
``r_x`` the state residual, ``r_u`` the input residual) with its own diagonal weight, on
top of the spec's ``Q``, ``R``, ``Q_f``: ``tracking`` ``Σ r_xᵀ W r_x`` over stages 0..N-1,
``input`` ``Σ r_uᵀ W r_u``, ``terminal`` ``r_x(x_N)ᵀ W r_x(x_N)``. An ablation adds or
changes one without touching the spec's weights.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gmpc.kinds import values
from gmpc.kinds.registry import Declaration, Key, register
from gmpc.kinds.terms import TermContext
from gmpc.ocp import StageCost, TerminalCost

__all__ = ["TrackingCost", "InputCost", "TerminalStateCost"]


def _scale(ctx: TermContext) -> bool:
    return bool(ctx.spec.scale_by_dt) if ctx.spec is not None else False


@register
@dataclass(frozen=True)
class TrackingCost(Declaration):
    """``Σ_k r_x(x_k)ᵀ diag(weight) r_x(x_k)``, ``k = 0..N-1`` (3 weights, >= 0)."""

    weight: tuple[float, ...]
    kind = "tracking"
    role = "cost"
    unique = True
    summary = "more state-residual weight: sum_k r_x^T diag(weight) r_x"
    keys = (Key("weight", values.vector(3, what="3 weights [x, y, theta]"),
                "diagonal weight of the state residual (3 numbers, or one for all), >= 0"),)

    def terms(self, ctx: TermContext) -> list[Any]:
        """``tracking``: a :class:`~gmpc.ocp.StageCost` on the first 3 state residuals."""
        return [StageCost("tracking", ctx.ocp.model.r_x, np.diag(self.weight),
                          scale_by_dt=_scale(ctx))]


@register
@dataclass(frozen=True)
class InputCost(Declaration):
    """``Σ_k r_u(u_k)ᵀ diag(weight) r_u(u_k)`` (2 weights, >= 0)."""

    weight: tuple[float, ...]
    kind = "input"
    role = "cost"
    unique = True
    summary = "more input-residual weight: sum_k r_u^T diag(weight) r_u"
    keys = (Key("weight", values.vector(2, what="2 weights [mu, omega]"),
                "diagonal weight of the input residual (2 numbers, or one for both), >= 0"),)

    def terms(self, ctx: TermContext) -> list[Any]:
        """``input_extra``: a :class:`~gmpc.ocp.StageCost` on the input residual."""
        return [StageCost("input_extra", ctx.ocp.model.r_u, np.diag(self.weight),
                          scale_by_dt=_scale(ctx))]


@register
@dataclass(frozen=True)
class TerminalStateCost(Declaration):
    """``r_x(x_N)ᵀ diag(weight) r_x(x_N)`` (3 weights, >= 0)."""

    weight: tuple[float, ...]
    kind = "terminal"
    role = "cost"
    unique = True
    summary = "more terminal weight: r_x(x_N)^T diag(weight) r_x(x_N)"
    keys = (Key("weight", values.vector(3, what="3 weights [x, y, theta]"),
                "diagonal weight of the terminal state residual (3 numbers), >= 0"),)

    def terms(self, ctx: TermContext) -> list[Any]:
        """``terminal_extra``: a :class:`~gmpc.ocp.TerminalCost`."""
        return [TerminalCost("terminal_extra", ctx.ocp.model.r_x, np.diag(self.weight))]
