"""Test helpers shipped with the library: solver-failure injection, perturbed starts.

:class:`FailingProblem` wraps a compiled problem and makes chosen solves fail, so the
fallback and failure accounting of :class:`~gmpc.controllers.MPC` can be exercised.

:func:`perturbed_starts` and :func:`over_perturbed_starts` run a closed loop from its
start moved by a few rounding-sized offsets (:data:`CHAOS_OFFSETS`). A closed loop with
constraints, saturation or a real-time iteration can be chaotic: a ``1e-12`` m change of
its start, or another CPU's (or BLAS kernel's) rounding, can change which side of an
obstacle it takes or when it returns to the reference. A regression bound that holds on
one rounding path only fails on a user's machine; asserted over the perturbed starts it
fails here. (By hand, ``OPENBLAS_CORETYPE=Prescott <command>`` runs another BLAS kernel
with its own rounding; tests never set it.)
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import TypeVar

import numpy as np

from gmpc.backends.base import CompiledProblem, SolveResult
from gmpc.status import Status

__all__ = ["CHAOS_OFFSETS", "FailingProblem", "over_perturbed_starts", "perturbed_starts"]

#: Offsets (m) added to a start's ``x`` and ``y``: the unperturbed start, then rounding-
#: sized moves either way. A loop whose result depends on its rounding path differs
#: between them (measured on the obstacles experiment's Lie NMPC by SQP-RTI with the
#: exact Hessian: e_p after 1 s 0.18-0.57 m over these five).
CHAOS_OFFSETS: tuple[float, ...] = (0.0, 1e-12, -1e-12, 1e-9, -1e-9)

T = TypeVar("T")


def perturbed_starts(start: Sequence[float],
                     offsets: Iterable[float] = CHAOS_OFFSETS) -> list[tuple[float, float, float]]:
    """The start pose ``(x, y, θ)`` (m, m, rad) moved by each offset (m) along x and y.

    >>> perturbed_starts((1.0, 2.0, 0.5), (0.0, 1e-9))[1]
    (1.000000001, 2.000000001, 0.5)
    """
    x, y, th = (float(v) for v in start)
    return [(x + d, y + d, th) for d in offsets]


def over_perturbed_starts(run: Callable[[tuple[float, float, float]], T],
                          start: Sequence[float],
                          offsets: Iterable[float] = CHAOS_OFFSETS) -> list[T]:
    """``run(start)`` from each perturbed start (:func:`perturbed_starts`), in order.

    Assert on the worst case of the results (``max`` of an error, ``min`` of a
    clearance), so that a bound holds for every rounding path, not for one.
    """
    return [run(s) for s in perturbed_starts(start, offsets)]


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
