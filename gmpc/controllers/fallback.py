"""The hard input limits a fallback keeps: the input box and the rate from the last input.

When a solve fails, :class:`~gmpc.controllers.MPC` applies an input it did not optimize (the
shifted previous plan, the reference input, or braking). Those inputs come from an older
plan or from the reference, not from the current constraints, so they are projected here
onto what every applied input must satisfy: the input bounds ``u_min ≤ u ≤ u_max`` and the
declared rate limit ``|u_k - u_{k-1}| ≤ Δu_max dt`` relative to the input applied before.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gmpc.kinds import RateLimit

__all__ = ["InputLimits"]


@dataclass(frozen=True)
class InputLimits:
    """The input box and the largest input change per step, as arrays.

    Attributes:
        lo: Lower input bounds ``(2,)`` ``(μ, ω)`` (m/s, rad/s).
        hi: Upper input bounds ``(2,)``.
        step: Largest change of each input in one step ``(2,)``, ``Δu_max dt`` (m/s,
            rad/s); ``inf`` without a rate limit.
    """

    lo: np.ndarray
    hi: np.ndarray
    step: np.ndarray

    @classmethod
    def of(cls, u_min: Any, u_max: Any, constraints: Sequence[Any], dt: float) -> InputLimits:
        """The limits of a spec: its bounds and its ``rate_limit`` (hard or soft).

        A soft rate limit bounds a fallback too: a fallback is not optimized, so there is
        no penalty to trade a faster change against.

        Args:
            u_min: Lower bounds ``(2,)``.
            u_max: Upper bounds ``(2,)``.
            constraints: The spec's declarations (:mod:`gmpc.kinds`).
            dt: Step (s).
        """
        rates = [d.max_rate for d in constraints if isinstance(d, RateLimit)]
        step = np.asarray(rates[0], dtype=float) * dt if rates else np.full(2, np.inf)
        return cls(np.asarray(u_min, dtype=float), np.asarray(u_max, dtype=float), step)

    @property
    def rate_limited(self) -> bool:
        """Whether an input has a finite rate limit (the last applied input matters)."""
        return bool(np.isfinite(self.step).any())

    @property
    def rest(self) -> np.ndarray:
        """The input a brake aims for ``(2,)``: zero, or the bound nearest to it."""
        return np.clip(np.zeros(2), self.lo, self.hi)

    def project(self, u: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """Inputs ``(n, 2)`` made to keep the limits when applied one after the other.

        Each input is clipped to the box, then to within :attr:`step` of the input before
        it (the first: of ``u_prev``). With ``u_prev`` inside the box both hold at once
        (the box and the rate window around a point of the box intersect).

        Args:
            u: Inputs ``(n, 2)`` in the order they would be applied.
            u_prev: The input applied before the first ``(2,)``.

        Returns:
            A new array ``(n, 2)``.
        """
        out = np.clip(np.asarray(u, dtype=float), self.lo, self.hi)
        if not self.rate_limited:
            return out
        prev = np.asarray(u_prev, dtype=float)
        for i in range(len(out)):
            prev = out[i] = np.clip(out[i], prev - self.step, prev + self.step)
        return out

    def brake(self, u_prev: np.ndarray, n: int) -> np.ndarray:
        """``(n, 2)``: from ``u_prev`` to :attr:`rest`, each input by at most :attr:`step`.

        Without a rate limit the first input is already at rest.
        """
        u_prev = np.asarray(u_prev, dtype=float)
        d = self.rest - u_prev
        k = np.arange(1, n + 1)[:, None]
        return u_prev[None, :] + np.sign(d)[None, :] * np.minimum(np.abs(d)[None, :],
                                                                   k * self.step[None, :])
