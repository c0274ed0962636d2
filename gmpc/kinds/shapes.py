r"""Keep-out shapes: signed distance, its gradient, the supporting half-plane, drawing, MuJoCo.

A shape lives in its own frame (its origin at the keep-out's centre); a keep-out places it
at ``o(t) = centre + velocity t`` (:mod:`gmpc.kinds.keepout`). Every shape answers:

* ``signed_distance(q)`` — exact, ``< 0`` inside (m), numpy, and ``sd_expr(q)`` the same
  as a CasADi expression (what the NMPCs constrain);
* ``closest(q)`` — the nearest boundary point, and ``gradient(q)`` the unit outward
  normal there;
* ``support_expr(q)`` — the supporting half-plane ``nᵀ p ≤ b`` of the shape at the
  boundary point nearest to ``q`` (symbolic): the shape lies in it, so
  ``nᵀ p ≥ b + m`` keeps ``p`` at least ``m`` away. GMPC's convex QP takes this
  half-plane, about its guess, each step;
* ``boundary(n, grow)`` — ``n`` points of the boundary grown by ``grow`` (m), for
  patches and outlines; ``patch(grow)`` a matplotlib patch;
* ``mjcf(name, half_height)`` — the MuJoCo asset (or ``""``) and geom attributes.

Shapes are convex (a polygon of either orientation is stored counter-clockwise), so the
supporting half-plane at any point is inside the free space.

Example:
    >>> sq = Polygon(((-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)))
    >>> sq.signed_distance(np.array([[3.0, 0.0], [0.0, 0.5], [2.0, 2.0]])).round(4).tolist()
    [2.0, -0.5, 1.4142]
    >>> Ellipse(2.0, 1.0).signed_distance(np.array([[3.0, 0.0], [0.0, 0.0]])).tolist()
    [1.0, -1.0]

"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from gmpc.lie._ops import CASADI, NUMPY

__all__ = ["Shape", "Circle", "Polygon", "Ellipse", "ELLIPSE_NEWTON_STEPS", "mjcf_numbers"]

#: Newton steps of the nearest point on an ellipse (symbolic; numpy takes 3 times as many):
#: from the scaled-angle guess, 8 steps reach 1e-12 m for axes ratios up to 5 (tests).
ELLIPSE_NEWTON_STEPS = 8


def mjcf_numbers(*values: float) -> str:
    """Numbers for MJCF text: 15 decimals, the shortest repr that reads back."""
    return " ".join(repr(round(float(v), 15)) for v in values)


class Shape(ABC):
    """A convex keep-out shape in its own frame (see the module docstring)."""

    @abstractmethod
    def signed_distance(self, q: np.ndarray) -> np.ndarray:
        """Signed distance (m) of points ``(T, 2)`` (own frame), ``(T,)``; < 0 inside."""

    @abstractmethod
    def closest(self, q: np.ndarray) -> np.ndarray:
        """The nearest boundary point ``(T, 2)`` to each point ``(T, 2)``."""

    @abstractmethod
    def normal_at(self, b: np.ndarray) -> np.ndarray:
        """Unit outward normals ``(T, 2)`` at boundary points ``(T, 2)``."""

    def gradient(self, q: np.ndarray) -> np.ndarray:
        """Gradient of the signed distance ``(T, 2)``.

        The outward normal at the nearest boundary point (exact for a convex shape,
        outside and inside).
        """
        return self.normal_at(self.closest(q))

    @abstractmethod
    def sd_expr(self, q: ca.SX) -> ca.SX:
        """Signed distance of a symbolic point ``q (2)`` (own frame)."""

    @abstractmethod
    def support_expr(self, q: ca.SX) -> tuple[ca.SX, ca.SX]:
        """``(n (2), b)``: the supporting half-plane ``nᵀ p ≤ b`` nearest to ``q``.

        Taken at the boundary point nearest to ``q`` (own frame); the shape lies in it.
        """

    @abstractmethod
    def boundary(self, n: int = 128, grow: float = 0.0) -> np.ndarray:
        """``(n, 2)`` points round the boundary grown by ``grow`` >= 0 (m), counter-clockwise."""

    @property
    @abstractmethod
    def extent(self) -> float:
        """Radius of the smallest origin-centred disc holding the shape (m)."""

    def patch(self, grow: float = 0.0, **kwargs: Any) -> Any:
        """A matplotlib patch of the (grown) shape in its own frame (placed by a transform)."""
        from matplotlib.patches import Polygon as MplPolygon

        return MplPolygon(self.boundary(256, grow), closed=True, **kwargs)

    @abstractmethod
    def mjcf(self, name: str, half_height: float) -> tuple[str, str]:
        """``(asset, geom attributes)`` of the shape in MuJoCo.

        A MuJoCo asset element (or ``""``) and the ``type``/``size``/... attributes of
        the geom (own frame, no ``pos``).
        """


@dataclass(frozen=True)
class Circle(Shape):
    """A disc of ``radius`` (m) about the origin."""

    radius: float

    def signed_distance(self, q: np.ndarray) -> np.ndarray:  # noqa: D102
        q = np.asarray(q, dtype=float).reshape(-1, 2)
        return np.hypot(q[:, 0], q[:, 1]) - self.radius

    def closest(self, q: np.ndarray) -> np.ndarray:  # noqa: D102
        return self.radius * self.normal_at(q)

    def normal_at(self, b: np.ndarray) -> np.ndarray:  # noqa: D102
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        r = np.hypot(b[:, 0], b[:, 1])[:, None]
        return np.where(r > 0, b / np.where(r > 0, r, 1.0), np.array([[1.0, 0.0]]))

    def sd_expr(self, q: ca.SX) -> ca.SX:  # noqa: D102
        return ca.sqrt(ca.dot(q, q) + 1e-12) - self.radius

    def support_expr(self, q: ca.SX) -> tuple[ca.SX, ca.SX]:  # noqa: D102
        r = ca.sqrt(ca.dot(q, q))
        n = ca.if_else(r > 1e-9, q / ca.fmax(r, 1e-9), ca.vertcat(1.0, 0.0))
        return n, ca.SX(self.radius)

    def boundary(self, n: int = 128, grow: float = 0.0) -> np.ndarray:  # noqa: D102
        a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        return (self.radius + grow) * np.column_stack([np.cos(a), np.sin(a)])

    @property
    def extent(self) -> float:  # noqa: D102
        return self.radius

    def patch(self, grow: float = 0.0, **kwargs: Any) -> Any:  # noqa: D102
        from matplotlib.patches import Circle as MplCircle

        return MplCircle((0.0, 0.0), self.radius + grow, **kwargs)

    def mjcf(self, name: str, half_height: float) -> tuple[str, str]:  # noqa: D102
        return "", f'type="cylinder" size="{mjcf_numbers(self.radius, half_height)}"'


@dataclass(frozen=True)
class Polygon(Shape):
    """A convex polygon, vertices ``(n, 2)`` (m, own frame) counter-clockwise.

    :meth:`from_vertices` checks convexity and orients them.
    """

    vertices: tuple[tuple[float, float], ...]

    @staticmethod
    def orient(vertices: Any) -> tuple[tuple[float, float], ...] | None:
        """The vertices counter-clockwise, or ``None`` if not a strictly convex polygon.

        Strictly convex: no three in a line, no self-crossing, non-zero area.
        """
        v = np.asarray(vertices, dtype=float).reshape(-1, 2)
        e = np.roll(v, -1, axis=0) - v
        cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
        scale = max(float(np.max(np.abs(v - v.mean(axis=0)))), 1e-300) ** 2
        if np.all(cross > 1e-12 * scale):
            pass
        elif np.all(cross < -1e-12 * scale):
            v = v[::-1]
        else:
            return None
        ang = np.arctan2(*(np.roll(v, -1, axis=0) - v).T[::-1])
        turn = np.mod(np.diff(np.r_[ang, ang[0]]), 2 * np.pi)
        if not math.isclose(float(turn.sum()), 2 * np.pi, rel_tol=1e-9):
            return None  # a star: every turn left, winding twice
        return tuple((float(x), float(y)) for x, y in v)

    @property
    def _edges(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        a = np.asarray(self.vertices)
        e = np.roll(a, -1, axis=0) - a
        n = np.column_stack([e[:, 1], -e[:, 0]]) / np.hypot(e[:, 0], e[:, 1])[:, None]
        return a, e, n

    def _faces(self, q: np.ndarray) -> np.ndarray:
        a, _, n = self._edges
        return np.einsum("jk,tjk->tj", n, q[:, None, :] - a[None])

    def _segments(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, e, _ = self._edges
        s = np.clip(np.einsum("jk,tjk->tj", e, q[:, None, :] - a[None])
                    / np.sum(e * e, axis=1), 0.0, 1.0)
        c = a[None] + s[..., None] * e[None]  # (T, n, 2) nearest point of each edge
        return c, np.hypot(*(q[:, None, :] - c).transpose(2, 0, 1))

    def signed_distance(self, q: np.ndarray) -> np.ndarray:  # noqa: D102
        q = np.asarray(q, dtype=float).reshape(-1, 2)
        face = self._faces(q).max(axis=1)
        _, d = self._segments(q)
        return np.where(face > 0, d.min(axis=1), face)

    def closest(self, q: np.ndarray) -> np.ndarray:  # noqa: D102
        q = np.asarray(q, dtype=float).reshape(-1, 2)
        c, d = self._segments(q)
        return c[np.arange(len(q)), d.argmin(axis=1)]

    def normal_at(self, b: np.ndarray) -> np.ndarray:  # noqa: D102
        # at a boundary point: the normal of the face it lies on (a vertex: its bisector)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        _, _, n = self._edges
        face = self._faces(b)
        on = np.abs(face - face.max(axis=1, keepdims=True)) <= 1e-12 * (1 + self.extent)
        m = np.einsum("tj,jk->tk", on.astype(float), n)
        return m / np.hypot(m[:, 0], m[:, 1])[:, None]

    def gradient(self, q: np.ndarray) -> np.ndarray:  # noqa: D102
        q = np.asarray(q, dtype=float).reshape(-1, 2)
        c = self.closest(q)
        d = q - c
        r = np.hypot(d[:, 0], d[:, 1])[:, None]
        inside = (self._faces(q).max(axis=1) <= 0)[:, None]
        return np.where(inside | (r <= 1e-12), self.normal_at(c), d / np.where(r > 0, r, 1.0))

    def sd_expr(self, q: ca.SX) -> ca.SX:  # noqa: D102
        a, e, n = self._edges
        face, dist = [], []
        for j in range(len(a)):
            w = q - a[j]
            face.append(ca.dot(ca.DM(n[j]), w))
            s = ca.fmin(ca.fmax(ca.dot(ca.DM(e[j]), w) / float(e[j] @ e[j]), 0.0), 1.0)
            r = w - s * ca.DM(e[j])
            dist.append(ca.sqrt(ca.dot(r, r) + 1e-12))
        return ca.if_else(ca.mmax(ca.vertcat(*face)) > 0, ca.mmin(ca.vertcat(*dist)),
                          ca.mmax(ca.vertcat(*face)))

    def support_expr(self, q: ca.SX) -> tuple[ca.SX, ca.SX]:  # noqa: D102
        a, e, n = self._edges
        best_d: Any = None
        best_face: Any = None
        n_out: Any = None
        b_out: Any = None
        n_in: Any = None
        b_in: Any = None
        for j in range(len(a)):
            w = q - a[j]
            f = ca.dot(ca.DM(n[j]), w)
            s = ca.fmin(ca.fmax(ca.dot(ca.DM(e[j]), w) / float(e[j] @ e[j]), 0.0), 1.0)
            c = ca.DM(a[j]) + s * ca.DM(e[j])
            r = q - c
            d = ca.sqrt(ca.dot(r, r))
            # outside: the normal from the nearest point (the face's own on the face)
            nj = ca.if_else(d > 1e-9, r / ca.fmax(d, 1e-9), ca.DM(n[j]))
            bj = ca.dot(nj, c)
            if best_d is None:
                best_d, n_out, b_out = d, nj, bj
                best_face, n_in, b_in = f, ca.DM(n[j]), float(n[j] @ a[j])
            else:
                closer = d < best_d
                n_out = ca.if_else(closer, nj, n_out)
                b_out = ca.if_else(closer, bj, b_out)
                best_d = ca.fmin(d, best_d)
                higher = f > best_face
                n_in = ca.if_else(higher, ca.DM(n[j]), n_in)
                b_in = ca.if_else(higher, float(n[j] @ a[j]), b_in)
                best_face = ca.fmax(f, best_face)
        outside = best_face > 0
        return ca.if_else(outside, n_out, n_in), ca.if_else(outside, b_out, b_in)

    def boundary(self, n: int = 128, grow: float = 0.0) -> np.ndarray:  # noqa: D102
        a, _, nn = self._edges
        if grow <= 0:
            return a.copy()
        out = []
        per = max(2, n // len(a))
        for j in range(len(a)):  # each vertex: an arc from the previous face's normal
            n0, n1 = nn[j - 1], nn[j]
            t0, t1 = math.atan2(n0[1], n0[0]), math.atan2(n1[1], n1[0])
            t1 = t0 + (t1 - t0) % (2 * np.pi)
            for t in np.linspace(t0, t1, per):
                out.append(a[j] + grow * np.array([math.cos(t), math.sin(t)]))
        return np.asarray(out)

    @property
    def extent(self) -> float:  # noqa: D102
        return float(np.max(np.hypot(*np.asarray(self.vertices).T)))

    def mjcf(self, name: str, half_height: float) -> tuple[str, str]:  # noqa: D102
        pts = [mjcf_numbers(x, y, z) for z in (-half_height, half_height) for x, y in self.vertices]
        return (f'<mesh name="{name}_mesh" vertex="{" ".join(pts)}"/>',
                f'type="mesh" mesh="{name}_mesh"')


@dataclass(frozen=True)
class Ellipse(Shape):
    """An ellipse: semi-axes ``a``, ``b`` (m) along its x, y, turned by ``angle`` (rad)."""

    a: float
    b: float
    angle: float = 0.0

    def _local(self, q: np.ndarray) -> np.ndarray:
        c, s = math.cos(self.angle), math.sin(self.angle)
        q = np.asarray(q, dtype=float).reshape(-1, 2)
        return np.column_stack([c * q[:, 0] + s * q[:, 1], -s * q[:, 0] + c * q[:, 1]])

    def _world(self, u: np.ndarray) -> np.ndarray:
        c, s = math.cos(self.angle), math.sin(self.angle)
        return np.column_stack([c * u[:, 0] - s * u[:, 1], s * u[:, 0] + c * u[:, 1]])

    def _angle(self, x: Any, y: Any, steps: int, ops: Any) -> Any:
        """:meth:`_newton` from the scaled angle and from ``π/2``: the nearer of the two.

        Inside, near the long axis, the scaled-angle start can end on the far stationary
        point (the centre's nearest points are the ends of the short axis).
        """
        t0 = self._newton(x, y, ops.atan2(self.a * y, self.b * x), steps, ops)
        t1 = self._newton(x, y, 0.0 * x + math.pi / 2, steps, ops)

        def d2(t: Any) -> Any:
            return (self.a * ops.cos(t) - x) ** 2 + (self.b * ops.sin(t) - y) ** 2

        return ops.where(d2(t1) < d2(t0), t1, t0)

    def _newton(self, x: Any, y: Any, t: Any, steps: int, ops: Any) -> Any:
        """Newton steps from ``t`` towards the point of ``[0, π/2]`` nearest to ``(x, y) >= 0``.

        Newton steps on the stationarity of ``‖(a cos t, b sin t) - (x, y)‖²``.
        """
        a, b = self.a, self.b
        for _ in range(steps):
            ct, st = ops.cos(t), ops.sin(t)
            f = (a * a - b * b) * st * ct - a * x * st + b * y * ct
            df = (a * a - b * b) * (ct * ct - st * st) - a * x * ct - b * y * st
            t = ops.clip(t - f / ops.fmin(df, -1e-12 * (a * a + b * b)), 0.0, math.pi / 2)
        return t

    def _nearest_local(self, u: np.ndarray) -> np.ndarray:
        t = self._angle(np.abs(u[:, 0]), np.abs(u[:, 1]), 3 * ELLIPSE_NEWTON_STEPS, NUMPY)
        return np.column_stack([np.where(u[:, 0] < 0, -1.0, 1.0) * self.a * np.cos(t),
                                np.where(u[:, 1] < 0, -1.0, 1.0) * self.b * np.sin(t)])

    def signed_distance(self, q: np.ndarray) -> np.ndarray:  # noqa: D102
        u = self._local(q)
        c = self._nearest_local(u)
        inside = (u[:, 0] / self.a) ** 2 + (u[:, 1] / self.b) ** 2 < 1.0
        d = np.hypot(u[:, 0] - c[:, 0], u[:, 1] - c[:, 1])
        return np.where(inside, -d, d)

    def closest(self, q: np.ndarray) -> np.ndarray:  # noqa: D102
        return self._world(self._nearest_local(self._local(q)))

    def normal_at(self, b: np.ndarray) -> np.ndarray:  # noqa: D102
        u = self._local(b)
        m = np.column_stack([u[:, 0] / self.a ** 2, u[:, 1] / self.b ** 2])
        return self._world(m / np.hypot(m[:, 0], m[:, 1])[:, None])

    def _nearest_expr(self, q: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        c, s = math.cos(self.angle), math.sin(self.angle)
        ux, uy = c * q[0] + s * q[1], -s * q[0] + c * q[1]
        t = self._angle(ca.fabs(ux), ca.fabs(uy), ELLIPSE_NEWTON_STEPS, CASADI)
        sx = ca.if_else(ux < 0, -1.0, 1.0)
        sy = ca.if_else(uy < 0, -1.0, 1.0)
        return ux, uy, sx * self.a * ca.cos(t), sy * self.b * ca.sin(t)

    def sd_expr(self, q: ca.SX) -> ca.SX:  # noqa: D102
        ux, uy, cx, cy = self._nearest_expr(q)
        d = ca.sqrt((ux - cx) ** 2 + (uy - cy) ** 2 + 1e-12)
        inside = (ux / self.a) ** 2 + (uy / self.b) ** 2 < 1.0
        return ca.if_else(inside, -d, d)

    def support_expr(self, q: ca.SX) -> tuple[ca.SX, ca.SX]:  # noqa: D102
        _, _, cx, cy = self._nearest_expr(q)
        mx, my = cx / self.a ** 2, cy / self.b ** 2
        r = ca.sqrt(mx * mx + my * my)
        nx, ny = mx / r, my / r
        c, s = math.cos(self.angle), math.sin(self.angle)
        n = ca.vertcat(c * nx - s * ny, s * nx + c * ny)
        return n, nx * cx + ny * cy  # nᵀ(R c) = (Rᵀn)ᵀ c

    def boundary(self, n: int = 128, grow: float = 0.0) -> np.ndarray:  # noqa: D102
        t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        u = np.column_stack([self.a * np.cos(t), self.b * np.sin(t)])
        p = self._world(u)
        return p + grow * self.normal_at(p) if grow > 0 else p

    @property
    def extent(self) -> float:  # noqa: D102
        return max(self.a, self.b)

    def patch(self, grow: float = 0.0, **kwargs: Any) -> Any:  # noqa: D102
        if grow > 0:
            return super().patch(grow, **kwargs)
        from matplotlib.patches import Ellipse as MplEllipse

        return MplEllipse((0.0, 0.0), 2 * self.a, 2 * self.b, angle=math.degrees(self.angle),
                          **kwargs)

    def mjcf(self, name: str, half_height: float) -> tuple[str, str]:  # noqa: D102
        h = 0.5 * self.angle
        return "", (f'type="ellipsoid" size="{mjcf_numbers(self.a, self.b, half_height)}" '
                    f'quat="{mjcf_numbers(math.cos(h), 0.0, 0.0, math.sin(h))}"')
