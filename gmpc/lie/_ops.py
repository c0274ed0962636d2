"""Array-namespace shim: one formula, two faces (numpy float64 and CasADi).

Every Lie-group formula in :mod:`gmpc.lie` is written once against the small
interface below. :func:`ops_for` picks the numpy implementation (batched over
leading axes, vectorized) or the CasADi one (graph-safe: ``casadi.if_else`` for
Taylor branches, never a Python ``if`` on a symbolic value).

Conventions for the two faces:

* numpy: tangents are ``(..., 3)``, matrices ``(..., 3, 3)``; scalar components
  are arrays of the batch shape ``(...)``.
* CasADi: tangents are 3x1 (a 1x3 row is accepted), matrices are 3x3; scalar
  components are 1x1 expressions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

#: Below this |theta| (rad) the Taylor branches are used. With the series orders
#: below, the truncation error at the threshold is < 1e-19 (relative).
TAYLOR_EPS = 1e-2

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)


def is_casadi(*xs: Any) -> bool:
    """True if any argument is a CasADi SX, MX or DM."""
    return any(isinstance(x, _CASADI_TYPES) for x in xs)


class _NumpyOps:
    """numpy face: batched float64 arrays."""

    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    atan2 = staticmethod(np.arctan2)
    fabs = staticmethod(np.abs)
    fmin = staticmethod(np.minimum)
    clip = staticmethod(np.clip)

    @staticmethod
    def where(cond: Any, a: Any, b: Any) -> Any:
        return np.where(cond, a, b)

    @staticmethod
    def vec(comps: Sequence[Any]) -> np.ndarray:
        # entries written into one preallocated array (not broadcast + stack: 2x faster
        # on a batch, the same values)
        cs = [np.asarray(c, dtype=float) for c in comps]
        out = np.empty(np.broadcast_shapes(*[c.shape for c in cs]) + (len(cs),))
        for i, c in enumerate(cs):
            out[..., i] = c
        return out

    @staticmethod
    def mat(rows: Sequence[Sequence[Any]]) -> np.ndarray:
        n, m = len(rows), len(rows[0])
        cs = [np.asarray(c, dtype=float) for r in rows for c in r]
        out = np.empty(np.broadcast_shapes(*[c.shape for c in cs]) + (n, m))
        for i, c in enumerate(cs):
            out[..., i // m, i % m] = c
        return out

    @staticmethod
    def tangent(xi: Any) -> tuple[Any, Any, Any]:
        xi = np.asarray(xi, dtype=float)
        return xi[..., 0], xi[..., 1], xi[..., 2]

    @staticmethod
    def entry(M: Any, i: int, j: int) -> Any:
        return M[..., i, j]

    @staticmethod
    def matmul(a: Any, b: Any) -> Any:
        return np.matmul(a, b)


class _CasadiOps:
    """CasADi face: SX/MX/DM expressions, graph-safe."""

    sin = staticmethod(ca.sin)
    cos = staticmethod(ca.cos)
    atan2 = staticmethod(ca.atan2)
    fabs = staticmethod(ca.fabs)
    fmin = staticmethod(ca.fmin)

    @staticmethod
    def clip(x: Any, lo: Any, hi: Any) -> Any:
        return ca.fmin(ca.fmax(x, lo), hi)

    @staticmethod
    def where(cond: Any, a: Any, b: Any) -> Any:
        return ca.if_else(cond, a, b)

    @staticmethod
    def vec(comps: Sequence[Any]) -> Any:
        return ca.vertcat(*comps)

    @staticmethod
    def mat(rows: Sequence[Sequence[Any]]) -> Any:
        return ca.vertcat(*[ca.horzcat(*r) for r in rows])

    @staticmethod
    def tangent(xi: Any) -> tuple[Any, Any, Any]:
        if xi.numel() != 3:
            raise ValueError(f"tangent: expected a CasADi 3-vector, got shape {xi.shape}")
        return xi[0], xi[1], xi[2]

    @staticmethod
    def entry(M: Any, i: int, j: int) -> Any:
        return M[i, j]

    @staticmethod
    def matmul(a: Any, b: Any) -> Any:
        return ca.mtimes(a, b)


class _ScalarOps:
    """Unbatched numpy face: one tangent ``(3,)`` / one matrix ``(3, 3)``.

    The same formulas evaluated on Python floats (``math``) and assembled into small
    numpy arrays: about 10x faster than the batched face for a single pose, which is what
    a controller step needs. Results are identical to the batched face.
    """

    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    atan2 = staticmethod(math.atan2)
    fabs = staticmethod(abs)

    @staticmethod
    def where(cond: Any, a: Any, b: Any) -> Any:
        return a if cond else b

    @staticmethod
    def vec(comps: Sequence[Any]) -> np.ndarray:
        return np.array(comps, dtype=float)

    @staticmethod
    def mat(rows: Sequence[Sequence[Any]]) -> np.ndarray:
        return np.array(rows, dtype=float)

    @staticmethod
    def tangent(xi: Any) -> tuple[Any, Any, Any]:
        a, b, c = xi.tolist()
        return a, b, c

    @staticmethod
    def entry(M: Any, i: int, j: int) -> Any:
        return M.item(i, j)

    @staticmethod
    def matmul(a: Any, b: Any) -> Any:
        return a @ b


NUMPY = _NumpyOps()
CASADI = _CasadiOps()
SCALAR = _ScalarOps()


#: Argument roles and the unbatched shapes of each. The role is fixed by the parameter a
#: value is passed to, never guessed from its shape: a batch of three SE(2) tangents,
#: shape ``(3, 3)``, is three tangents, not one matrix.
ROLES: dict[str, tuple[tuple[int, ...], ...]] = {
    "tangent": ((3,),),            # SE(2) tangent or (x, y, θ) row; batched (..., 3)
    "matrix": ((3, 3),),           # SE(2) homogeneous matrix; batched (..., 3, 3)
    "angle": ((),),                # SO(2) angle (rad); batched (...)
    "rotation": ((2, 2), (3, 3)),  # SO(2) rotation (..., 2, 2) or an SE(2) matrix
}


def ops_for(*xs: Any, role: str) -> _NumpyOps | _CasadiOps | _ScalarOps:
    """The namespace for arguments that all play ``role`` (a key of :data:`ROLES`).

    CasADi if any is symbolic/DM; the scalar face if every argument has the unbatched
    shape of its role (a tangent ``(3,)``, an SE(2) matrix ``(3, 3)``, an angle ``()``,
    a rotation ``(2, 2)`` or ``(3, 3)``); else the batched numpy face. The role is the
    caller's statement of what the argument is, so the trailing axes of one element are
    known and every other axis is a batch axis, of any size (0 and 3 included).
    """
    if is_casadi(*xs):
        return CASADI
    single = ROLES[role]
    for x in xs:
        if np.shape(x) not in single:
            return NUMPY
    return SCALAR


# --------------------------------------------------------------------------------------
# Scalar special functions with Taylor branches (safe in both branches).
# --------------------------------------------------------------------------------------


def sinc(o: Any, x: Any) -> Any:
    """``sin(x)/x`` with a Taylor branch near 0 (series to x^6)."""
    small = o.fabs(x) < TAYLOR_EPS
    x_safe = o.where(small, 1.0, x)
    x2 = x * x
    taylor = 1.0 - x2 / 6.0 * (1.0 - x2 / 20.0 * (1.0 - x2 / 42.0))
    return o.where(small, taylor, o.sin(x_safe) / x_safe)


def one_minus_cos_over_sq(o: Any, x: Any) -> Any:
    """``(1 - cos x)/x^2 = sinc(x/2)^2 / 2`` (no cancellation)."""
    s = sinc(o, 0.5 * x)
    return 0.5 * s * s


def x_minus_sin_over_sq(o: Any, x: Any) -> Any:
    """``(x - sin x)/x^2`` with a Taylor branch near 0 (series to x^7)."""
    small = o.fabs(x) < TAYLOR_EPS
    x_safe = o.where(small, 1.0, x)
    x2 = x * x
    taylor = x / 6.0 * (1.0 - x2 / 20.0 * (1.0 - x2 / 42.0 * (1.0 - x2 / 72.0)))
    return o.where(small, taylor, (x_safe - o.sin(x_safe)) / (x_safe * x_safe))
