"""SE(2): planar rigid motions, numeric (batched numpy) and symbolic (CasADi) faces.

Conventions (paper section II; the docs page "Architecture" lists them all):

* A pose ``X`` is the 3x3 homogeneous matrix ``[[R, p], [0, 0, 1]]``; coordinates
  ``(x, y, θ)`` with θ in (-π, π].
* A tangent ``ξ = [v_x, v_y, ω]`` (translation first, body frame);
  ``hat(ξ) = [[0, -ω, v_x], [ω, 0, v_y], [0, 0, 0]]``.
* Motion: ``X_{k+1} = X_k Exp(ζ_k dt)``.
* Right Jacobian: ``Exp(ξ + δ) ≈ Exp(ξ) Exp(Jr(ξ) δ)``; left Jacobian:
  ``Exp(ξ + δ) ≈ Exp(Jl(ξ) δ) Exp(ξ)``; ``Jl(ξ) = Jr(-ξ)`` (Solà et al., "A micro Lie
  theory for state estimation in robotics", 2018, eqs. 163-164).

Every function accepts numpy arrays (tangents ``(..., 3)``, matrices ``(..., 3, 3)``,
batched over leading axes, returned as float64) or CasADi SX/MX/DM (3-vectors,
3x3 matrices), and returns the same kind. What an argument is — a tangent (or an
``(x, y, θ)`` row) or a matrix — is fixed by the parameter it is passed to, never
guessed from its shape: ``exp`` of an array ``(3, 3)`` is the exponential of three
tangents, ``(3, 3, 3)``; ``log`` of a ``(3, 3)`` is the logarithm of one matrix, ``(3,)``.
Batches of any size, empty included, work. The formulas are written once against
:mod:`gmpc.lie._ops`; Taylor branches near θ = 0 use ``casadi.if_else`` with safe
values in the unused branch, so CasADi gradients stay finite at θ = 0.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gmpc.lie._ops import (
    is_casadi,
    one_minus_cos_over_sq,
    ops_for,
    sinc,
    x_minus_sin_over_sq,
)

__all__ = [
    "hat",
    "vee",
    "exp",
    "log",
    "Ad",
    "ad",
    "adm",
    "inverse",
    "compose",
    "jr",
    "jl",
    "jr_inv",
    "jl_inv",
    "from_xytheta",
    "to_xytheta",
    "identity",
]


def _tangent(xi: Any) -> Any:
    if type(xi) is np.ndarray and xi.dtype == np.float64 and xi.shape[-1:] == (3,):
        return xi
    if is_casadi(xi):
        return xi
    xi = np.asarray(xi, dtype=float)
    if xi.ndim < 1 or xi.shape[-1] != 3:
        raise ValueError(f"SE(2) tangent: expected shape (..., 3), got {xi.shape}")
    return xi


def _matrix(X: Any) -> Any:
    if type(X) is np.ndarray and X.dtype == np.float64 and X.shape[-2:] == (3, 3):
        return X
    if is_casadi(X):
        if X.shape != (3, 3):
            raise ValueError(f"SE(2) matrix: expected a CasADi 3x3, got shape {X.shape}")
        return X
    X = np.asarray(X, dtype=float)
    if X.ndim < 2 or X.shape[-2:] != (3, 3):
        raise ValueError(f"SE(2) matrix: expected shape (..., 3, 3), got {X.shape}")
    return X


def hat(xi: Any) -> Any:
    """se(2) matrix of a tangent ``[v_x, v_y, ω]``; ``(..., 3) -> (..., 3, 3)``."""
    xi = _tangent(xi)
    o = ops_for(xi, role="tangent")
    vx, vy, w = o.tangent(xi)
    return o.mat([[0.0, -w, vx], [w, 0.0, vy], [0.0, 0.0, 0.0]])


def vee(W: Any) -> Any:
    """Inverse of :func:`hat`: ``[W02, W12, W10]``; ``(..., 3, 3) -> (..., 3)``."""
    W = _matrix(W)
    o = ops_for(W, role="matrix")
    return o.vec([o.entry(W, 0, 2), o.entry(W, 1, 2), o.entry(W, 1, 0)])


def _v_coeffs(o: Any, w: Any) -> tuple[Any, Any]:
    """``(sin ω / ω, (1 - cos ω)/ω)``: the entries of V(ω) = [[a, -b], [b, a]]."""
    return sinc(o, w), w * one_minus_cos_over_sq(o, w)


def exp(xi: Any) -> Any:
    """Capital exponential ``Exp: R^3 -> SE(2)``; ``(..., 3) -> (..., 3, 3)``.

    ``Exp([v, ω]) = [[R(ω), V(ω) v], [0, 1]]`` with
    ``V(ω) = [[sin ω/ω, -(1-cos ω)/ω], [(1-cos ω)/ω, sin ω/ω]]``.
    """
    xi = _tangent(xi)
    o = ops_for(xi, role="tangent")
    vx, vy, w = o.tangent(xi)
    a, b = _v_coeffs(o, w)
    c, s = o.cos(w), o.sin(w)
    return o.mat(
        [
            [c, -s, a * vx - b * vy],
            [s, c, b * vx + a * vy],
            [0.0, 0.0, 1.0],
        ]
    )


def log(X: Any) -> Any:
    """Capital logarithm ``Log: SE(2) -> R^3``; ``(..., 3, 3) -> (..., 3)``.

    ``θ = atan2(R10, R00) ∈ (-π, π]`` and ``v = V(θ)^{-1} p`` with
    ``V^{-1} = [[α, θ/2], [-θ/2, α]]``, ``α = (θ/2) cot(θ/2) = cos(θ/2)/sinc(θ/2)``.
    """
    X = _matrix(X)
    o = ops_for(X, role="matrix")
    th = o.atan2(o.entry(X, 1, 0), o.entry(X, 0, 0))
    x, y = o.entry(X, 0, 2), o.entry(X, 1, 2)
    half = 0.5 * th
    alpha = o.cos(half) / sinc(o, half)
    return o.vec([alpha * x + half * y, -half * x + alpha * y, th])


def identity(batch: tuple[int, ...] = ()) -> np.ndarray:
    """Identity pose(s) of shape ``batch + (3, 3)``."""
    return np.broadcast_to(np.eye(3), batch + (3, 3)).copy()


def from_xytheta(q: Any) -> Any:
    """Pose matrix from coordinates ``(x, y, θ)`` (m, m, rad); ``(..., 3) -> (..., 3, 3)``."""
    q = _tangent(q)
    o = ops_for(q, role="tangent")
    x, y, th = o.tangent(q)
    c, s = o.cos(th), o.sin(th)
    return o.mat([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def to_xytheta(X: Any) -> Any:
    """Coordinates ``(x, y, θ)`` with θ in (-π, π]; ``(..., 3, 3) -> (..., 3)``."""
    X = _matrix(X)
    o = ops_for(X, role="matrix")
    th = o.atan2(o.entry(X, 1, 0), o.entry(X, 0, 0))
    return o.vec([o.entry(X, 0, 2), o.entry(X, 1, 2), th])


def inverse(X: Any) -> Any:
    """Group inverse ``[[R^T, -R^T p], [0, 1]]``; ``(..., 3, 3) -> (..., 3, 3)``."""
    X = _matrix(X)
    o = ops_for(X, role="matrix")
    c, s = o.entry(X, 0, 0), o.entry(X, 1, 0)
    x, y = o.entry(X, 0, 2), o.entry(X, 1, 2)
    return o.mat([[c, s, -c * x - s * y], [-s, c, s * x - c * y], [0.0, 0.0, 1.0]])


def compose(X: Any, Y: Any) -> Any:
    """Group product ``X Y``; batched matrix product."""
    X, Y = _matrix(X), _matrix(Y)
    return ops_for(X, Y, role="matrix").matmul(X, Y)


def Ad(X: Any) -> Any:
    """Group adjoint: ``X hat(ξ) X^{-1} = hat(Ad(X) ξ)``; ``(..., 3, 3) -> (..., 3, 3)``.

    ``Ad(X) = [[R, [y, -x]^T], [0, 0, 1]]``.
    """
    X = _matrix(X)
    o = ops_for(X, role="matrix")
    c, s = o.entry(X, 0, 0), o.entry(X, 1, 0)
    x, y = o.entry(X, 0, 2), o.entry(X, 1, 2)
    return o.mat([[c, -s, y], [s, c, -x], [0.0, 0.0, 1.0]])


def ad(xi: Any) -> Any:
    """Algebra adjoint: ``ad(ξ) η = vee([hat ξ, hat η])``; ``(..., 3) -> (..., 3, 3)``.

    ``ad([v_x, v_y, ω]) = [[0, -ω, v_y], [ω, 0, -v_x], [0, 0, 0]]``; it is the derivative
    of ``Ad(Exp(t ξ))`` at ``t = 0``.
    """
    xi = _tangent(xi)
    o = ops_for(xi, role="tangent")
    vx, vy, w = o.tangent(xi)
    return o.mat([[0.0, -w, vy], [w, 0.0, -vx], [0.0, 0.0, 0.0]])


def adm(xi: Any) -> Any:
    """``adm(ζ) = -ad(ζ) = [[0, ω, -v_y], [-ω, 0, v_x], [0, 0, 0]]`` (paper eq. 17)."""
    xi = _tangent(xi)
    o = ops_for(xi, role="tangent")
    vx, vy, w = o.tangent(xi)
    return o.mat([[0.0, w, -vy], [-w, 0.0, vx], [0.0, 0.0, 0.0]])


def jr(xi: Any) -> Any:
    """Right Jacobian ``Jr(ξ)``: ``Exp(ξ + δ) ≈ Exp(ξ) Exp(Jr(ξ) δ)``; ``(..., 3) -> (..., 3, 3)``.

    With ``a = sin θ/θ``, ``b = (1 - cos θ)/θ``, ``f = (θ - sin θ)/θ²``,
    ``g = (1 - cos θ)/θ²`` and ``ξ = [ρ1, ρ2, θ]``::

        Jr = [[ a, b, ρ1 f - ρ2 g],
              [-b, a, ρ1 g + ρ2 f],
              [ 0, 0, 1          ]]
    """
    xi = _tangent(xi)
    o = ops_for(xi, role="tangent")
    r1, r2, th = o.tangent(xi)
    g = one_minus_cos_over_sq(o, th)
    a, b = sinc(o, th), th * g
    f = x_minus_sin_over_sq(o, th)
    return o.mat([[a, b, r1 * f - r2 * g], [-b, a, r1 * g + r2 * f], [0.0, 0.0, 1.0]])


def jl(xi: Any) -> Any:
    """Left Jacobian ``Jl(ξ) = Jr(-ξ)``: ``Exp(ξ + δ) ≈ Exp(Jl(ξ) δ) Exp(ξ)``."""
    return jr(-_tangent(xi))


def jr_inv(xi: Any) -> Any:
    """Inverse right Jacobian ``Jr(ξ)^{-1}`` in closed form; ``(..., 3) -> (..., 3, 3)``.

    ``Jr = [[A, c], [0, 1]]`` so ``Jr^{-1} = [[A^{-1}, -A^{-1} c], [0, 1]]`` with
    ``A^{-1} = [[a, -b], [b, a]] / (a² + b²)`` and ``a² + b² = sinc(θ/2)² > 0`` for
    ``|θ| < 2π``.
    """
    xi = _tangent(xi)
    o = ops_for(xi, role="tangent")
    r1, r2, th = o.tangent(xi)
    g = one_minus_cos_over_sq(o, th)
    a, b = sinc(o, th), th * g
    f = x_minus_sin_over_sq(o, th)
    h = sinc(o, 0.5 * th)
    d = 1.0 / (h * h)
    ia, ib = a * d, b * d
    c1, c2 = r1 * f - r2 * g, r1 * g + r2 * f
    return o.mat(
        [
            [ia, -ib, -(ia * c1 - ib * c2)],
            [ib, ia, -(ib * c1 + ia * c2)],
            [0.0, 0.0, 1.0],
        ]
    )


def jl_inv(xi: Any) -> Any:
    """Inverse left Jacobian ``Jl(ξ)^{-1} = Jr(-ξ)^{-1}``."""
    return jr_inv(-_tangent(xi))
