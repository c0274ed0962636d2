"""Kind ``rate_limit``: ``|u_k - u_{k-1}| ≤ Δu_max dt`` (a convex QP stays one)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gmpc.errors import ValidationError
from gmpc.kinds import values
from gmpc.kinds.measure import Measured
from gmpc.kinds.registry import Declaration, Key, register
from gmpc.kinds.terms import TermContext
from gmpc.ocp import InputRateConstraint, Soft

__all__ = ["RateLimit", "check_from_rest"]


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


def check_from_rest(decls: Sequence[Any], u_min: Any, u_max: Any, dt: float) -> None:
    """Refuse a hard rate limit that cannot reach the input box from rest in one step.

    The robot starts at rest (``u_{-1} = 0``): the first input must lie in the box
    ``[u_min, u_max]`` and within ``max_rate dt`` of zero. A box that excludes zero (a
    minimum forward speed, say) farther than that makes the first step infeasible
    whatever the reference: a contradiction decided here, before anything is built.

    Args:
        decls: The spec's declarations.
        u_min: Lower input bounds ``(2,)`` (m/s, rad/s).
        u_max: Upper input bounds ``(2,)``.
        dt: Step (s).

    Raises:
        ValidationError: Naming ``constraints[i].max_rate``, the bounds and the rate
            that would reach them.
    """
    lo, hi = np.asarray(u_min, dtype=float), np.asarray(u_max, dtype=float)
    need = np.abs(np.clip(np.zeros(2), lo, hi))  # the box's point nearest rest
    for i, d in enumerate(decls):
        if not isinstance(d, RateLimit) or d.soft is not None:
            continue
        reach = np.asarray(d.max_rate, dtype=float) * dt
        if np.any(need > reach * (1 + 1e-12)):
            raise ValidationError(
                f"constraints[{i}].max_rate",
                f"from rest the first input can change by max_rate*dt = {reach.tolist()} "
                f"but the bounds u_min {lo.tolist()}, u_max {hi.tolist()} need "
                f"{need.tolist()}: every run's first step is infeasible; raise max_rate to "
                f"at least {np.maximum(need / dt, d.max_rate).tolist()} or let the bounds "
                f"include 0")
