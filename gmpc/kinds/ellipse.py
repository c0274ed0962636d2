"""Kind ``ellipse``: an elliptical keep-out, moving with ``velocity``.

Spec form ``{"kind": "ellipse", "centre": [x, y], "axes": [a, b], "angle": rad,
"margin": m}``: semi-axes ``a``, ``b`` (m) along the ellipse's own axes, turned by
``angle`` from the world x axis. Its terms, measurements, drawing and MuJoCo geom (an
ellipsoid) are those of every keep-out (:class:`~gmpc.kinds.keepout.KeepOut`) on an
:class:`~gmpc.kinds.shapes.Ellipse`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gmpc.errors import ValidationError
from gmpc.kinds import values
from gmpc.kinds.keepout import KeepOut
from gmpc.kinds.obstacle import NORMALS
from gmpc.kinds.registry import Key, register
from gmpc.kinds.shapes import Ellipse as EllipseShape
from gmpc.ocp import Soft

__all__ = ["EllipseKeepOut"]

_SOFT = "hard (false), true (exact L1 penalty) or {l1, l2}"


@register
@dataclass(frozen=True)
class EllipseKeepOut(KeepOut):
    """An ellipse the robot keeps ``margin`` away from.

    Attributes:
        centre: ``(x, y)`` at ``t = 0`` (m, world frame).
        axes: Semi-axes ``(a, b)`` (m), > 0.
        angle: Angle of the ``a`` axis from the world x axis (rad).
        margin: Safety margin (m), >= 0.
        velocity: ``(v_x, v_y)`` (m/s); zero = static.
        soft: ``None`` (hard) or a :class:`~gmpc.ocp.Soft` penalty.
        normal: Convex formulations only: as for :class:`~gmpc.kinds.polygon.PolygonKeepOut`.
    """

    centre: tuple[float, float]
    axes: tuple[float, float]
    angle: float = 0.0
    margin: float = 0.0
    velocity: tuple[float, float] = (0.0, 0.0)
    soft: Soft | None = None
    normal: str = "prediction"
    kind = "ellipse"
    summary = "elliptical keep-out (centre, semi-axes, angle; moving with velocity)"
    keys = (
        Key("centre", values.point(what="the centre [x, y] at t = 0 (m, world frame)"),
            "centre [x, y] at t = 0 (m, world frame)"),
        Key("axes", values.pair(strict=True, what="the semi-axes [a, b] in m"),
            "semi-axes [a, b] (m), > 0"),
        Key("angle", values.number(low=-8 * math.pi, high=8 * math.pi),
            "angle of the a axis from the world x axis (rad)", 0.0),
        Key("margin", values.number(), "safety margin (m), >= 0", 0.0),
        Key("velocity", values.point(values.MAX_SPEED, "a velocity [v_x, v_y] in m/s"),
            "velocity [v_x, v_y] of the centre (m/s); zero = static", (0.0, 0.0)),
        Key("soft", values.soft, _SOFT, None),
        Key("normal", values.choice(NORMALS),
            "where the supporting half-plane is taken: prediction or reference",
            "prediction", needs=("linearized",)),
    )

    def validate(self) -> None:
        """Finite axes (``inf`` is refused)."""
        if not all(math.isfinite(a) and a <= values.MAX_COORDINATE for a in self.axes):
            raise ValidationError("constraints.ellipse.axes",
                                  f"must be finite, <= {values.MAX_COORDINATE:g}, got "
                                  f"{list(self.axes)}")

    @property
    def origin(self) -> tuple[float, float]:
        """The centre at ``t = 0``."""
        return self.centre

    @property
    def shape(self) -> EllipseShape:
        """The ellipse about its centre."""
        return EllipseShape(self.axes[0], self.axes[1], self.angle)
