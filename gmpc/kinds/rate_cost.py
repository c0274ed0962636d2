"""Cost kind ``input_rate``: the input-rate cost ``Δu_kᵀ W Δu_k`` (a QP stays one).

Written ``[[costs]]`` / ``Spec(costs=...)``; the old spelling, a ``rate_cost`` among the
constraints, is moved here with a :class:`DeprecationWarning` (:func:`from_constraints`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from gmpc.errors import ValidationError
from gmpc.kinds import values
from gmpc.kinds.registry import Declaration, Key, register
from gmpc.kinds.terms import TermContext
from gmpc.ocp import InputRateCost

__all__ = ["RateCost", "OLD_KIND", "from_constraints"]

#: The old spelling: a ``rate_cost`` table among the constraints.
OLD_KIND = "rate_cost"


@register
@dataclass(frozen=True)
class RateCost(Declaration):
    """Input-rate cost ``Δu_kᵀ W Δu_k`` (``W`` diagonal ``(w_μ, w_ω)``, >= 0)."""

    weight: tuple[float, float]
    kind = "input_rate"
    role = "cost"
    unique = True
    summary = "input-rate cost du_k^T diag(weight) du_k"
    keys = (
        Key("weight", values.pair(what="a weight per input [w_mu, w_omega]"),
            "diagonal weight (w_mu, w_omega) of the input change, >= 0"),
    )

    def validate(self) -> None:
        """Weights must be finite."""
        if not np.all(np.isfinite(self.weight)):
            raise ValidationError("costs.input_rate.weight",
                                  f"must be finite, got {list(self.weight)}")

    def terms(self, ctx: TermContext) -> list[Any]:
        """``rate_cost``: one :class:`~gmpc.ocp.InputRateCost`."""
        return [InputRateCost(np.diag(self.weight), name="rate_cost")]


def from_constraints(constraints: Any) -> tuple[list[Any], list[Any]]:
    """``(constraints, moved costs)``: old-spelling ``rate_cost`` entries taken out.

    Each ``{"kind": "rate_cost", "weight": w}`` (or a :class:`RateCost`) among the
    constraints becomes the cost ``{"kind": "input_rate", "weight": w}``, with one
    :class:`DeprecationWarning` naming the new spelling.
    """
    if not isinstance(constraints, (list, tuple)):
        return constraints, []
    kept: list[Any] = []
    moved: list[Any] = []
    for d in constraints:
        if isinstance(d, dict) and d.get("kind") == OLD_KIND:
            moved.append({**d, "kind": RateCost.kind})
        elif isinstance(d, RateCost):
            moved.append(d)
        else:
            kept.append(d)
    if moved:
        warnings.warn("a 'rate_cost' among the constraints is deprecated: write it as a cost, "
                      "costs = [{kind = \"input_rate\", weight = [...]}] ([[costs]] in TOML)",
                      DeprecationWarning, stacklevel=4)
    return kept, moved
