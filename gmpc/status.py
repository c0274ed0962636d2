"""One status enum shared by every backend and solver (cvxpy-style status constants)."""

from __future__ import annotations

from enum import StrEnum

__all__ = ["Status", "from_casadi", "from_cvxpy"]


class Status(StrEnum):
    """Outcome of one solve.

    ``OPTIMAL`` and ``OPTIMAL_INACCURATE`` are usable solutions; everything else makes
    the controller fall back (see :class:`gmpc.controllers.MPC`).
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


def from_cvxpy(status: str | None) -> Status:
    """Map a CVXPY ``problem.status`` string to :class:`Status`."""
    import cvxpy as cp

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
