"""Tracking metrics, vectorized over runs and steps (time is the last axis of errors).

* ``e_p = ||p - p_d||₂`` (m), position error;
* ``e_R = |Log(R_dᵀ R)|`` (rad), the Riemannian distance on SO(2) (the library conventions, docs
  "Architecture");
* convergence time, control effort and total variation (smoothness) of the inputs;
* clearance to circular (moving) obstacles and the lateral offset from the reference.

Shapes, fixed by the parameter and never guessed: poses enter the errors as
``(x, y, θ)`` rows ``(..., 3)`` (convert homogeneous matrices with
:func:`gmpc.lie.se2.to_xytheta`); the leading axes are batch axes of any size, so three
rows ``(3, 3)`` are three poses. Time-series metrics take errors or inputs with time along
``axis`` and reduce it; they need at least one sample.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gmpc.errors import ValidationError, check_positive

__all__ = ["position_error", "heading_error", "rmse", "steady_state", "max_error",
           "time_to_converge", "control_effort", "total_variation", "clearance",
           "lateral_offset"]


def _rows(a: Any, name: str) -> np.ndarray:
    try:
        a = np.asarray(a, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValidationError(name, f"expected (x, y, θ) rows (..., 3), got {a!r}") from exc
    if a.ndim < 1 or a.shape[-1] != 3:
        raise ValidationError(name, f"expected (x, y, θ) rows (..., 3), got shape {a.shape}")
    return a


def _pair(pose: Any, pose_ref: Any) -> tuple[np.ndarray, np.ndarray]:
    a, b = _rows(pose, "pose"), _rows(pose_ref, "pose_ref")
    try:
        np.broadcast_shapes(a.shape, b.shape)
    except ValueError as exc:
        raise ValidationError("pose_ref", f"shape {b.shape} does not broadcast with pose "
                              f"{a.shape}") from exc
    return a, b


def position_error(pose: Any, pose_ref: Any) -> np.ndarray:
    """``e_p`` (m) between poses.

    Args:
        pose: ``(x, y, θ)`` rows (m, m, rad), ``(..., 3)``.
        pose_ref: Reference rows, ``(..., 3)``, broadcast against ``pose``.

    Returns:
        Errors (m), the broadcast batch shape ``(...)``.

    """
    a, b = _pair(pose, pose_ref)
    return np.hypot(a[..., 0] - b[..., 0], a[..., 1] - b[..., 1])


def heading_error(pose: Any, pose_ref: Any) -> np.ndarray:
    """``e_R = |Log(R_dᵀ R)|`` (rad) in [0, π]; same arguments as :func:`position_error`."""
    a, b = _pair(pose, pose_ref)
    d = a[..., 2] - b[..., 2]
    return np.abs(np.arctan2(np.sin(d), np.cos(d)))


def _series(e: Any, axis: int, name: str = "e") -> np.ndarray:
    e = np.asarray(e, dtype=float)
    if e.ndim == 0:
        raise ValidationError(name, "expected a time series (at least one axis), got a scalar")
    if e.shape[axis] == 0:
        raise ValidationError(name, "needs at least one sample")
    return e


def rmse(e: Any, axis: int = -1) -> np.ndarray:
    """Root mean square over ``axis`` (time)."""
    e = _series(e, axis)
    return np.sqrt(np.mean(e * e, axis=axis))


def steady_state(e: Any, dt: float, last: float = 2.0, axis: int = -1) -> np.ndarray:
    """Mean of ``e`` over the last ``last`` seconds (samples every ``dt`` s) along ``axis``."""
    e = _series(e, axis)
    window = check_positive("last", last) / check_positive("dt", dt)
    n = max(1, min(e.shape[axis], int(round(window))))
    return np.mean(np.take(e, np.arange(e.shape[axis] - n, e.shape[axis]), axis=axis), axis=axis)


def max_error(e: Any, axis: int = -1) -> np.ndarray:
    """Maximum over ``axis``."""
    return np.max(_series(e, axis), axis=axis)


def time_to_converge(e: Any, dt: float, threshold: float, axis: int = -1) -> np.ndarray:
    """First time ``t_k = k dt`` (s) after which ``e`` stays strictly below ``threshold``.

    Sample ``k`` is the first index with ``e[j] < threshold`` for every ``j >= k``; the
    result is ``k dt`` (0 if ``e`` is below the threshold throughout), NaN if the last
    sample is not below it (the run never settles).

    Args:
        e: Errors, time along ``axis``.
        dt: Sample period (s), > 0.
        threshold: Error level (units of ``e``), > 0.
        axis: Time axis.

    Returns:
        Times (s), the shape of ``e`` without ``axis``.

    """
    dt = check_positive("dt", dt)
    threshold = check_positive("threshold", threshold)
    above = np.moveaxis(_series(e, axis), axis, -1) >= threshold
    T = above.shape[-1]
    any_above = above.any(axis=-1)
    last_above = T - 1 - np.argmax(above[..., ::-1], axis=-1)
    k = np.where(any_above, last_above + 1, 0)
    return np.where(k >= T, np.nan, k * dt)


def control_effort(u: Any, dt: float, axis: int = -1) -> np.ndarray:
    """``Σ_k u_k² dt`` along ``axis`` (the rectangle rule for ``∫ u² dt``; units of u² s)."""
    u = np.asarray(u, dtype=float)
    return np.sum(u * u, axis=axis) * check_positive("dt", dt)


def total_variation(u: Any, axis: int = -1) -> np.ndarray:
    """``Σ_k |u_{k+1} - u_k|`` along ``axis`` (units of u); 0 for one sample."""
    return np.sum(np.abs(np.diff(np.asarray(u, dtype=float), axis=axis)), axis=axis)


def clearance(xy: Any, t: Any, centres: Any, velocities: Any, radii: Any) -> np.ndarray:
    """Clearance ``‖p_k - c_j(t_k)‖ - r_j`` (m) to circular obstacles; < 0 is a collision.

    Obstacle ``j`` moves with constant velocity: ``c_j(t) = c_j + v_j t``.

    Args:
        xy: Positions ``(T, 2)`` (m).
        t: Times ``(T,)`` (s).
        centres: Centres at ``t = 0`` ``(M, 2)`` (m).
        velocities: Velocities ``(M, 2)`` (m/s).
        radii: Radii ``(M,)`` (m).

    Returns:
        ``(T, M)`` clearances (m).

    Example:
        >>> clearance([[0.0, 0.0], [1.0, 0.0]], [0.0, 1.0], [[1.0, 0.0]], [[0.5, 0.0]], [0.25])
        array([[0.75],
               [0.25]])

    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    t = np.asarray(t, dtype=float).reshape(-1)
    c = np.asarray(centres, dtype=float).reshape(-1, 2)
    v = np.asarray(velocities, dtype=float).reshape(-1, 2)
    r = np.asarray(radii, dtype=float).reshape(-1)
    pos = c[None, :, :] + t[:, None, None] * v[None, :, :]  # (T, M, 2)
    return np.hypot(xy[:, None, 0] - pos[..., 0], xy[:, None, 1] - pos[..., 1]) - r[None, :]


def lateral_offset(pose: Any, pose_ref: Any) -> np.ndarray:
    """Signed lateral offset (m) of ``p`` from ``p_d`` in the reference's body frame.

    ``e_y = -sin θ_d (x - x_d) + cos θ_d (y - y_d)`` (left of the reference is positive);
    ``(x, y, θ)`` rows as for :func:`position_error`.
    """
    a, b = _pair(pose, pose_ref)
    return (-np.sin(b[..., 2]) * (a[..., 0] - b[..., 0])
            + np.cos(b[..., 2]) * (a[..., 1] - b[..., 1]))
