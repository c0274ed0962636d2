"""Feedback tracking baselines: the official code's error feedback and dynamic FBL.

* :class:`ErrorFeedback` (``fbc``): the official code's law. With the error
  ``e = R(θ)ᵀ (q_d - q)`` of the coordinates ``q = (x, y, θ)``,
  ``μ = μ_d cos e_3 + k_1 e_1`` and ``ω = ω_d + k_2 e_2 + k_3 e_3``, gains (2, 2, 2).
  Its heading error ``e_3 = θ_d - θ`` is by default a raw difference of wrapped angles
  (``heading="raw"``), which jumps by 2π when a heading crosses ±π — the spike of the
  paper's Fig. 6 at t ≈ 16 s; ``heading="wrapped"`` wraps it to (-π, π].
* :class:`DynamicFeedbackLinearization` (``dfl``): Oriolo, De Luca and Vendittelli,
  "WMR control via dynamic feedback linearization" (IEEE TCST 2002), the paper's
  ref. [fBL]. A compensator state ``ξ = μ`` makes the flat output ``p = (x, y)`` a
  double integrator: ``p̈ = v``, ``v = p̈_d + k_d (ṗ_d - ṗ) + k_p (p_d - p)``, then
  ``ξ̇ = v_1 cos θ + v_2 sin θ`` and ``ω = (v_2 cos θ - v_1 sin θ) / ξ``. The law is
  singular at ``ξ = 0``; ``|ξ|`` is kept above ``xi_min`` (documented limitation).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from gmpc.controllers.base import StepInfo
from gmpc.errors import ValidationError, check_se2, unknown_name
from gmpc.lie import se2
from gmpc.references import Reference

__all__ = ["ErrorFeedback", "DynamicFeedbackLinearization"]


class _Feedback:
    build_time_s = 0.0

    def __init__(self, reference: Reference) -> None:
        self.reference = reference
        self.info = StepInfo()

    def reset(self) -> None:
        """No internal state by default."""

    def _check(self, k: int, pose: np.ndarray) -> np.ndarray:
        if not 0 <= k < self.reference.steps:
            last = self.reference.steps - 1
            raise ValidationError("k", f"step {k} outside the reference (0..{last})")
        return se2.to_xytheta(check_se2("pose", pose))


def _positive(field: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not (np.isfinite(v) and v > 0):
        raise ValidationError(field, f"expected a finite number > 0, got {value!r}")
    return v


class ErrorFeedback(_Feedback):
    """The official code's error-feedback law (``fbc``).

    Args:
        reference: Reference to track.
        gains: ``(k_1, k_2, k_3)``; default (2, 2, 2) as the official code.
        heading: ``raw`` (official) or ``wrapped`` heading error.

    """

    def __init__(self, reference: Reference, gains: tuple[float, float, float] = (2.0, 2.0, 2.0),
                 heading: str = "raw") -> None:
        super().__init__(reference)
        if heading not in ("raw", "wrapped"):
            raise unknown_name("heading", heading, ["raw", "wrapped"])
        try:
            g = np.asarray(gains, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValidationError("gains", f"expected three numbers (k_1, k_2, k_3), got "
                                           f"{gains!r}") from exc
        if g.shape != (3,) or not np.all(np.isfinite(g)) or np.any(g < 0):
            raise ValidationError("gains", f"expected three finite gains (k_1, k_2, k_3) >= 0, "
                                           f"got {gains!r}")
        self.gains = tuple(float(v) for v in g)
        self.heading = heading
        self.name = "fbc" if heading == "raw" else "fbc/wrapped"

    def __call__(self, k: int, pose: np.ndarray) -> np.ndarray:
        """Input ``(μ, ω)`` at step ``k``."""
        t0 = time.perf_counter()
        q = self._check(k, pose)
        qd = self.reference.xytheta[k]
        d = qd - q
        if self.heading == "wrapped":
            d[2] = np.arctan2(np.sin(d[2]), np.cos(d[2]))
        c, s = np.cos(q[2]), np.sin(q[2])
        e1, e2, e3 = c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]
        mu_d, om_d = self.reference.u_d[k]
        k1, k2, k3 = self.gains
        u = np.array([mu_d * np.cos(e3) + k1 * e1, om_d + k2 * e2 + k3 * e3])
        self.info = StepInfo(wall_time_s=time.perf_counter() - t0)
        return u


class DynamicFeedbackLinearization(_Feedback):
    """Dynamic feedback linearization (``dfl``) of Oriolo, De Luca and Vendittelli (2002).

    Args:
        reference: Reference to track.
        kp: Position gain (1/s²).
        kd: Velocity gain (1/s); poles of ``s² + kd s + kp``; default (2, 3): poles -1, -2.
        xi_min: Smallest ``|ξ|`` (m/s) allowed, to stay off the singularity.

    """

    name = "dfl"

    def __init__(self, reference: Reference, kp: float = 2.0, kd: float = 3.0,
                 xi_min: float = 0.01) -> None:
        super().__init__(reference)
        self.kp, self.kd, self.xi_min = (_positive(f, v) for f, v in (
            ("kp", kp), ("kd", kd), ("xi_min", xi_min)))
        ref = reference
        th = ref.xytheta[:-1, 2]
        mu, om = ref.u_d[:, 0], ref.u_d[:, 1]
        dmu = np.gradient(mu, ref.dt) if ref.steps > 1 else np.zeros_like(mu)
        self._pd = ref.xytheta[:-1, :2]
        self._vd = mu[:, None] * np.stack([np.cos(th), np.sin(th)], 1)
        self._ad = (dmu[:, None] * np.stack([np.cos(th), np.sin(th)], 1)
                    + (mu * om)[:, None] * np.stack([-np.sin(th), np.cos(th)], 1))
        self.reset()

    def reset(self) -> None:
        """Reset the compensator to the reference speed."""
        self._xi = float(self.reference.u_d[0, 0])

    def __call__(self, k: int, pose: np.ndarray) -> np.ndarray:
        """Input ``(μ, ω)`` at step ``k``; advances the compensator by one dt."""
        t0 = time.perf_counter()
        q = self._check(k, pose)
        c, s = np.cos(q[2]), np.sin(q[2])
        xi = self._xi
        if abs(xi) < self.xi_min:
            xi = self.xi_min if xi >= 0 else -self.xi_min
        p_dot = xi * np.array([c, s])
        v = self._ad[k] + self.kd * (self._vd[k] - p_dot) + self.kp * (self._pd[k] - q[:2])
        a = v[0] * c + v[1] * s
        omega = (v[1] * c - v[0] * s) / xi
        u = np.array([xi, omega])
        self._xi = xi + a * self.reference.dt
        self.info = StepInfo(wall_time_s=time.perf_counter() - t0)
        return u
