r"""Time parameterization of a planned path within a robot's limits.

A planned path is a curve of arcs and lines, sampled densely (:mod:`gmpc.planning.sampling`).
Between consecutive samples ``P_i, P_{i+1}`` the body twist ``ξ_i = Log(P_i⁻¹ P_{i+1})``
gives the signed arc length ``Δs_i = ξ_{i,x}`` (negative when reversing) and the
curvature ``κ_i = ξ_{i,θ} / Δs_i``. The speed profile ``v(s) ≥ 0`` along the path is the
largest one with

* ``v ≤ f μ_max`` forwards, ``v ≤ -f μ_min`` in reverse, and ``v |κ| ≤ f ω_max`` (or
  ``-f ω_min`` for a right turn), with the headroom fraction ``f`` (:data:`HEADROOM`);
* ``v = 0`` at the start, the goal and every cusp (a change of direction; a piece between
  two cusps is driven from rest to rest at the acceleration limit, or at half the speed
  bound on average without one);
* with rate limits ``(a_μ, a_ω)`` (m/s², rad/s²): ``d(v²)/ds ≤ 2 a`` forwards and
  backwards along the path, ``a = f min(a_μ, a_ω / |κ|)`` (so ``ω = v κ`` changes no
  faster than ``a_ω`` on an arc), and where a rate is still exceeded between two samples
  (at a change of curvature) the speed there is lowered until it is not.

The time of each piece follows from constant acceleration, ``Δt_i = 2 Δs_i / (v_i +
v_{i+1})``; the path is sampled at ``t_k = k dt`` (``s_k`` by interpolating ``s(t)``) into
poses ``P(s_k)`` on the curve. The inputs are then those that drive the group integrator
onto those poses, ``u_k = (ξ_x, ξ_θ)`` of ``Log(X_k⁻¹ P(s_{k+1})) / dt`` with ``X_{k+1} = X_k
Exp(C u_k dt)``: the lateral part (nonzero only in a step that straddles a change of
curvature, micrometres) is dropped and corrected at the next step, so the reference's
poses stay on the path and are exactly the integral of its inputs (a
:class:`~gmpc.references.Reference` built by :func:`~gmpc.references.from_inputs`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from gmpc.errors import ValidationError, check_positive
from gmpc.lie import se2
from gmpc.references import Reference, from_inputs
from gmpc.robots import Robot

__all__ = ["HEADROOM", "time_parameterize", "default_turning_radius", "path_geometry",
           "stable_start"]

#: Fraction of each bound the plan uses, leaving the tracking feedback the rest.
HEADROOM = 0.9
#: Rounds of lowering the speed where a sampled rate limit is exceeded.
_MAX_ROUNDS = 60


def default_turning_radius(robot: Robot, headroom: float = HEADROOM) -> float:
    """ρ (m) at which an arc at full speed needs half of the turn rate the plan may use.

    ``ρ = 2 μ_max / (f min(ω_max, -ω_min))`` (``f`` the headroom).
    """
    w = min(robot.omega_max, -robot.omega_min)
    if not w > 0 or not robot.mu_max > 0:
        raise ValidationError("robot", f"{robot.name!r} cannot drive forwards and turn both "
                                       "ways; no turning radius")
    return 2.0 * robot.mu_max / (headroom * w)


def path_geometry(xytheta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses ``(n, 3, 3)``, twists ``ξ_i (n-1, 3)`` and path length ``(n,)`` (m) of samples.

    Args:
        xytheta: Dense samples ``(n, 3)``; repeated ones are dropped.
    """
    P = se2.from_xytheta(np.asarray(xytheta, dtype=float))
    xi = se2.log(se2.inverse(P[:-1]) @ P[1:])
    keep = np.abs(xi[:, 0]) > 1e-12
    idx = np.r_[0, np.flatnonzero(keep) + 1]
    P = P[idx]
    xi = se2.log(se2.inverse(P[:-1]) @ P[1:])
    return P, xi, np.r_[0.0, np.cumsum(np.abs(xi[:, 0]))]


def stable_start(xytheta: Sequence[float]) -> np.ndarray:
    """A start pose ``(3, 3)`` that writes and reads back bit for bit as ``(x, y, θ)``.

    ``to_xytheta(from_xytheta(q))`` may differ from ``q`` in the last bit of θ; iterating
    it reaches a fixed point ``q*`` (in one or two rounds), so a reference starting at
    ``from_xytheta(q*)`` is rebuilt exactly from a file holding ``q*``.
    """
    q = np.asarray(xytheta, dtype=float)
    for _ in range(8):
        nxt = se2.to_xytheta(se2.from_xytheta(q))
        if np.array_equal(nxt, q):
            break
        q = nxt
    return np.asarray(se2.from_xytheta(q))


def _limits(robot: Robot, headroom: float) -> tuple[float, float, float, float]:
    return (headroom * robot.mu_max, -headroom * robot.mu_min,
            headroom * robot.omega_max, -headroom * robot.omega_min)


def _profile(ds: np.ndarray, cap: np.ndarray, accel: np.ndarray | None) -> np.ndarray:
    """Node speeds ``(n,)`` under node caps with ``d(v²)/ds ≤ 2 a_i`` both ways."""
    v = cap.copy()
    if accel is None:
        return v
    for i in range(len(ds)):
        v[i + 1] = min(v[i + 1], math.sqrt(v[i] ** 2 + 2.0 * accel[i] * ds[i]))
    for i in range(len(ds) - 1, -1, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * accel[i] * ds[i]))
    return v


def _sample(P: np.ndarray, xi: np.ndarray, s: np.ndarray, sk: np.ndarray) -> np.ndarray:
    """Poses ``(K+1, 3, 3)`` on the curve at path lengths ``sk``."""
    i = np.clip(np.searchsorted(s, sk, side="right") - 1, 0, len(xi) - 1)
    f = np.clip((sk - s[i]) / (s[i + 1] - s[i]), 0.0, 1.0)
    return P[i] @ se2.exp(f[:, None] * xi[i])


def _inputs(targets: np.ndarray, X0: np.ndarray, dt: float) -> np.ndarray:
    """Inputs ``(K, 2)`` that drive the group integrator from ``X0`` onto ``targets[1:]``."""
    K = len(targets) - 1
    u = np.empty((K, 2))
    X = X0
    for k in range(K):
        xi = se2.log(se2.inverse(X) @ targets[k + 1]) / dt
        u[k] = xi[0], xi[2]
        X = X @ se2.exp(np.array([u[k, 0], 0.0, u[k, 1]]) * dt)
    return u


def time_parameterize(xytheta: Any, robot: Robot, dt: float | None = None,
                      max_rate: Sequence[float] | None = None, headroom: float = HEADROOM,
                      name: str = "plan", params: dict[str, Any] | None = None) -> Reference:
    """The reference that drives a dense path within the robot's limits (module docstring).

    Args:
        xytheta: Dense path samples ``(n, 3)`` (m, m, rad), at most a few mm apart.
        robot: Its ``μ``/``ω`` bounds limit the speed.
        dt: Sample period (s); default the robot's control period.
        max_rate: Rate limits ``(a_μ, a_ω)`` (m/s², rad/s²), or ``None``.
        headroom: Fraction ``f`` of every bound used, in (0, 1].
        name: The reference's name.
        params: Stored on the reference (provenance).

    Returns:
        A :class:`~gmpc.references.Reference` from the path's start at rest to its end at
        rest; its last pose is the path's end to within 1e-4 m.

    Raises:
        ValidationError: A bad ``dt``, ``max_rate`` or ``headroom``, a path shorter than
            two distinct samples, or limits that cannot be met (naming the field).
    """
    dt = robot.dt if dt is None else check_positive("dt", dt)
    if not (0 < headroom <= 1):
        raise ValidationError("headroom", f"expected a fraction in (0, 1], got {headroom!r}")
    rate = None
    if max_rate is not None:
        rate = np.asarray(max_rate, dtype=float)
        if rate.shape != (2,) or not np.all(np.isfinite(rate)) or np.any(rate <= 0):
            raise ValidationError("max_rate", f"expected (a_mu, a_omega) > 0, got {max_rate!r}")
    P, xi, s = path_geometry(np.asarray(xytheta, dtype=float))
    if len(xi) < 1:
        raise ValidationError("path", "needs two distinct samples")
    v_fwd, v_rev, w_pos, w_neg = _limits(robot, headroom)
    ds = np.abs(xi[:, 0])
    direction = np.sign(xi[:, 0])
    kappa = xi[:, 2] / xi[:, 0] * direction  # turn per metre driven, either direction
    v_dir = np.where(direction > 0, v_fwd, v_rev)
    if np.any(v_dir <= 0):
        raise ValidationError("robot", f"{robot.name!r} cannot drive this path (it reverses "
                                       f"and mu_min = {robot.mu_min}); plan with forward-only "
                                       "curves or another robot")
    w_lim = np.where(kappa >= 0, w_pos, w_neg)
    with np.errstate(divide="ignore"):
        piece_cap = np.minimum(v_dir, np.where(np.abs(kappa) > 0, w_lim / np.abs(kappa),
                                               np.inf))
    cap = np.minimum(np.r_[piece_cap[0], piece_cap], np.r_[piece_cap, piece_cap[-1]])
    cap[0] = cap[-1] = 0.0
    cap[1:-1][direction[1:] != direction[:-1]] = 0.0  # cusps
    accel = None
    if rate is not None:
        with np.errstate(divide="ignore"):
            accel = headroom * np.minimum(rate[0], np.where(
                np.abs(kappa) > 0, rate[1] / np.abs(kappa), np.inf))
    X0 = stable_start(se2.to_xytheta(P[0]))
    for _ in range(_MAX_ROUNDS):
        v = _profile(ds, cap, accel)
        mean = v[:-1] + v[1:]
        rest = mean <= 0  # a piece between two cusps (Reeds-Shepp: sub-millimetre ones occur)
        dt_piece = 2.0 * ds / np.where(rest, 1.0, mean)
        # from rest to rest: at the acceleration limit (half way up, half way down), or at
        # half the speed bound on average without one
        dt_piece[rest] = (2.0 * np.sqrt(ds[rest] / accel[rest]) if accel is not None
                          else 2.0 * ds[rest] / v_dir[rest])
        t_nodes = np.r_[0.0, np.cumsum(dt_piece)]
        K = max(1, int(math.ceil(t_nodes[-1] / dt - 1e-9)))
        sk = np.interp(np.arange(K + 1) * dt, t_nodes, s)
        sk[-1] = s[-1]
        targets = _sample(P, xi, s, sk)
        targets[0] = X0
        u = _inputs(targets, X0, dt)
        if rate is None:
            break
        jump = np.abs(np.diff(np.vstack([np.zeros((1, 2)), u, np.zeros((1, 2))]), axis=0))
        bad = np.flatnonzero(np.any(jump > rate * dt * (1 + 1e-9), axis=1))
        if not bad.size:
            break
        # lower the caps along the path where a rate is exceeded (steps k-1 .. k)
        for k in bad:
            lo, hi = sk[max(k - 1, 0)], sk[min(k + 1, K)]
            sel = (s >= lo) & (s <= hi)
            cap[sel] = 0.8 * v[sel]
    else:
        raise ValidationError("max_rate", f"could not meet the rate limits {max_rate} "
                                          f"(m/s², rad/s²) at dt = {dt} s")
    return from_inputs(u, dt, X0, name=name, params=dict(params or {}))
