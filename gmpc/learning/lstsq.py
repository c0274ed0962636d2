"""Least squares that refuse data that cannot identify the unknowns."""

from __future__ import annotations

import numpy as np

from gmpc.learning.errors import NotIdentifiableError

__all__ = ["least_squares", "RANK_RTOL"]

#: Relative singular-value threshold below which a least-squares fit counts as rank deficient
#: (after scaling every regressor column to unit norm).
RANK_RTOL = 1e-9


def least_squares(Phi: np.ndarray, y: np.ndarray, what: str) -> tuple[np.ndarray, float]:
    """Solve ``Φ θ ≈ y`` in the least-squares sense; refuse a rank-deficient ``Φ``.

    Every column of ``Φ`` is scaled to unit norm before the rank test and the solve, so
    regressors of very different units (errors in metres, wheel speeds in rad/s, their
    squares) are compared fairly.

    Args:
        Phi: Regressor ``(n, p)``.
        y: Targets ``(n,)``.
        what: Name of the fit, for the error message.

    Returns:
        ``(θ (p,), RMS residual)``.

    Raises:
        NotIdentifiableError: ``n < p``, a zero column, or a relative singular value below
            :data:`RANK_RTOL`.

    """
    n, p = Phi.shape
    if n < p:
        raise NotIdentifiableError(what, f"{n} samples for {p} unknowns; collect at least {p}")
    scale = np.linalg.norm(Phi, axis=0)
    if np.any(scale == 0):
        raise NotIdentifiableError(what, f"regressor columns {np.flatnonzero(scale == 0).tolist()} "
                                         "are zero: the data carry no excitation")
    U, s, Vt = np.linalg.svd(Phi / scale, full_matrices=False)
    rank = int(np.sum(s > RANK_RTOL * s[0]))
    if rank < p:
        raise NotIdentifiableError(
            what, f"rank-deficient fit (rank {rank} of {p}, smallest singular value "
                  f"{s[-1] / s[0]:.2e} relative): the inputs are not excited independently "
                  "of the state; add exploration noise (noise_std > 0) or more samples")
    theta = (Vt.T @ ((U.T @ y) / s)) / scale
    return theta, float(np.sqrt(np.mean((Phi @ theta - y) ** 2)))
