"""A small frozen SE(2) value type over :mod:`gmpc.lie.se2` (numpy face, batched)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gmpc.lie import se2


@dataclass(frozen=True, eq=False)
class SE2:
    """Pose(s) in SE(2), stored as homogeneous matrices of shape ``(..., 3, 3)``.

    ``@`` composes, :meth:`inverse` inverts, :meth:`log` returns tangents
    ``(..., 3)`` ordered ``(v_x, v_y, ω)``.

    Example:
        >>> X = SE2.from_xytheta(1.0, 2.0, 0.5)
        >>> np.allclose((X @ X.inverse()).matrix, np.eye(3))
        True

    """

    matrix: np.ndarray

    def __post_init__(self) -> None:
        m = np.array(self.matrix, dtype=float)
        if m.ndim < 2 or m.shape[-2:] != (3, 3):
            raise ValueError(f"SE2.matrix: expected shape (..., 3, 3), got {m.shape}")
        if not np.all(np.isfinite(m)):
            raise ValueError("SE2.matrix: contains NaN or inf")
        m.setflags(write=False)
        object.__setattr__(self, "matrix", m)

    @classmethod
    def identity(cls, batch: tuple[int, ...] = ()) -> SE2:
        """Identity pose(s) of batch shape ``batch``."""
        return cls(se2.identity(batch))

    @classmethod
    def from_xytheta(cls, x: float | np.ndarray, y: float | np.ndarray,
                     theta: float | np.ndarray) -> SE2:
        """Pose from position ``(x, y)`` (m) and heading ``theta`` (rad)."""
        return cls(se2.from_xytheta(np.stack(np.broadcast_arrays(x, y, theta), -1)))

    @classmethod
    def exp(cls, xi: np.ndarray) -> SE2:
        """``Exp`` of tangent(s) ``(..., 3)``."""
        return cls(se2.exp(xi))

    def log(self) -> np.ndarray:
        """``Log`` as tangent(s) ``(..., 3)``."""
        return se2.log(self.matrix)

    def inverse(self) -> SE2:
        """Group inverse."""
        return SE2(se2.inverse(self.matrix))

    def __matmul__(self, other: SE2) -> SE2:
        return SE2(se2.compose(self.matrix, other.matrix))

    def adjoint(self) -> np.ndarray:
        """Group adjoint ``Ad(X)``, ``(..., 3, 3)``."""
        return se2.Ad(self.matrix)

    def xytheta(self) -> np.ndarray:
        """Coordinates ``(x, y, θ)``, ``(..., 3)``, θ in (-π, π]."""
        return se2.to_xytheta(self.matrix)

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Transform points ``(..., 2)`` (m) from the body to the world frame."""
        return points @ np.swapaxes(self.matrix[..., :2, :2], -1, -2) + self.matrix[..., :2, 2]

    def __repr__(self) -> str:
        return f"SE2(xytheta={np.array2string(self.xytheta(), precision=4)})"
