"""SO(2): planar rotations, numeric (batched numpy) and symbolic (CasADi) faces.

The angle θ (rad) is the tangent coordinate; ``exp(θ)`` is the 2x2 rotation
matrix ``[[cos θ, -sin θ], [sin θ, cos θ]]`` and ``log`` returns θ wrapped to
(-π, π] (``atan2``). With numpy, angles are ``(...)`` and matrices ``(..., 2, 2)`` (or
SE(2) matrices ``(..., 3, 3)``, whose rotation block is read); the parameter fixes which,
so an array of angles of shape ``(2, 2)`` is four angles.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gmpc.lie._ops import is_casadi, ops_for

__all__ = ["exp", "log", "hat", "vee", "wrap", "distance"]


def _angle(theta: Any) -> Any:
    return theta if is_casadi(theta) else np.asarray(theta, dtype=float)


def _rotation(R: Any) -> Any:
    if is_casadi(R):
        return R
    R = np.asarray(R, dtype=float)
    if R.ndim < 2 or R.shape[-2:] not in ((2, 2), (3, 3)):
        raise ValueError(f"SO(2) matrix: expected shape (..., 2, 2) or (..., 3, 3), got {R.shape}")
    return R


def hat(theta: Any) -> Any:
    """so(2) matrix ``[[0, -θ], [θ, 0]]``; shape ``(...) -> (..., 2, 2)``."""
    theta = _angle(theta)
    o = ops_for(theta, role="angle")
    return o.mat([[0.0, -theta], [theta, 0.0]])


def vee(W: Any) -> Any:
    """Inverse of :func:`hat`: ``W[1, 0]``; shape ``(..., 2, 2) -> (...)``."""
    W = _rotation(W)
    o = ops_for(W, role="rotation")
    return o.entry(W, 1, 0)


def exp(theta: Any) -> Any:
    """Rotation matrix of angle ``theta`` (rad); ``(...) -> (..., 2, 2)``."""
    theta = _angle(theta)
    o = ops_for(theta, role="angle")
    c, s = o.cos(theta), o.sin(theta)
    return o.mat([[c, -s], [s, c]])


def log(R: Any) -> Any:
    """Angle of a rotation matrix in (-π, π] (rad); ``(..., 2, 2) -> (...)``.

    Only the first column is read, so a 3x3 homogeneous SE(2) matrix also works.
    """
    R = _rotation(R)
    o = ops_for(R, role="rotation")
    return o.atan2(o.entry(R, 1, 0), o.entry(R, 0, 0))


def wrap(theta: Any) -> Any:
    """Wrap angles (rad) to (-π, π]; numpy only, any shape."""
    theta = np.asarray(theta, dtype=float)
    out = np.mod(theta + np.pi, 2.0 * np.pi) - np.pi
    return np.where(out == -np.pi, np.pi, out)


def distance(theta_a: Any, theta_b: Any) -> Any:
    """Riemannian distance ``|Log(R_a^T R_b)|`` on SO(2) between two angles (rad)."""
    theta_a, theta_b = _angle(theta_a), _angle(theta_b)
    o = ops_for(theta_a, theta_b, role="angle")
    d = theta_b - theta_a
    return o.fabs(o.atan2(o.sin(d), o.cos(d)))
