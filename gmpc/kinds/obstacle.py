r"""Kind ``obstacle``: a circular keep-out ``‖p - c(t)‖ ≥ r + m``, ``c(t) = c + v t``.

**Exact vs affine.** An NLP formulation gets the exact, smooth ``‖p - c‖² ≥ (r + m)²``;
a convex formulation (GMPC) its half-plane about the guess ``x̄_k``: with ``p̄ = p(x̄)``,
``P̄ = ∂p/∂x(x̄)`` and the unit normal ``n̄ = (p̄ - c)/‖p̄ - c‖`` (or
``(p_d - c)/‖p_d - c‖``, :attr:`Obstacle.normal`),

.. math::

    \bar n^T \big(\bar p + \bar P (x - \tilde x) - c\big) \ge r + m,

affine in the state, so each step stays a convex QP. Since ``n̄ᵀ(p - c) ≤ ‖p - c‖`` for
any unit ``n̄``, the half-plane in ``p`` is inside the free space (derivation and
measurements: docs, theory page "Constraints").

**Real-time iterations.** An NLP solved by a real-time iteration (``rti``, ``sqp_rti``)
gets its hard obstacles as the same feasible set written so that a Gauss–Newton step from
a guess inside the keep-out steers round the obstacle instead of stopping in front of it
(:func:`exact_obstacle`); for the Euler NMPC, whose guess rests on the keep-out's boundary,
also within a band outside it at stages 1..N-1 (:data:`LINE_OF_TRAVEL_BAND`, a feasible set
inside the free space).

An obstacle's ``detour`` (GMPC) adds soft lateral targets round it
(:func:`detour_targets`), for horizons too short to find the way round.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from gmpc import metrics
from gmpc.kinds import values
from gmpc.kinds.keepout import KeepOut
from gmpc.kinds.registry import Key, register
from gmpc.kinds.shapes import Circle
from gmpc.kinds.terms import Layout, StageData, TermContext
from gmpc.ocp import PathConstraint, Soft
from gmpc.references import Reference

__all__ = ["Obstacle", "NORMALS", "DETOUR_WEIGHT", "LINE_OF_TRAVEL_SHELL",
           "LINE_OF_TRAVEL_BAND", "exact_obstacle", "detour_targets"]

#: Quadratic weight of a detour's lateral target (per m², per stage): 500 times the default
#: position weight, so the plan follows the detour rather than the reference behind it.
DETOUR_WEIGHT = 1e7

#: Sources of an obstacle half-plane's normal (:attr:`Obstacle.normal`).
NORMALS = ("prediction", "reference")

_SOFT = "hard (false), true (exact L1 penalty) or {l1, l2}"
#: The keys every circular keep-out has (``obstacle`` and ``cbf``).
CIRCLE_KEYS: tuple[Key, ...] = (
    Key("centre", values.point(what="the centre [x, y] at t = 0 (m, world frame)"),
        "centre [x, y] at t = 0 (m, world frame)"),
    Key("radius", values.number(strict=True), "radius (m), > 0"),
    Key("margin", values.number(), "safety margin (m), >= 0", 0.0),
    Key("velocity", values.point(values.MAX_SPEED, "a velocity [v_x, v_y] in m/s"),
        "velocity [v_x, v_y] of the centre (m/s); zero = static", (0.0, 0.0)),
    Key("soft", values.soft, _SOFT, None),
    Key("normal", values.choice(NORMALS),
        "where the half-plane's normal comes from: prediction or reference", "prediction",
        needs=("linearized",)),
    Key("detour", values.number(strict=True),
        "planned detour: ramp length (m of reference path) of soft lateral targets round "
        "the obstacle, > 0", None, needs=("linearized",)),
)


@register
@dataclass(frozen=True)
class Obstacle(KeepOut):
    """A circular obstacle ``‖p - c(t)‖ ≥ radius + margin``, ``c(t) = centre + velocity t``.

    Attributes:
        centre: ``(x, y)`` at ``t = 0`` (m, world frame).
        radius: Radius (m), > 0.
        margin: Safety margin (m), >= 0.
        velocity: ``(v_x, v_y)`` (m/s); zero = static.
        soft: ``None`` (hard) or a :class:`~gmpc.ocp.Soft` penalty.
        normal: Convex formulations only — where the half-plane's normal comes from:
            ``prediction`` (from the centre to the predicted position; the tightest
            half-plane, but a robot heading straight at the centre can stall in front
            of it) or ``reference`` (to the reference position: the half-planes turn with
            the reference and sweep the robot round on the reference's side, but are
            conservative while the reference is deep inside the obstacle).
        detour: Convex formulations only — a planned detour round the obstacle: where
            the reference passes within ``radius + 2 margin`` of the centre, a soft
            lateral target (weight :data:`DETOUR_WEIGHT`) moves the plan to the side
            opposite to the centre's offset, by ``radius + 2 margin`` from the centre at
            the closest approach, ramped in and out over ``detour`` metres of reference
            path (> 0); ``None`` = none. For horizons too short to hold the way round
            (the paper's N = 10), where the robot would otherwise stop in front of an
            obstacle on its path.
    """

    centre: tuple[float, float]
    radius: float
    margin: float = 0.0
    velocity: tuple[float, float] = (0.0, 0.0)
    soft: Soft | None = None
    normal: str = "prediction"
    detour: float | None = None
    kind = "obstacle"
    summary = "circular keep-out ||p - c(t)|| >= radius + margin, c(t) = centre + velocity t"
    keys = CIRCLE_KEYS

    @property
    def shape(self) -> Circle:
        """A disc of :attr:`radius`."""
        return Circle(self.radius)

    @property
    def origin(self) -> tuple[float, float]:
        """The centre at ``t = 0``."""
        return self.centre

    def place(self) -> str:
        """Where it is, in words (messages)."""
        return f"obstacle at {list(self.centre)} (radius + margin {self.keep_out:.6g} m)"

    @property
    def keep_out(self) -> float:
        """``radius + margin`` (m)."""
        return self.radius + self.margin

    def centre_at(self, t: Any) -> np.ndarray:
        """Centre ``(..., 2)`` at times ``t`` (s)."""
        t = np.asarray(t, dtype=float)
        return np.asarray(self.centre) + t[..., None] * np.asarray(self.velocity)

    # ------------------------------------------------------------------ measurements
    def clearance(self, xy: Any, t: Any) -> np.ndarray:
        """Signed distance ``‖p_k - c(t_k)‖ - r`` (m), ``(T,)``; < 0 is a collision.

        Args:
            xy: Positions ``(T, 2)`` (m).
            t: Times ``(T,)`` (s).
        """
        return metrics.clearance(xy, t, [self.centre], [self.velocity], [self.radius])[:, 0]

    def distance(self, xy: Any, t: Any) -> np.ndarray:
        """Signed distance to the keep-out (radius + margin, m), ``(T,)``; < 0 inside."""
        return metrics.clearance(xy, t, [self.centre], [self.velocity], [self.keep_out])[:, 0]

    # ------------------------------------------------------------------ stage data
    def _detours(self, layout: Layout) -> bool:
        return layout.linearize and self.detour is not None

    def param_width(self, layout: Layout) -> int:  # noqa: D102 (of the base)
        """``[c_x, c_y]`` per stage, then ``[σ, b]`` with a detour (convex formulations)."""
        return 2 + (2 if self._detours(layout) else 0)

    def params(self, reference: Reference, t: np.ndarray, layout: Layout) -> np.ndarray:
        """The centre at each step's time, then the detour's targets."""
        c = self.centre_at(t)
        if not self._detours(layout):
            return c
        assert self.detour is not None
        return np.hstack([c, detour_targets(reference.xytheta, c, self.keep_out, self.margin,
                                            self.detour)])

    # ------------------------------------------------------------------ terms
    def barrier(self, ctx: TermContext, st: StageData) -> ca.SX:
        """``h = ‖p - c‖ - r - m`` (exact) or its half-plane form about ``x̄`` (affine)."""
        p, _, _ = ctx.world(st)
        c = ctx.data(st)[0:2]
        keep_out = self.keep_out
        if not ctx.layout.linearize:
            d = p - c
            return ca.sqrt(ca.dot(d, d) + 1e-12) - keep_out
        assert st.xbar is not None
        # the normal points from the centre to the predicted or the reference position
        d = (st.ref[:2] if self.normal == "reference" else ca.substitute(p, ctx.x, st.xbar)) - c
        dist = ca.sqrt(ca.dot(d, d))
        left = ca.vertcat(-st.ref[3], st.ref[2])  # left of the reference heading
        n = ca.if_else(dist > 1e-9, d / ca.fmax(dist, 1e-9), left)
        return ca.dot(n, ctx.linear(p, st) - c) - keep_out

    def terms(self, ctx: TermContext) -> list[Any]:
        """``obstacle_j``: the half-plane (convex), the real-time form or the squared form.

        The real-time form is that of a hard obstacle of an RTI (:func:`exact_obstacle`;
        with a band, ``obstacle_j_tail`` at stage N); the smooth squared form otherwise.
        """
        j, st = ctx.keep_out_index, ctx.stage
        h = self.barrier(ctx, st)
        if not ctx.layout.linearize:
            if ctx.layout.real_time and self.soft is None:
                band = float(getattr(ctx.formulation, "line_of_travel_band", 0.0))
                h = exact_obstacle(ctx, st, self.keep_out)
                if band > 0:
                    # stages 1..N-1 with the band; stage N, whose guess repeats the
                    # last planned pose, without (LINE_OF_TRAVEL_BAND)
                    return _banded(ctx, st, j, self.keep_out, band, h, ctx.ocp.horizon)
            else:  # exact, smooth form ‖p - c‖² ≥ (r + m)²
                p, _, _ = ctx.world(st)
                dd = p - ctx.data(st)[0:2]
                h = ca.dot(dd, dd) - self.keep_out ** 2
        return [PathConstraint(f"obstacle_{j}", h, lb=0.0, ub=np.inf, soft=self.soft)]

    def guidance_terms(self, ctx: TermContext) -> list[Any]:
        """``detour_j``: ``σ (b - t_y) ≥ 0``, softly (weight :data:`DETOUR_WEIGHT`)."""
        if not self._detours(ctx.layout):
            return []
        st = ctx.stage
        _, ty, _ = ctx.world(st)
        ty = ctx.linear(ty, st)
        sb = ctx.data(st)
        side, b = sb[2], sb[3]
        return [PathConstraint(f"detour_{ctx.keep_out_index}", side * (b - ty), lb=0.0,
                               ub=np.inf, soft=Soft(l1=0.0, l2=DETOUR_WEIGHT))]


#: Hard obstacle of a real-time iteration: a guess point deeper inside the keep-out than
#: this fraction of its line-of-travel deficit ``r + m - |ℓ|`` takes the line-of-travel
#: branch (:func:`exact_obstacle`). Measured (Lie NMPC, N = 30, the obstacles experiments
#: on the circle and the butterfly): the ``rti`` solver passes both with no failed step
#: from 0.02 to 0.1 (0.01: 139 failed steps on the butterfly; 0.3 stalls on the circle
#: like the plain distance); ``sqp_rti`` is more sensitive (0.02 and 0.1 stall on the
#: circle, 0.05 fails one butterfly step); 0.03 passes all four.
LINE_OF_TRAVEL_SHELL = 0.03
#: Hard obstacle of a real-time iteration on a formulation whose state is the world pose
#: (the Euler NMPC, its ``line_of_travel_band``): within this distance (m) outside the
#: keep-out the line-of-travel branch is taken too, at stages 1..N-1
#: (:func:`exact_obstacle`, :meth:`Obstacle.terms`). Measured (Euler NMPC, N = 30, the
#: obstacles experiment's circle and the butterfly with its two obstacles; heading
#: weight 20 with exact arcs and the defaults; ``rti`` with and without adaptive
#: iterations (tol 5e-3, at most 8) and ``sqp_rti``: 12 runs): 5 mm to 2 cm pass all 12
#: with clearance >= 4.9 mm and 6-10 failed steps in all (none on the experiment's
#: weights); 3 mm and 1 mm collide on the butterfly (RTI, heading weight 20: -25 mm,
#: 137 failed steps), as does 5 mm at stage N too (-4.7 mm, 290).
LINE_OF_TRAVEL_BAND = 0.01


def exact_obstacle(ctx: TermContext, st: StageData, keep_out: float,
                   band: float = 0.0) -> ca.SX:
    r"""A hard obstacle for a real-time iteration, ``h(x) ≥ 0`` ⇒ ``‖p - c‖ ≥ r + m`` (m).

    Outside the keep-out (and in a thin shell inside it) ``h = ‖p - c‖ - (r + m)``, the
    exact distance; deeper inside ``h = |ℓ| - (r + m)`` with ``ℓ = l_θᵀ(p - c)`` the
    distance from the centre to the robot's line of travel (``l_θ`` the unit normal to
    its heading): also negative there (``|ℓ| ≤ ‖p - c‖``), so the feasible set, the value
    and the gradient wherever a solution can lie, hence every NLP's solutions and KKT
    points, are those of the distance constraint. The branch is taken where
    ``r + m - ‖p - c‖ > α (r + m - |ℓ|)`` (:data:`LINE_OF_TRAVEL_SHELL` ``= α``).

    Why: a Gauss–Newton step (the ``rti`` solver, SQP-RTI) linearizes the distance at a
    guess point inside the keep-out into the tangent half-plane facing that point. When
    the guess first runs into an obstacle on the path, that half-plane faces the robot:
    the step stops the plan in front of the obstacle instead of steering round it, and a
    stopped plan never recovers (at zero speed the linearized position does not depend
    on the heading), so the robot waited while the reference drove up to 0.49 m ahead
    (Fig. 6 obstacles, Lie NMPC). The line-of-travel branch linearizes into
    ``|ℓ̄| + ∇|ℓ|(x - x̄) ≥ r + m``: move sideways and turn the heading so that the line
    of travel clears the obstacle. A soft obstacle keeps the smooth squared form (its
    slack measures the penetration, and a branch inside would make it jump).

    With ``band = b > 0`` (m; the Euler NMPC's stages 1..N-1,
    :data:`LINE_OF_TRAVEL_BAND`) the branch is taken also where ``‖p - c‖ < r + m + b``.
    The Euler NMPC's state is the world pose: its shifted guess keeps each planned pose
    where it was in the world (the tail repeats the last one), so a plan that runs into
    an obstacle rests on the keep-out's boundary, never inside the shell; and at the
    boundary every constraint with the exact feasible set linearizes into the tangent
    half-plane (a function zero on the whole circle for every heading has no heading
    derivative there), so the plan slid along it and came to rest in front of the
    obstacle (the experiment's heading weight 20: 629 infeasible steps, −33 mm). The
    Lie NMPC's tail repeats the error to the moving reference, so it enters the
    keep-out and the shell sees it. With the band the feasible set is
    ``‖p - c‖ ≥ r + m + b`` or ``|ℓ| ≥ r + m``, inside the free space
    (``|ℓ| ≤ ‖p - c‖``): within ``b`` of the keep-out the robot's line of travel must
    clear it, which the step reaches by turning, also at rest.
    """
    p, _, phi = ctx.world(st)
    v = p - ctx.data(st)[0:2]
    c, s = st.ref[2], st.ref[3]  # heading θ = θ_d + φ
    normal = ca.vertcat(-(s * ca.cos(phi) + c * ca.sin(phi)), c * ca.cos(phi) - s * ca.sin(phi))
    line = ca.fabs(ca.dot(normal, v)) - keep_out
    dist = ca.sqrt(ca.dot(v, v) + 1e-12) - keep_out
    branch = LINE_OF_TRAVEL_SHELL * line > dist
    if band > 0:
        branch = ca.logic_or(branch, dist < band)
    return ca.if_else(branch, line, dist)


def _banded(ctx: TermContext, st: StageData, j: int, keep_out: float, band: float,
            tail: ca.SX, horizon: int) -> list[PathConstraint]:
    """``obstacle_j`` at stages 1..N-1 with the band, ``obstacle_j_tail`` (``tail``) at N."""
    out = []
    if horizon > 1:
        out.append(PathConstraint(f"obstacle_{j}", exact_obstacle(ctx, st, keep_out, band),
                                  lb=0.0, ub=np.inf, stages=tuple(range(1, horizon))))
    out.append(PathConstraint(f"obstacle_{j}_tail", tail, lb=0.0, ub=np.inf,
                              stages=(horizon,)))
    return out


def detour_targets(q: np.ndarray, centre: np.ndarray, keep_out: float, margin: float,
                   ramp: float) -> np.ndarray:
    r"""The detour's stage data ``(σ_k, b_k)``, ``(K + 1, 2)``: soft ``σ_k (b_k - t_y) ≥ 0``.

    Each closest approach of the reference to the centre within ``R = keep_out + margin``
    (a local minimum of the distance, at step ``m``, where the centre is ``e_m`` left of
    the reference) gets a lateral target on the other side, ``σ = sign(e_m)``:
    ``b_k = e_m - σ R β_k`` with the ramp ``β_k = clip(1 - (|s_k - s_m| - keep_out) /
    ramp, 0, 1)`` in the arc length ``s`` of the reference (1 within ``keep_out`` of the
    closest approach); at ``β = 1`` the plan is asked to be ``R`` from the centre, beyond
    the keep-out. Where no approach is near, ``σ = 0`` (the term is void).

    Args:
        q: Reference poses ``(K + 1, 3)``.
        centre: The centre at each step ``(K + 1, 2)`` (m).
        keep_out: ``radius + margin`` (m).
        margin: The obstacle's margin (m).
        ramp: Ramp length (m of reference path), > 0.

    Example:
        >>> q = np.column_stack([np.linspace(0, 1, 101), np.zeros(101), np.zeros(101)])
        >>> sb = detour_targets(q, np.tile([0.5, 0.015], (101, 1)), 0.045, 0.005, 0.2)
        >>> sb[50].round(3).tolist(), sb[0].tolist()
        ([1.0, -0.035], [0.0, 0.0])

    """
    seg = np.linalg.norm(np.diff(q[:, :2], axis=0), axis=1)
    s_arc = np.concatenate([[0.0], np.cumsum(seg)])
    d = np.asarray(centre) - q[:, :2]
    dist = np.linalg.norm(d, axis=1)
    lat = -np.sin(q[:, 2]) * d[:, 0] + np.cos(q[:, 2]) * d[:, 1]
    R = keep_out + margin
    prev, nxt = np.r_[np.inf, dist[:-1]], np.r_[dist[1:], np.inf]
    side, b, best = np.zeros(len(q)), np.zeros(len(q)), np.zeros(len(q))
    for m in np.flatnonzero((dist < R) & (dist <= prev) & (dist < nxt)):
        sg = 1.0 if lat[m] >= 0 else -1.0
        ramped = np.clip(1.0 - (np.abs(s_arc - s_arc[m]) - keep_out) / ramp, 0.0, 1.0)
        take = ramped > best
        best = np.where(take, ramped, best)
        side = np.where(take, sg, side)
        b = np.where(take, lat[m] - sg * R * ramped, b)
    return np.column_stack([side, b])
