"""Tracking metrics, vectorized over runs and steps (time is the last axis of errors).

* ``e_p = ||p - p_d||₂`` (m), position error;
* ``e_R = |Log(R_dᵀ R)|`` (rad), the Riemannian distance on SO(2) (DESIGN.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gmpc.errors import ValidationError, check_positive

__all__ = ["position_error", "heading_error", "rmse", "steady_state", "max_error"]


def _coords(a: Any, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim >= 2 and a.shape[-2:] == (3, 3):
        return np.stack([a[..., 0, 2], a[..., 1, 2], np.arctan2(a[..., 1, 0], a[..., 0, 0])], -1)
    if a.ndim >= 1 and a.shape[-1] == 3:
        return a
    raise ValidationError(name, f"expected poses (..., 3, 3) or (x, y, θ) (..., 3), got {a.shape}")


def position_error(pose: Any, pose_ref: Any) -> np.ndarray:
    """``e_p`` (m) between poses given as ``(..., 3, 3)`` matrices or ``(..., 3)`` coordinates."""
    a, b = _coords(pose, "pose"), _coords(pose_ref, "pose_ref")
    return np.hypot(a[..., 0] - b[..., 0], a[..., 1] - b[..., 1])


def heading_error(pose: Any, pose_ref: Any) -> np.ndarray:
    """``e_R = |Log(R_dᵀ R)|`` (rad) in [0, π], same inputs as :func:`position_error`."""
    a, b = _coords(pose, "pose"), _coords(pose_ref, "pose_ref")
    d = a[..., 2] - b[..., 2]
    return np.abs(np.arctan2(np.sin(d), np.cos(d)))


def rmse(e: Any, axis: int = -1) -> np.ndarray:
    """Root mean square over ``axis`` (time)."""
    e = np.asarray(e, dtype=float)
    return np.sqrt(np.mean(e * e, axis=axis))


def steady_state(e: Any, dt: float, last: float = 2.0, axis: int = -1) -> np.ndarray:
    """Mean of ``e`` over the last ``last`` seconds (samples every ``dt`` s) along ``axis``."""
    e = np.asarray(e, dtype=float)
    window = check_positive("last", last) / check_positive("dt", dt)
    n = max(1, min(e.shape[axis], int(round(window))))
    return np.mean(np.take(e, np.arange(e.shape[axis] - n, e.shape[axis]), axis=axis), axis=axis)


def max_error(e: Any, axis: int = -1) -> np.ndarray:
    """Maximum over ``axis``."""
    return np.max(np.asarray(e, dtype=float), axis=axis)
