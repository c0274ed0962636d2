"""The OCP's cost terms and constraints as expressions of a transcription's variables.

Every CasADi-based transcription (multiple shooting, condensed, the official rebuild
mode, SX or MX) writes the objective and the constraint rows through this one module, so
a term is turned into solver rows in exactly one place:

* :meth:`TermFunctions.stage_cost` / :meth:`TermFunctions.terminal_cost` — the cost terms
  at a stage;
* :meth:`TermFunctions.constraint_rows` — every constraint but the input box, as rows
  ``lb ≤ g ≤ ub``; a soft constraint gets a slack ``s ≥ 0`` per row, made by the caller's
  ``make_slack``, and becomes ``g + s ≥ lb`` and ``g - s ≤ ub`` (infinite sides dropped);
* :meth:`TermFunctions.slack_penalty` — ``l1 Σ s + l2 Σ s²`` of those slacks.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from gmpc.ocp import (
    OCP,
    InputRateConstraint,
    InputRateCost,
    PathConstraint,
    Soft,
    StageCost,
    TerminalConstraint,
    TerminalCost,
)

__all__ = ["TermFunctions", "ConstraintRows", "SlackBlock"]


@dataclass
class SlackBlock:
    """The slack of one soft constraint at one stage.

    Attributes:
        name: Constraint name.
        stage: Stage index.
        sym: The slack variable ``(n, 1)``.
        soft: Its penalty.
    """

    name: str
    stage: int
    sym: Any
    soft: Soft


@dataclass
class ConstraintRows:
    """Constraint rows ``lb ≤ g ≤ ub`` of a transcription, and the slacks they use."""

    g: list[Any]
    lb: list[np.ndarray]
    ub: list[np.ndarray]
    slacks: list[SlackBlock]

    def stacked(self) -> tuple[Any, np.ndarray, np.ndarray]:
        """``(g, lb, ub)`` stacked (``g`` an empty SX column when there are no rows)."""
        if not self.g:
            return ca.SX(0, 1), np.zeros(0), np.zeros(0)
        return ca.vertcat(*self.g), np.concatenate(self.lb), np.concatenate(self.ub)


class TermFunctions:
    """CasADi functions of an OCP's terms, evaluated on any transcription's symbols.

    Args:
        ocp: The OCP.
    """

    def __init__(self, ocp: OCP) -> None:
        self.ocp = ocp
        m = ocp.model
        xup = [m.x, m.u, m.p]
        # (residual function, term): the weight at a stage is ocp.weight_at(term, p_k)
        self.stage_terms: list[tuple[ca.Function, StageCost]] = []
        self.rate_terms: list[ca.DM] = []
        self.terminal_terms: list[tuple[ca.Function, TerminalCost]] = []
        lifted = dict(ocp.weight_params)
        #: the constant weights, once (a lifted one is read from each stage's parameters)
        self._constant = {t.name: ocp.weight_at(t, None) for t in ocp.costs
                          if t.name not in lifted and not isinstance(t, InputRateCost)}
        for t in ocp.costs:
            if isinstance(t, StageCost):
                fn = ca.Function(f"r_{t.name}", xup, [t.residual])
                self.stage_terms.append((fn, t))
            elif isinstance(t, InputRateCost):
                self.rate_terms.append(ca.DM(ocp.stage_weight(t)))
            elif isinstance(t, TerminalCost):
                fn = ca.Function(f"r_{t.name}", [m.x, m.p], [t.residual])
                self.terminal_terms.append((fn, t))

    def _weight(self, term: StageCost | TerminalCost, p: Any) -> Any:
        """The term's weight at a stage with parameters ``p`` (:meth:`OCP.weight_at`)."""
        W = self._constant.get(term.name)
        return W if W is not None else self.ocp.weight_at(term, p)

    def stage_cost(self, k: int, x: Any, u: Any, p: Any, u_before: Any = None) -> Any:
        """Stage ``k``'s cost; ``u_before`` is ``u_{k-1}`` (needed by rate terms)."""
        total: Any = None
        for fn, t in self.stage_terms:
            r = fn(x, u, p)
            term = ca.bilin(self._weight(t, p), r, r)
            total = term if total is None else total + term
        for W in self.rate_terms:
            d = u - u_before
            term = ca.bilin(W, d, d)
            total = term if total is None else total + term
        return 0 if total is None else total

    def terminal_cost(self, x: Any, p: Any) -> Any:
        """The terminal cost at ``(x_N, p_N)``."""
        total: Any = None
        for fn, t in self.terminal_terms:
            r = fn(x, p)
            term = ca.bilin(self._weight(t, p), r, r)
            total = term if total is None else total + term
        return 0 if total is None else total

    def objective(self, xs: Sequence[Any], us: Sequence[Any], ps: Any, u_prev: Any,
                  J: Any = None) -> Any:
        """``Σ_k stage_cost + terminal_cost`` over a trajectory (added to ``J``)."""
        N = self.ocp.horizon
        J = ca.SX(0) if J is None else J
        for k in range(N):
            J += self.stage_cost(k, xs[k], us[k], ps[:, k], us[k - 1] if k else u_prev)
        J += self.terminal_cost(xs[N], ps[:, N])
        return J

    def constraint_rows(self, xs: Sequence[Any], us: Sequence[Any], ps: Any, u_prev: Any,
                        make_slack: Callable[[int, int], Any]) -> ConstraintRows:
        """Rows of every constraint but the input box, in declaration then stage order.

        Args:
            xs: States ``x_0..x_N`` (symbols or rolled-out expressions).
            us: Inputs ``u_0..u_{N-1}``.
            ps: Stage parameters ``(np, N + 1)``.
            u_prev: The last applied input ``u_{-1}``.
            make_slack: ``make_slack(n, stage) -> (n, 1)`` new slack variable.

        """
        ocp, m = self.ocp, self.ocp.model
        rows = ConstraintRows([], [], [], [])
        for c in ocp.general_constraints:
            if isinstance(c, PathConstraint):
                fn = ca.Function(f"g_{c.name}", [m.x, m.u, m.p], [c.expr])
                n = int(c.expr.numel())
                lo, hi = _bounds(c.lb, c.ub, n)
                for k in ocp.path_stages(c):
                    u = us[k] if k < ocp.horizon else ca.DM.zeros(m.nu)
                    self._add(rows, c.name, k, fn(xs[k], u, ps[:, k]), lo, hi, c.soft,
                              make_slack)
            elif isinstance(c, TerminalConstraint):
                fn = ca.Function(f"g_{c.name}", [m.x, m.p], [c.expr])
                lo, hi = _bounds(c.lb, c.ub, int(c.expr.numel()))
                N = ocp.horizon
                self._add(rows, c.name, N, fn(xs[N], ps[:, N]), lo, hi, c.soft, make_slack)
            elif isinstance(c, InputRateConstraint):
                rate = np.broadcast_to(np.asarray(c.max_rate, dtype=float), (m.nu,)) * ocp.dt
                for k in range(ocp.horizon):
                    d = us[k] - (us[k - 1] if k else u_prev)
                    self._add(rows, c.name, k, d, -rate, rate, c.soft, make_slack)
        return rows

    @staticmethod
    def _add(rows: ConstraintRows, name: str, k: int, g: Any, lo: np.ndarray, hi: np.ndarray,
             soft: Soft | None, make_slack: Callable[[int, int], Any]) -> None:
        if soft is None:
            rows.g.append(g)
            rows.lb.append(lo)
            rows.ub.append(hi)
            return
        s = make_slack(lo.size, k)
        rows.slacks.append(SlackBlock(name, k, s, soft))
        low, up = np.isfinite(lo), np.isfinite(hi)
        if low.any():
            idx = np.flatnonzero(low)
            rows.g.append((g + s)[idx.tolist()])
            rows.lb.append(lo[idx])
            rows.ub.append(np.full(idx.size, np.inf))
        if up.any():
            idx = np.flatnonzero(up)
            rows.g.append((g - s)[idx.tolist()])
            rows.lb.append(np.full(idx.size, -np.inf))
            rows.ub.append(hi[idx])

    @staticmethod
    def slack_penalty(slacks: Sequence[SlackBlock], min_l2: float = 0.0) -> Any:
        """``Σ l1 Σ s + l2 Σ s²`` over the slack blocks (0 when none).

        ``min_l2`` raises the quadratic weight to at least that value, for QP solvers
        that need a strictly convex Hessian (the solution moves by about
        ``2 min_l2 s / l1`` relative to the exact penalty: negligible for the defaults).
        """
        total: Any = None
        for b in slacks:
            term = b.soft.l1 * ca.sum1(b.sym) + max(b.soft.l2, min_l2) * ca.sumsqr(b.sym)
            total = term if total is None else total + term
        return 0 if total is None else total


def _bounds(lb: Any, ub: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    return (np.broadcast_to(np.asarray(lb, dtype=float), (n,)).copy(),
            np.broadcast_to(np.asarray(ub, dtype=float), (n,)).copy())
