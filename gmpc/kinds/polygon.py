"""Kind ``polygon``: a convex polygonal keep-out, moving with ``velocity``.

Spec form ``{"kind": "polygon", "vertices": [[x, y], ...], "margin": m}``: the vertices
at ``t = 0`` (m, world frame), convex, in either orientation. Its terms, measurements,
drawing and MuJoCo geom (a prism mesh) are those of every keep-out
(:class:`~gmpc.kinds.keepout.KeepOut`) on a :class:`~gmpc.kinds.shapes.Polygon`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gmpc.errors import ValidationError
from gmpc.kinds import values
from gmpc.kinds.keepout import KeepOut
from gmpc.kinds.obstacle import NORMALS
from gmpc.kinds.registry import Key, register
from gmpc.kinds.shapes import Polygon as PolygonShape
from gmpc.ocp import Soft

__all__ = ["PolygonKeepOut"]

_SOFT = "hard (false), true (exact L1 penalty) or {l1, l2}"


@register
@dataclass(frozen=True)
class PolygonKeepOut(KeepOut):
    """A convex polygon the robot keeps ``margin`` away from.

    Attributes:
        vertices: ``((x, y), ...)`` at ``t = 0`` (m, world frame), at least 3, convex,
            either orientation (stored as given).
        margin: Safety margin (m), >= 0.
        velocity: ``(v_x, v_y)`` (m/s); zero = static.
        soft: ``None`` (hard) or a :class:`~gmpc.ocp.Soft` penalty.
        normal: Convex formulations only: the supporting half-plane is taken at the
            boundary point nearest to the predicted position (``prediction``) or to
            the reference position (``reference``).
    """

    vertices: tuple[tuple[float, float], ...]
    margin: float = 0.0
    velocity: tuple[float, float] = (0.0, 0.0)
    soft: Soft | None = None
    normal: str = "prediction"
    kind = "polygon"
    anchor_key = "vertices"
    summary = "convex polygonal keep-out (vertices at t = 0, moving with velocity)"
    keys = (
        Key("vertices", values.points(3), "vertices [[x, y], ...] at t = 0 (m, world "
                                          "frame), convex, either orientation"),
        Key("margin", values.number(), "safety margin (m), >= 0", 0.0),
        Key("velocity", values.point(values.MAX_SPEED, "a velocity [v_x, v_y] in m/s"),
            "velocity [v_x, v_y] (m/s); zero = static", (0.0, 0.0)),
        Key("soft", values.soft, _SOFT, None),
        Key("normal", values.choice(NORMALS),
            "where the supporting half-plane is taken: prediction or reference",
            "prediction", needs=("linearized",)),
    )

    def validate(self) -> None:
        """The vertices must be a strictly convex polygon."""
        if PolygonShape.orient(self.vertices) is None:
            raise ValidationError("constraints.polygon.vertices",
                                  f"must be a convex polygon (no three vertices in a line, "
                                  f"no crossing edges), got {[list(v) for v in self.vertices]}")

    @property
    def origin(self) -> tuple[float, float]:
        """The mean of the vertices at ``t = 0`` (m): the shape's own origin."""
        c = np.mean(np.asarray(self.vertices), axis=0)
        return float(c[0]), float(c[1])

    @property
    def shape(self) -> PolygonShape:
        """The polygon about :attr:`origin`, counter-clockwise."""
        v = np.asarray(self.vertices) - np.asarray(self.origin)
        oriented = PolygonShape.orient(v)
        assert oriented is not None
        return PolygonShape(oriented)
