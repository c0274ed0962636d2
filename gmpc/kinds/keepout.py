"""What every consumer of keep-outs asks: clearance now, the start check.

A keep-out is a declaration whose kind has ``is_keep_out`` (:mod:`gmpc.kinds.registry`);
it answers ``clearance(xy, t)`` (the signed distance to its shape, m, < 0 = collision)
and ``distance(xy, t)`` (the same to the shape grown by its margin). The plants, the
controller's fallback, the run tables and the start check use only these.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from gmpc.errors import ValidationError
from gmpc.kinds.terms import keep_outs_of

__all__ = ["keep_outs_of", "clearance_now", "check_start"]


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
