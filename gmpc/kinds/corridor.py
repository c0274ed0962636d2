"""Kind ``corridor``: ``|e_y| ≤ w`` round the reference path, optionally ``|e_θ| ≤ θ_max``.

``e_y`` is the robot's lateral offset in the reference pose's body frame (m), ``e_θ``
the heading error (rad); affine for a convex formulation (expanded about the guess,
:func:`gmpc.kinds.terms.linear`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from gmpc import metrics
from gmpc.errors import ValidationError
from gmpc.kinds import values
from gmpc.kinds.measure import Measured
from gmpc.kinds.registry import Declaration, Key, register
from gmpc.kinds.terms import Layout, TermContext
from gmpc.ocp import PathConstraint, Soft
from gmpc.references import Reference

__all__ = ["Corridor", "check_start_in_corridor"]


@register
@dataclass(frozen=True)
class Corridor(Declaration):
    """A corridor around the reference path: ``|e_y| ≤ half_width`` (and ``|e_θ| ≤ heading``).

    Attributes:
        half_width: Half width ``w`` (m), >= 0; > 0 when hard.
        heading: Heading bound (rad), >= 0 (> 0 when hard), or ``None`` for none.
        soft: ``None`` (hard) or a :class:`~gmpc.ocp.Soft` penalty.
    """

    half_width: float
    heading: float | None = None
    soft: Soft | None = None
    kind = "corridor"
    unique = True
    needs = ("geometry",)
    summary = "corridor abs(e_y) <= half_width round the reference (and abs(e_theta) <= heading)"
    keys = (
        Key("half_width", values.number(),
            "half width of the corridor (m), >= 0; > 0 when hard"),
        Key("heading", values.number(),
            "bound on the heading error (rad), >= 0 (> 0 when hard); none if absent", None),
        Key("soft", values.soft, "hard (false), true (exact L1 penalty) or {l1, l2}", None),
    )

    def validate(self) -> None:
        """A hard corridor of zero width (or zero heading bound) is refused.

        ``|e_y| ≤ 0`` leaves the robot a line and no room: the first lateral error a
        disturbance, a start off the path or the rounding leaves makes every later step
        infeasible (the solver fails, the controller runs on its fallbacks). A soft one
        is a plain penalty and is kept.
        """
        if self.soft is not None:
            return
        for name, v in (("half_width", self.half_width), ("heading", self.heading)):
            if v is not None and v <= 0.0:
                raise ValidationError(
                    f"constraints.corridor.{name}",
                    f"a hard corridor with {name} = 0 leaves no room (every step after the "
                    f"first lateral or heading error is infeasible); give {name} > 0 or "
                    f"make it soft (soft = true)")

    def param_width(self, layout: Layout) -> int:
        """``[w, θ_max]`` per stage."""
        return 2

    def params(self, reference: Reference, t: np.ndarray, layout: Layout) -> np.ndarray:
        """The bounds at every step (``θ_max`` = 1e3 rad when none)."""
        hmax = self.heading if self.heading is not None else 1e3
        return np.tile([self.half_width, hmax], (len(t), 1))

    def terms(self, ctx: TermContext) -> list[Any]:
        """``corridor`` (and ``corridor_heading``), expanded about the guess when convex."""
        _, ty, phi = ctx.world()
        if ctx.layout.linearize:
            ty, phi = ctx.linear(ty), ctx.linear(phi)
        w, hmax = ctx.data()[0], ctx.data()[1]
        out = [PathConstraint("corridor", ca.vertcat(w - ty, w + ty), lb=0.0, ub=np.inf,
                              soft=self.soft)]
        if self.heading is not None:
            out.append(PathConstraint("corridor_heading", ca.vertcat(hmax - phi, hmax + phi),
                                      lb=0.0, ub=np.inf, soft=self.soft))
        return out

    def measure(self, run: Measured) -> dict[str, Any]:
        """The lateral (m) and heading (rad) excess."""
        viol = np.abs(metrics.lateral_offset(run.pose, run.pose_ref)) - self.half_width
        if self.heading is not None:
            viol = np.maximum(viol, metrics.heading_error(run.pose, run.pose_ref)
                              - self.heading)
        return {"violation": viol}


def check_start_in_corridor(decls: Sequence[Any], pose: Any, ref_next: Any,
                            reach: Any) -> None:
    """Refuse a start that a hard corridor cannot take in at the first constrained stage.

    The corridor holds from stage 1 on (the start itself is measured, not constrained). In
    one step the robot moves at most ``|μ|_max dt`` and turns at most ``|ω|_max dt``, so
    its lateral offset from the reference pose of step 1 changes by at most the first and
    its heading error by at most the second: a start farther out than that makes the
    first step infeasible whatever the solver does.

    Args:
        decls: The spec's declarations.
        pose: The start ``(x, y, θ)`` (m, m, rad).
        ref_next: The reference pose of step 1 ``(x, y, θ)``.
        reach: ``(|μ|_max dt, |ω|_max dt)`` (m, rad).

    Raises:
        ValidationError: Naming ``constraints[i].half_width`` or ``.heading``, with the
            offset and the reach.
    """
    e_y = float(np.abs(metrics.lateral_offset(pose, ref_next)))
    e_th = float(metrics.heading_error(pose, ref_next))
    for i, d in enumerate(decls):
        if not isinstance(d, Corridor) or d.soft is not None:
            continue
        checks = [("half_width", e_y, reach[0], d.half_width, "m beside the reference path",
                   "moves")]
        if d.heading is not None:
            checks.append(("heading", e_th, reach[1], d.heading, "rad off the reference "
                           "heading", "turns"))
        for key, off, step, bound, what, verb in checks:
            if off - step > bound + 1e-12:
                raise ValidationError(
                    f"constraints[{i}].{key}",
                    f"the start is {off:.4g} {what} and one step {verb} at most {step:.4g}: "
                    f"it cannot enter a hard corridor with {key} = {bound:g} (the first "
                    f"step is infeasible); start within it, widen it or make it soft")
