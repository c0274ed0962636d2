"""The linear Lie-algebra error model in wheel speeds, its LQR policy and the wheel projection.

Error state ``x = Log(X_d⁻¹ X) ∈ R³`` (GMPC's left-invariant error), a constant
reference twist ``ζ_d = (v_d, 0, ω_d)`` (a circle), inputs the wheel speeds
``u = (ω_L, ω_R)`` (rad/s) and the body twist ``ζ = E(r, l) u``
(:func:`gmpc.robots.wheel_map`). Forward Euler on the improved linearization (paper
eq. 17/18) gives::

    x⁺ = A x + B u + c,    A = I + dt·adm(ζ_d),    B = dt·E(r, l),    c = −dt·ζ_d

(``adm = −ad``, :func:`gmpc.lie.se2.adm`). Only ``B`` depends on the wheel parameters.
The policy is ``u = K x + k`` with the LQR gain ``K`` of ``(A, B, Q, R)`` and the
feedforward ``k = −B⁺ c`` that makes the model hold ``x = 0``. Derivations:
``docs/theory/learning.rst``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from gmpc.errors import ValidationError, check_finite, check_positive, check_shape
from gmpc.learning.errors import NotIdentifiableError
from gmpc.lie import se2
from gmpc.robots import wheel_map

__all__ = ["ErrorModel", "Policy", "project_wheels"]


@dataclass(frozen=True)
class Policy:
    """An affine policy in wheel speeds, ``u = K x + k``.

    Attributes:
        K: Feedback gain ``(2, 3)`` (rad/s per unit of error).
        k: Feedforward ``(2,)`` (rad/s).

    """

    K: np.ndarray
    k: np.ndarray

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Wheel speeds ``(..., 2)`` (rad/s) for errors ``x`` ``(..., 3)``."""
        return np.asarray(x) @ self.K.T + self.k

    def distance(self, other: Policy) -> float:
        """``max(‖K − K'‖_F, ‖k − k'‖)``: the change the learning loop stops on."""
        return float(max(np.linalg.norm(self.K - other.K), np.linalg.norm(self.k - other.k)))


@dataclass(frozen=True)
class ErrorModel:
    """The linear error model ``x⁺ = A x + B u + c`` around a constant reference twist.

    Attributes:
        twist_d: Reference body twist ``ζ_d = (v_d, 0, ω_d)`` (m/s, m/s, rad/s), ``(3,)``.
        dt: Sample period (s).
        Q: State weight ``(3, 3)`` of the LQR and of the Q-function's stage cost.
        R: Input weight ``(2, 2)`` (on wheel speeds, (rad/s)⁻²).

    """

    twist_d: np.ndarray
    dt: float
    Q: np.ndarray
    R: np.ndarray

    def __post_init__(self) -> None:
        check_positive("dt", self.dt)
        tw = check_shape("twist_d", check_finite("twist_d", self.twist_d), (3,))
        Q = check_shape("Q", check_finite("Q", self.Q), (3, 3))
        R = check_shape("R", check_finite("R", self.R), (2, 2))
        for name, W in (("Q", Q), ("R", R)):
            if not np.allclose(W, W.T) or np.linalg.eigvalsh(0.5 * (W + W.T)).min() <= 0:
                raise ValidationError(name, "must be symmetric positive definite")
        object.__setattr__(self, "twist_d", tw.copy())
        object.__setattr__(self, "Q", Q.copy())
        object.__setattr__(self, "R", R.copy())
        object.__setattr__(self, "dt", float(self.dt))

    @classmethod
    def circle(cls, v_d: float, omega_d: float, dt: float, q: float = 200.0,
               r: float = 1.0) -> ErrorModel:
        """The model of the circle ``(v_d, ω_d)`` with weights ``Q = q I₃``, ``R = r I₂``.

        Raises:
            ValidationError: ``v_d = 0`` (the lateral error is then not controllable).

        """
        if check_finite("v_d", v_d).item() == 0.0:
            raise ValidationError("v_d", "must be nonzero: at rest the lateral error is not "
                                         "controllable by wheel speeds")
        check_finite("omega_d", omega_d)
        return cls(np.array([float(v_d), 0.0, float(omega_d)]), dt,
                   check_positive("q", q) * np.eye(3), check_positive("r", r) * np.eye(2))

    @property
    def A(self) -> np.ndarray:
        """``I + dt·adm(ζ_d)``, ``(3, 3)``."""
        return np.eye(3) + self.dt * np.asarray(se2.adm(self.twist_d))

    @property
    def c(self) -> np.ndarray:
        """``−dt·ζ_d``, ``(3,)``."""
        return -self.dt * self.twist_d

    def B(self, wheel_radius: float, track: float) -> np.ndarray:
        """``dt·E(r, l)``, ``(3, 2)``, for wheel radius and track (m)."""
        return self.dt * wheel_map(wheel_radius, track)

    def step(self, x: np.ndarray, u: np.ndarray, B: np.ndarray) -> np.ndarray:
        """The model's ``x⁺ = A x + B u + c`` for ``x`` ``(..., 3)``, ``u`` ``(..., 2)``."""
        return np.asarray(x) @ self.A.T + np.asarray(u) @ B.T + self.c

    def feedforward(self, B: np.ndarray) -> np.ndarray:
        """``k = −B⁺ c`` (rad/s), ``(2,)``: the wheel speeds that hold ``x = 0``."""
        return -np.linalg.pinv(B) @ self.c

    def lqr(self, B: np.ndarray) -> Policy:
        """The LQR policy of ``(A, B, Q, R)`` with the feedforward of ``B``.

        ``K = −(R + BᵀPB)⁻¹ BᵀPA`` with ``P`` the stabilizing solution of the discrete
        algebraic Riccati equation.

        Raises:
            NotIdentifiableError: ``B`` does not make the error controllable.

        """
        B = check_shape("B", check_finite("B", B), (3, 2))
        A = self.A
        try:
            P = scipy.linalg.solve_discrete_are(A, B, self.Q, self.R)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise NotIdentifiableError("B", f"no stabilizing LQR for B = {B.tolist()}: "
                                            f"{exc}") from exc
        K = -np.linalg.solve(self.R + B.T @ P @ B, B.T @ P @ A)
        return Policy(K, self.feedforward(B))


def project_wheels(B: np.ndarray, dt: float) -> tuple[float, float]:
    """Project an input matrix onto the wheel structure: ``(r, l)`` (m).

    ``dt E(r, l) = [[a, a], [0, 0], [−b, b]]`` is linear in ``(a, b) = (dt r/2, dt r/l)``;
    the Frobenius-nearest such matrix has ``a = (B₁₁ + B₁₂)/2``, ``b = (B₃₂ − B₃₁)/2``, so
    ``r = (B₁₁ + B₁₂)/dt`` and ``l = 2 r dt / (B₃₂ − B₃₁)``.

    Args:
        B: Identified input matrix ``(3, 2)``.
        dt: Sample period (s).

    Raises:
        NotIdentifiableError: ``r <= 0`` or ``B₃₂ <= B₃₁`` (no forward or turning response
            with the wheel structure).

    """
    B = check_shape("B", check_finite("B", B), (3, 2))
    dt = check_positive("dt", dt)
    r = float(B[0, 0] + B[0, 1]) / dt
    turn = float(B[2, 1] - B[2, 0])
    if r <= 0 or turn <= 0:
        raise NotIdentifiableError(
            "B", f"has no wheel structure: B11 + B12 = {r * dt:.3g}, B32 - B31 = {turn:.3g} "
                 "(both must be > 0 for a wheel radius and a track > 0)")
    return r, 2.0 * r * dt / turn
