"""Kind ``rate_cost``: the input-rate cost ``Δu_kᵀ W Δu_k`` (a QP stays one)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gmpc.errors import ValidationError
from gmpc.kinds import values
from gmpc.kinds.registry import Declaration, Key, register
from gmpc.kinds.terms import TermContext
from gmpc.ocp import InputRateCost

__all__ = ["RateCost"]


@register
@dataclass(frozen=True)
class RateCost(Declaration):
    """Input-rate cost ``Δu_kᵀ W Δu_k`` (``W`` diagonal ``(w_μ, w_ω)``, >= 0)."""

    weight: tuple[float, float]
    kind = "rate_cost"
    unique = True
    summary = "input-rate cost du_k^T diag(weight) du_k"
    keys = (
        Key("weight", values.pair(what="a weight per input [w_mu, w_omega]"),
            "diagonal weight (w_mu, w_omega) of the input change, >= 0"),
    )

    def validate(self) -> None:
        """Weights must be finite."""
        if not np.all(np.isfinite(self.weight)):
            raise ValidationError("constraints.rate_cost.weight",
                                  f"must be finite, got {list(self.weight)}")

    def terms(self, ctx: TermContext) -> list[Any]:
        """``rate_cost``: one :class:`~gmpc.ocp.InputRateCost`."""
        return [InputRateCost(np.diag(self.weight), name="rate_cost")]
