r"""Keep-outs: a convex shape (:mod:`gmpc.kinds.shapes`) placed at ``o(t) = centre + v t``.

:class:`KeepOut` is the base of every keep-out kind (``obstacle``, ``cbf``, ``polygon``,
``ellipse``). Every consumer asks it, never the kind: the plants' clearance and collision
count and the run tables (:meth:`KeepOut.clearance`), the controller's fallback and the
start check (:meth:`KeepOut.distance`), plots and animations (:meth:`KeepOut.patches`),
MuJoCo scenes (:meth:`KeepOut.mjcf`).

**Terms.** Its stage parameters are the offset ``o(t_k)``. An NLP formulation gets the
exact signed distance ``sd(p - o) ≥ m``. A convex formulation (GMPC) gets the supporting
half-plane of the shape at the point nearest to the guess's position ``p̄``
(:attr:`normal` ``prediction``) or to the reference position (``reference``):
``nᵀ(p̄ + P̄(x - x̃) - o) ≥ b + m``, affine in the state, inside the free space because
the shape is convex: one convex QP per step, as for circles.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from gmpc.errors import ValidationError
from gmpc.kinds.registry import Declaration
from gmpc.kinds.shapes import Shape, mjcf_numbers
from gmpc.kinds.terms import Layout, StageData, TermContext, keep_outs_of
from gmpc.ocp import PathConstraint, Soft
from gmpc.references import Reference

__all__ = ["KeepOut", "keep_outs_of", "clearance_now", "check_start", "stalled",
           "STALL_WINDOW_S", "STALL_PROGRESS", "STALL_ERROR", "STALL_NEAR", "STALL_MIN_S"]

#: Stall detection (:func:`stalled`): the window over which progress is compared (s),
STALL_WINDOW_S = 0.5
#: the fraction of the reference's progress below which the robot is not keeping up,
STALL_PROGRESS = 0.2
#: the position error (m) above which falling behind counts,
STALL_ERROR = 0.02
#: and the distance (m) to the nearest keep-out (with its margin) within which it counts;
STALL_NEAR = 0.1
#: a stall lasts at least this long (s): slowing down while going round is not one.
STALL_MIN_S = 1.0


class KeepOut(Declaration):
    """Base of the keep-out kinds: a convex :attr:`shape` at ``origin + velocity t``.

    Subclasses are frozen dataclasses with the fields ``margin`` (m), ``velocity``
    ``(2,)`` (m/s), ``soft`` and ``normal``, and define :attr:`shape` and :attr:`origin`.
    """

    is_keep_out = True
    needs = ("geometry",)
    #: The key a message about where it is names.
    anchor_key = "centre"
    margin: float
    velocity: tuple[float, float]
    soft: Soft | None
    normal: str

    @property
    def shape(self) -> Shape:
        """The shape in its own frame (origin at :attr:`origin`)."""
        raise NotImplementedError

    @property
    def origin(self) -> tuple[float, float]:
        """Where the shape's own origin is at ``t = 0`` (m, world frame)."""
        raise NotImplementedError

    @property
    def moving(self) -> bool:
        """Whether its velocity is non-zero."""
        return any(self.velocity)

    def offset_at(self, t: Any) -> np.ndarray:
        """The shape's origin ``(..., 2)`` at times ``t`` (s): ``origin + velocity t``."""
        t = np.asarray(t, dtype=float)
        return np.asarray(self.origin) + t[..., None] * np.asarray(self.velocity)

    # ------------------------------------------------------------------ measurements
    def clearance(self, xy: Any, t: Any) -> np.ndarray:
        """Signed distance (m) to the shape (without the margin), ``(T,)``; < 0 collides.

        Args:
            xy: Positions ``(T, 2)`` (m).
            t: Times ``(T,)`` (s).
        """
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return self.shape.signed_distance(xy - self.offset_at(np.asarray(t).reshape(-1)))

    def distance(self, xy: Any, t: Any) -> np.ndarray:
        """Signed distance (m) to the keep-out (the shape grown by the margin), ``(T,)``."""
        return self.clearance(xy, t) - self.margin

    def place(self) -> str:
        """Where it is, in words (messages)."""
        return (f"{self.kind} at {[round(v, 6) for v in self.origin]} (extent "
                f"{self.shape.extent:.6g} m + margin {self.margin:.6g} m)")

    def patches(self, **kwargs: Any) -> list[Any]:
        """Matplotlib patches: the shape and, with a margin, its grown outline (dashed).

        Returns:
            ``[shape patch, margin patch]`` (the second only with a margin), in the
            shape's own frame; add them to an axes with ``set_transform``
            (:meth:`place_patches`).
        """
        out = [self.shape.patch(0.0, **kwargs)]
        if self.margin > 0:
            out.append(self.shape.patch(self.margin, fill=False, ls="--", lw=0.7,
                                        color="0.3", zorder=kwargs.get("zorder", 2)))
        return out

    def place_patches(self, ax: Any, patches: Sequence[Any], t: float) -> None:
        """Move patches (from :meth:`patches`, already added to ``ax``) to time ``t``."""
        from matplotlib.transforms import Affine2D

        o = self.offset_at(t)
        for p in patches:
            p.set_transform(Affine2D().translate(float(o[0]), float(o[1])) + ax.transData)

    def mjcf(self, name: str, half_height: float) -> tuple[str, str]:
        """``(asset, geom)``: a MuJoCo asset (or ``""``) and the geom ``name`` at ``t = 0``.

        A static keep-out is a geom of the world body; a moving one the geom of a mocap
        body ``{name}`` with ``_body`` spliced in (``obstacle_body_j``), which the physics
        moves along ``origin + velocity t``.
        """
        asset, attrs = self.shape.mjcf(name, half_height)
        geom = (f'<geom name="{name}" {attrs} rgba=".75 .35 .2 1" contype="0" '
                f'conaffinity="1" condim="3"')
        pos = mjcf_numbers(*self.origin, half_height)
        if self.moving:
            body = name.replace("obstacle_", "obstacle_body_", 1)
            return asset, f'<body name="{body}" mocap="true" pos="{pos}">{geom}/></body>'
        return asset, f'{geom} pos="{pos}"/>'

    # ------------------------------------------------------------------ stage data, terms
    def param_width(self, layout: Layout) -> int:
        """``[o_x, o_y]`` per stage: the shape's origin at the stage's time."""
        return 2

    def params(self, reference: Reference, t: np.ndarray, layout: Layout) -> np.ndarray:
        """The origin at each step's time."""
        return self.offset_at(t)

    def barrier(self, ctx: TermContext, st: StageData) -> ca.SX:
        """``h = sd(p - o) - m`` (exact) or its supporting half-plane about ``x̄`` (affine)."""
        p, _, _ = ctx.world(st)
        o = ctx.data(st)[0:2]
        if not ctx.layout.linearize:
            return self.shape.sd_expr(p - o) - self.margin
        assert st.xbar is not None
        at = st.ref[:2] if self.normal == "reference" else ca.substitute(p, ctx.x, st.xbar)
        n, b = self.shape.support_expr(at - o)
        return ca.dot(n, ctx.linear(p, st) - o) - b - self.margin

    def terms(self, ctx: TermContext) -> list[Any]:
        """``obstacle_j``: :meth:`barrier` ``≥ 0`` at every stage."""
        return [PathConstraint(f"obstacle_{ctx.keep_out_index}", self.barrier(ctx, ctx.stage),
                               lb=0.0, ub=np.inf, soft=self.soft)]


def clearance_now(pose: np.ndarray, t: float, keep_outs: Sequence[Any]) -> np.ndarray:
    """Clearance (m) of a pose ``(3, 3)`` to each keep-out at time ``t``, ``(M,)``.

    Negative is a collision; what the plants report after every step.
    """
    xy = np.asarray(pose, dtype=float)[:2, 2][None, :]
    return np.array([float(o.clearance(xy, [t])[0]) for o in keep_outs])


def check_start(decls: Sequence[Any], xy: Any, t: float = 0.0) -> None:
    """Raise if the start position ``xy`` (m) is inside a keep-out (with its margin)."""
    for i, d in enumerate(decls):
        if getattr(d, "is_keep_out", False):
            c = float(d.distance(np.asarray([xy], dtype=float), [t])[0])
            if c < 0:
                raise ValidationError(
                    f"constraints[{i}].{d.anchor_key}", f"{d.place()} overlaps the start "
                    f"position {list(map(float, xy))} by {-c:.4g} m; move the obstacle or "
                    f"the start")


def stalled(keep_outs: Sequence[Any], t: Any, pose: Any, pose_ref: Any) -> np.ndarray:
    """Steps ``(T,)`` at which the robot is stalled in front of a keep-out.

    A step ``k`` is stalled when, over the last :data:`STALL_WINDOW_S`, the reference
    moved (more than 1 mm/s on average) but the robot covered less than
    :data:`STALL_PROGRESS` of the reference's distance, its position error exceeds
    :data:`STALL_ERROR`, and it is within :data:`STALL_NEAR` of a keep-out (with its
    margin), for at least :data:`STALL_MIN_S` in a row: the deadlock of a plan that
    stops in front of an obstacle on its path (measured: GMPC's half-planes with normals
    from the prediction at N = 30 on the obstacles circle, 153 of 600 steps; passing
    runs, 0).

    Args:
        keep_outs: The keep-outs.
        t: Times ``(T,)`` (s).
        pose: Measured ``(x, y, θ)`` ``(T, 3)``.
        pose_ref: Reference ``(T, 3)``.
    """
    t = np.asarray(t, dtype=float)
    pose, ref = np.asarray(pose, dtype=float), np.asarray(pose_ref, dtype=float)
    T = len(t)
    out = np.zeros(T, dtype=bool)
    if not keep_outs or T < 2:
        return out
    dt = float(t[1] - t[0])
    W = max(1, int(round(STALL_WINDOW_S / dt)))
    if T <= W:
        return out
    moved = np.hypot(*(pose[W:, :2] - pose[:-W, :2]).T)
    ref_moved = np.hypot(*(ref[W:, :2] - ref[:-W, :2]).T)
    e_p = np.hypot(*(pose[W:, :2] - ref[W:, :2]).T)
    near = np.min(np.column_stack([o.distance(pose[W:, :2], t[W:]) for o in keep_outs]),
                  axis=1)
    out[W:] = ((ref_moved > 1e-3 * W * dt) & (moved < STALL_PROGRESS * ref_moved)
               & (e_p > STALL_ERROR) & (near < STALL_NEAR))
    edges = np.diff(np.r_[0, out.astype(int), 0])
    for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        if (b - a) * dt < STALL_MIN_S - 1e-9:
            out[a:b] = False
    return out
