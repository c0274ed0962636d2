"""Exponential decay rate of a tracking error: how fast a scheme converges, not where a run is cut.

A converging linear(ized) closed loop has ``e(t) ≈ c e^{-λ t}`` once its start transient is
over. :func:`decay_rate` fits ``λ`` (1/s) by least squares on ``ln e`` over the window

* from ``t_start`` (default 5 s: on the paper's Fig. 5 circle the start error of 8.5 cm is
  worked off, with saturated inputs, in the first seconds; after that the error is small
  and the loop is linear),
* to the end of the run, keeping only samples with ``e > floor`` (default 1e-10 m: below
  it the QP tolerance and rounding set the error, not the dynamics — the improved GMPC
  reaches it about 40 s into the circle).

Fig. 5 (official weights, 0.15 m/s, 0.15 rad/s): the naive linearizations decay with a
time constant of about 21 s (λ ≈ 0.048 1/s: 14 mm at 33 s, 0.5 mm at 100 s), the improved
one with about 2 s (λ ≈ 0.49 1/s), ten times faster; none of them settles on a biased orbit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gmpc.errors import ValidationError, check_positive

__all__ = ["decay_rate", "DEFAULT_T_START", "DEFAULT_FLOOR"]

#: Start of the fit window (s): after the start transient.
DEFAULT_T_START = 5.0
#: Errors at or below this (m or rad) are left out of the fit: the numerical floor.
DEFAULT_FLOOR = 1e-10


def decay_rate(e: Any, dt: float, t_start: float = DEFAULT_T_START,
               floor: float = DEFAULT_FLOOR, min_samples: int = 10) -> float:
    """Least-squares exponential decay rate ``λ`` (1/s) of ``e(t) ≈ c e^{-λ t}``.

    Args:
        e: Error per step ``(K,)`` (>= 0), sampled every ``dt`` from ``t = 0``.
        dt: Sample period (s).
        t_start: Fit from this time (s, >= 0) on.
        floor: Leave out samples with ``e <= floor`` (the numerical floor).
        min_samples: Fewer samples in the window give NaN.

    Returns:
        ``λ`` (1/s); positive = decaying, negative = growing; NaN when the window has fewer
        than ``min_samples`` samples above the floor.

    Raises:
        ValidationError: A non-1-D or negative error, a negative ``t_start`` or ``floor``.

    """
    dt = check_positive("dt", dt)
    arr = np.asarray(e, dtype=float)
    if arr.ndim != 1:
        raise ValidationError("e", f"expected shape (K,), got {arr.shape}")
    if np.any(arr < 0):
        raise ValidationError("e", "an error norm must be >= 0")
    if not t_start >= 0:
        raise ValidationError("t_start", f"must be >= 0, got {t_start}")
    if not floor >= 0:
        raise ValidationError("floor", f"must be >= 0, got {floor}")
    t = np.arange(arr.size) * dt
    keep = (t >= t_start) & (arr > floor) & np.isfinite(arr)
    if np.count_nonzero(keep) < min_samples:
        return float("nan")
    slope = np.polyfit(t[keep], np.log(arr[keep]), 1)[0]
    return float(-slope)
