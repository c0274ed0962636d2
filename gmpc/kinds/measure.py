"""The declarations measured on a run: clearances, violations, rate limits, stalls.

What the run tables and the summary report (:meth:`gmpc.record.RunRecord.constraint_report`):
computed from the plant's poses, never from the prediction.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from gmpc.kinds.keepout import keep_outs_of, stalled

if TYPE_CHECKING:
    from gmpc.kinds.registry import Declaration

__all__ = ["Measured", "evaluate"]


@dataclass(frozen=True)
class Measured:
    """A run as the declarations measure it (the plant's poses, not the prediction).

    Attributes:
        t: Times ``(T,)`` (s).
        pose: Measured ``(x, y, θ)`` ``(T, 3)``.
        pose_ref: Reference ``(T, 3)``.
        u: Applied inputs ``(T, 2)``.
        dt: Step (s).
        u_prev0: The input before the first step ``(2,)``.
    """

    t: np.ndarray
    pose: np.ndarray
    pose_ref: np.ndarray
    u: np.ndarray
    dt: float
    u_prev0: np.ndarray


def evaluate(decls: Sequence[Declaration], t: Any, pose: Any, pose_ref: Any, u: Any,
             dt: float, u_prev0: Any = (0.0, 0.0)) -> dict[str, np.ndarray]:
    """The declared constraints measured on a run (the plant's poses, not the prediction).

    Args:
        decls: The declarations.
        t: Times ``(T,)`` (s).
        pose: Measured ``(x, y, θ)`` ``(T, 3)``.
        pose_ref: Reference ``(T, 3)``.
        u: Applied inputs ``(T, 2)``.
        dt: Step (s).
        u_prev0: The input before the first step (the robot starts at rest).

    Returns:
        ``clearance`` ``(T, M)`` (m, the signed distance to keep-out ``j``'s shape without
        its margin, < 0 = collision, one column per keep-out), ``violation`` ``(T,)`` the
        largest violation of a keep-out (its margin), a corridor (m) or heading bound
        (rad), ``rate_active`` ``(T,)`` whether a rate limit is reached (within 1e-6
        relative), ``rate_violation`` ``(T,)`` its excess (units/s) and ``stalled``
        ``(T,)`` the steps stalled in front of a keep-out
        (:func:`gmpc.kinds.keepout.stalled`) and ``collided`` ``(T,)`` the collision steps
        (a pose inside a keep-out's shape: some clearance < 0).
    """
    pose = np.asarray(pose, dtype=float)
    T = pose.shape[0]
    run = Measured(np.asarray(t, dtype=float), pose, np.asarray(pose_ref, dtype=float),
                   np.asarray(u, dtype=float), float(dt), np.asarray(u_prev0, dtype=float))
    obs = keep_outs_of(decls)
    cl = (np.column_stack([o.clearance(pose[:, :2], run.t) for o in obs]) if obs
          else np.zeros((T, 0)))
    viol = np.zeros(T)
    for j, o in enumerate(obs):
        viol = np.maximum(viol, o.margin - cl[:, j])
    active, rviol = np.zeros(T, dtype=bool), np.zeros(T)
    for d in decls:
        m = d.measure(run)
        if "violation" in m:
            viol = np.maximum(viol, m["violation"])
        if "rate_active" in m:
            active, rviol = m["rate_active"], m["rate_violation"]
    from_keep_outs = stalled(obs, run.t, pose, run.pose_ref) if obs else np.zeros(T, dtype=bool)
    return {"clearance": cl, "violation": np.maximum(viol, 0.0), "rate_active": active,
            "rate_violation": rviol, "stalled": from_keep_outs,
            "collided": np.any(cl < 0, axis=1)}
