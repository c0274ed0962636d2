"""One status enum shared by every backend and solver (cvxpy-style status constants)."""

from __future__ import annotations

from collections.abc import Mapping
from enum import StrEnum
from typing import Any

__all__ = ["Status", "from_casadi", "from_cvxpy", "capped", "ITERATION_CAPS"]


class Status(StrEnum):
    """Outcome of one solve.

    ``OPTIMAL`` and ``OPTIMAL_INACCURATE`` are usable solutions; everything else makes
    the controller fall back (see :class:`gmpc.controllers.MPC`). A solve stopped by an
    iteration or time cap is ``MAX_ITER`` / ``TIME_LIMIT``, never ``OPTIMAL`` (see
    :func:`capped`); run summaries and tables count ``OPTIMAL_INACCURATE`` steps apart
    (``inaccurate``) from both successes and failures.
    """

    OPTIMAL = "optimal"
    OPTIMAL_INACCURATE = "optimal_inaccurate"
    MAX_ITER = "max_iter"
    TIME_LIMIT = "time_limit"
    INFEASIBLE = "infeasible"
    NUMERICAL_ERROR = "numerical_error"
    ERROR = "error"
    NOT_SOLVED = "not_solved"

    @property
    def ok(self) -> bool:
        """Whether the solution may be applied."""
        return self.value in _OK

    def __str__(self) -> str:
        return self.value


_OK = frozenset({"optimal", "optimal_inaccurate"})
_CASADI_CACHE: dict[tuple[str, bool], Status] = {}


def from_casadi(stats: dict) -> Status:
    """Map a CasADi ``solver.stats()`` dict (any qpsol/nlpsol plugin) to :class:`Status`."""
    key = (str(stats.get("return_status", "")), bool(stats.get("success", False)))
    hit = _CASADI_CACHE.get(key)
    if hit is None:
        hit = _CASADI_CACHE[key] = _map_casadi(*key)
    return hit


def _map_casadi(return_status: str, success: bool) -> Status:
    rs = return_status.lower()
    if "max" in rs and "iter" in rs or "maxiter" in rs or "iteration limit" in rs:
        return Status.MAX_ITER
    if "time" in rs or "cpu" in rs:
        return Status.TIME_LIMIT
    if "infeas" in rs:
        return Status.INFEASIBLE
    if success:
        if "acceptable" in rs or "inaccurate" in rs:
            return Status.OPTIMAL_INACCURATE
        return Status.OPTIMAL
    if "nan" in rs or "numer" in rs or "restoration" in rs or "singular" in rs:
        return Status.NUMERICAL_ERROR
    return Status.ERROR


#: Solver options that cap the iterations (SCS ``max_iters``; OSQP, Clarabel ``max_iter``).
ITERATION_CAPS = ("max_iters", "max_iter")


def capped(native: str | None = None, iterations: int | None = None,
           options: Mapping[str, Any] | None = None) -> Status | None:
    """``MAX_ITER`` / ``TIME_LIMIT`` if a solve stopped at a cap, else ``None``.

    A solver may report a capped solve as (inaccurately) solved — SCS says ``solved
    (inaccurate - reached max_iters)``, which CVXPY maps to ``optimal_inaccurate``. A
    solve is capped when its native status names a cap (``max_iter``, ``time_limit``) or
    its iteration count reached an iteration cap of ``options`` (:data:`ITERATION_CAPS`).
    """
    text = (native or "").lower().replace(" ", "_")
    if "time_limit" in text:
        return Status.TIME_LIMIT
    if "max_iter" in text:
        return Status.MAX_ITER
    if iterations is not None and iterations > 0 and options:
        for key in ITERATION_CAPS:
            cap = options.get(key)
            if isinstance(cap, int) and not isinstance(cap, bool) and iterations >= cap:
                return Status.MAX_ITER
    return None


def from_cvxpy(status: str | None, *, native: str | None = None,
               iterations: int | None = None,
               options: Mapping[str, Any] | None = None) -> Status:
    """Map a CVXPY ``problem.status`` string to :class:`Status`.

    A solve stopped by an iteration or time cap is never ``optimal`` (nor
    ``optimal_inaccurate``): see :func:`capped`, which ``native`` (the solver's own status
    text), ``iterations`` and the solver ``options`` feed.
    """
    import cvxpy as cp

    if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        cap = capped(native, iterations, options)
        if cap is not None:
            return cap

    table = {
        cp.OPTIMAL: Status.OPTIMAL,
        cp.OPTIMAL_INACCURATE: Status.OPTIMAL_INACCURATE,
        cp.INFEASIBLE: Status.INFEASIBLE,
        cp.INFEASIBLE_INACCURATE: Status.INFEASIBLE,
        cp.UNBOUNDED: Status.NUMERICAL_ERROR,
        cp.UNBOUNDED_INACCURATE: Status.NUMERICAL_ERROR,
        cp.USER_LIMIT: Status.MAX_ITER,
        cp.SOLVER_ERROR: Status.ERROR,
    }
    if status is None:
        return Status.NOT_SOLVED
    return table.get(status, Status.ERROR)
