"""Kind ``rate_limit``: ``|u_k - u_{k-1}| ≤ Δu_max dt`` (a convex QP stays one)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gmpc.kinds import values
from gmpc.kinds.measure import Measured
from gmpc.kinds.registry import Declaration, Key, register
from gmpc.kinds.terms import TermContext
from gmpc.ocp import InputRateConstraint, Soft

__all__ = ["RateLimit"]


@register
@dataclass(frozen=True)
class RateLimit(Declaration):
    """Input-rate limit ``|u_k - u_{k-1}| ≤ max_rate dt`` (``u_{-1}``: the last applied input).

    Attributes:
        max_rate: ``(Δμ_max, Δω_max)`` in m/s² and rad/s² (> 0; ``inf`` = no limit; one
            number stands for both).
        soft: ``None`` (hard) or a :class:`~gmpc.ocp.Soft` penalty.
    """

    max_rate: tuple[float, float]
    soft: Soft | None = None
    kind = "rate_limit"
    unique = True
    summary = "input-rate limit abs(u_k - u_{k-1}) <= max_rate dt (hard or soft)"
    keys = (
        Key("max_rate", values.pair(strict=True, scalar=True,
                                    what="the largest rate per input [mu, omega] "
                                         "(m/s^2, rad/s^2)"),
            "largest input rate (m/s^2, rad/s^2) per input, > 0; inf = none"),
        Key("soft", values.soft, "hard (false), true (exact L1 penalty) or {l1, l2}", None),
    )

    def terms(self, ctx: TermContext) -> list[Any]:
        """``rate_limit``: one :class:`~gmpc.ocp.InputRateConstraint`."""
        return [InputRateConstraint(self.max_rate, name="rate_limit", soft=self.soft)]

    def measure(self, run: Measured) -> dict[str, Any]:
        """Whether the limit is reached (within 1e-6 relative) and its excess (units/s)."""
        rate = np.abs(np.diff(np.vstack([run.u_prev0, run.u]), axis=0)) / run.dt
        lim = np.asarray(self.max_rate)
        return {"rate_active": np.any(rate >= lim * (1 - 1e-6), axis=1),
                "rate_violation": np.max(np.maximum(rate - lim, 0.0), axis=1)}
