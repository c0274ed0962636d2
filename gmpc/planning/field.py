"""The planning field: static keep-outs (:mod:`gmpc.kinds`), a rectangle, the robot's radius.

A pose is *free* when its position is inside :attr:`Field.bounds` and at least
``robot_radius`` away from every keep-out grown by its margin: ``KeepOut.distance(p) ≥
robot_radius``, the keep-outs' own signed distance (the geometry is never written twice).
The obstacles are given as the same tables as keep-out constraints (``kind = "obstacle"``,
``"polygon"``, ``"ellipse"``, ...), parsed by :func:`gmpc.kinds.parse`.

Example:
    >>> f = Field.from_tables([{"kind": "obstacle", "centre": [1.0, 0.0], "radius": 0.2,
    ...                         "margin": 0.05}], bounds=(-1, 3, -1, 1), robot_radius=0.1)
    >>> [round(float(c), 6) for c in f.clearance([[0.0, 0.0], [1.0, 0.3]])]
    [0.65, -0.05]

"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gmpc.errors import ValidationError, check_finite
from gmpc.kinds import keep_outs_of, parse
from gmpc.kinds.keepout import KeepOut
from gmpc.robots import Robot

__all__ = ["Field", "FreeGrid", "footprint_radius", "default_bounds", "BOUNDS_PAD",
           "GRID_STEP", "MAX_GRID_NODES"]

#: Padding (m) of the default bounds round the start, the goal and every keep-out.
BOUNDS_PAD = 0.5
#: Spacing (m) of the free-space grid the planner looks states up in (:class:`FreeGrid`).
GRID_STEP = 0.004
#: Most grid nodes (the spacing grows for larger bounds).
MAX_GRID_NODES = 4_000_000


@dataclass(frozen=True)
class FreeGrid:
    """Which grid nodes are free, for a constant-time, conservative test of a position.

    A node counts as free when its clearance (:meth:`Field.clearance`, exact) is at least
    ``buffer + h/√2``: a signed distance changes by at most the distance moved and every
    position is within ``h/√2`` of its nearest node, so a position whose nearest node is
    free clears the keep-outs by ``buffer`` (never optimistic; pessimistic by at most
    ``h√2``).

    Attributes:
        free: ``(nx, ny)`` booleans, node ``(i, j)`` at ``(x0 + i h, y0 + j h)``.
        x0: x of node 0 (m).
        y0: y of node 0 (m).
        h: Spacing (m).
    """

    free: np.ndarray
    x0: float
    y0: float
    h: float


def footprint_radius(robot: Robot) -> float:
    """Radius (m) of the disc round the robot's footprint: half its length-width diagonal."""
    return 0.5 * math.hypot(robot.size[0], robot.size[1])


def default_bounds(points: Sequence[Sequence[float]], keep_outs: Sequence[KeepOut],
                   pad: float = BOUNDS_PAD) -> tuple[float, float, float, float]:
    """``(x_min, x_max, y_min, y_max)`` (m) holding ``points`` and the keep-outs, padded."""
    xy = [np.asarray(p, dtype=float)[:2] for p in points]
    for k in keep_outs:
        r = k.shape.extent + k.margin
        xy += [np.asarray(k.origin) - r, np.asarray(k.origin) + r]
    a = np.array(xy)
    lo, hi = a.min(axis=0) - pad, a.max(axis=0) + pad
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


@dataclass(frozen=True)
class Field:
    """Static keep-outs in a rectangle, for a robot of radius ``robot_radius``.

    Attributes:
        keep_outs: The keep-outs (static: zero velocity).
        bounds: ``(x_min, x_max, y_min, y_max)`` (m) the robot's position stays in.
        robot_radius: Radius (m) of the robot's footprint disc, >= 0; a pose is free
            when each keep-out (with its margin) is at least this far.

    Raises:
        ValidationError: A moving keep-out, bounds that are not finite or empty, a
            negative radius.
    """

    keep_outs: tuple[KeepOut, ...]
    bounds: tuple[float, float, float, float]
    robot_radius: float = 0.0

    def __post_init__(self) -> None:
        b = check_finite("bounds", self.bounds)
        if b.shape != (4,) or not (b[0] < b[1] and b[2] < b[3]):
            raise ValidationError("bounds", f"expected XMIN,XMAX,YMIN,YMAX with XMIN < XMAX "
                                            f"and YMIN < YMAX, got {self.bounds!r}")
        r = float(check_finite("robot_radius", self.robot_radius))
        if r < 0:
            raise ValidationError("robot_radius", f"must be >= 0 (m), got {r!r}")
        for i, k in enumerate(self.keep_outs):
            if k.moving:
                raise ValidationError(f"obstacles[{i}].velocity", f"{k.place()} moves; the "
                                                                  "planner takes static "
                                                                  "keep-outs only (velocity = "
                                                                  "[0, 0])")
        object.__setattr__(self, "bounds", tuple(float(v) for v in b))
        object.__setattr__(self, "robot_radius", r)
        # a disc per keep-out (extent + margin) outside which it needs no exact distance
        object.__setattr__(self, "_discs", tuple(
            (float(k.origin[0]), float(k.origin[1]), k.shape.extent + k.margin)
            for k in self.keep_outs))

    @classmethod
    def from_tables(cls, tables: Any, bounds: Sequence[float], robot_radius: float = 0.0,
                    field: str = "obstacles") -> Field:
        """A field from keep-out tables or declarations (as a spec's ``constraints``).

        Raises:
            ValidationError: A bad table (naming ``field[i]``), or a declaration that is
                not a keep-out.
        """
        decls = parse(tables, field=field)
        for i, d in enumerate(decls):
            if not getattr(d, "is_keep_out", False):
                raise ValidationError(f"{field}[{i}].kind", f"{d.kind!r} is not a keep-out; "
                                                            "allowed: obstacle, cbf, polygon, "
                                                            "ellipse")
        return cls(tuple(keep_outs_of(decls)), tuple(bounds), robot_radius)  # type: ignore[arg-type]

    def clearance(self, xy: Any) -> np.ndarray:
        """Free distance (m) of positions ``(T, 2)``, ``(T,)``; ``< 0`` is not free.

        The smallest keep-out distance (with margins) minus the robot's radius; ``inf``
        without keep-outs.
        """
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if not self.keep_outs:
            return np.full(len(xy), np.inf)
        t = np.zeros(len(xy))
        d = np.min(np.column_stack([k.distance(xy, t) for k in self.keep_outs]), axis=1)
        return d - self.robot_radius

    def inside_bounds(self, x: float, y: float) -> bool:
        """Whether a position (m) is inside :attr:`bounds` (edges included)."""
        b = self.bounds
        return b[0] <= x <= b[1] and b[2] <= y <= b[3]

    def grid(self, buffer: float = 0.0, h: float = GRID_STEP) -> FreeGrid:
        """The :class:`FreeGrid` of the bounds at spacing ``h`` (m), clearing by ``buffer`` (m).

        The spacing is coarser when the bounds would need more than
        :data:`MAX_GRID_NODES` nodes.
        """
        x_min, x_max, y_min, y_max = self.bounds
        h = max(h, math.sqrt((x_max - x_min) * (y_max - y_min) / MAX_GRID_NODES))
        xs = np.arange(x_min, x_max + h, h)
        ys = np.arange(y_min, y_max + h, h)
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        need = self.robot_radius + buffer + h / math.sqrt(2.0)
        free = np.ones(X.shape, dtype=bool)
        for k, (cx, cy, r) in zip(self.keep_outs, self._discs, strict=True):  # type: ignore[attr-defined]
            # outside the keep-out's disc (extent + margin) by `need`, a node is clear of it
            near = np.hypot(X - cx, Y - cy) - r < need
            if near.any():
                xy = np.column_stack([X[near], Y[near]])
                free[near] &= k.distance(xy, np.zeros(len(xy))) >= need
        return FreeGrid(free, float(xs[0]), float(ys[0]), float(h))

    def check_pose(self, field: str, xy: Any) -> None:
        """Raise if a position is outside the bounds or not free (``start``, ``goal``)."""
        x, y = float(xy[0]), float(xy[1])
        if not self.inside_bounds(x, y):
            raise ValidationError("bounds", f"{list(self.bounds)} (XMIN,XMAX,YMIN,YMAX) "
                                            f"exclude the {field} ({x:.6g}, {y:.6g}); widen "
                                            "them")
        for i, k in enumerate(self.keep_outs):
            d = float(k.distance(np.array([[x, y]]), [0.0])[0]) - self.robot_radius
            if d < 0:
                raise ValidationError(field, f"({x:.6g}, {y:.6g}) is inside obstacles[{i}], "
                                             f"{k.place()}, by {-d:.4g} m (robot radius "
                                             f"{self.robot_radius:.4g} m included)")
