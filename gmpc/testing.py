"""Test helpers shipped with the library: solver-failure injection.

:class:`FailingProblem` wraps a compiled problem and makes chosen solves fail, so the
fallback and failure accounting of :class:`~gmpc.controllers.MPC` can be exercised.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from gmpc.backends.base import CompiledProblem, SolveResult
from gmpc.status import Status

__all__ = ["FailingProblem"]


class FailingProblem(CompiledProblem):
    """Delegate to ``inner`` but return ``status`` on the solve calls numbered ``fail_on``.

    Args:
        inner: The real compiled problem.
        fail_on: 0-based indices of the solve calls that fail.
        status: The failure status to report.

    """

    def __init__(self, inner: CompiledProblem, fail_on: Iterable[int],
                 status: Status = Status.MAX_ITER) -> None:
        super().__init__(inner.ocp, inner.solver, inner.options)
        self.inner = inner
        self.fail_on = set(fail_on)
        self.fail_status = status
        self.calls = 0
        self.backend = inner.backend
        self.build_time_s = inner.build_time_s

    def reset(self) -> None:
        """Reset the inner problem (the failure schedule keeps counting)."""
        super().reset()
        self.inner.reset()

    def solve(self, x_init: np.ndarray, params: np.ndarray, guess: SolveResult | None = None,
              u_prev: np.ndarray | None = None) -> SolveResult:
        """Solve with ``inner``, or fail on the chosen calls."""
        i, self.calls = self.calls, self.calls + 1
        res = self.inner.solve(x_init, params, guess, u_prev)
        if i in self.fail_on:
            res.status = self.fail_status
            res.native_status = "injected failure"
        return res
