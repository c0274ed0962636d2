r"""The optimal control problem as data: a stage model, cost terms and constraints.

A formulation (:mod:`problems`) writes its stage model ONCE as CasADi SX expressions
(:class:`StageModel`: discrete dynamics ``x⁺ = f(x, u, p)``, a state residual ``r_x(x, p)``
and an input residual ``r_u(u, p)``) and declares the problem around it as an
:class:`OCP`: the horizon, a tuple of **cost terms** and a tuple of **constraints**.
Every backend (:mod:`gmpc.backends`) compiles any OCP generically; nothing of the
problem is written inside a backend. The problem is

.. math::

    \min_{u_0..u_{N-1},\,s}\; \sum_{k=0}^{N-1} \sum_{c \in \text{stage}}
        r_c(x_k, u_k, p_k)^T W_c\, r_c(x_k, u_k, p_k)
      + \sum_{k=0}^{N-1} \Delta u_k^T W_{\Delta} \Delta u_k
      + \sum_{c \in \text{terminal}} r_c(x_N, p_N)^T W_c\, r_c(x_N, p_N)
      + \sum_i \big(\ell_{1,i}\, \mathbf{1}^T s_i + \ell_{2,i}\, s_i^T s_i\big)

subject to ``x_0 = x_init``, ``x_{k+1} = f(x_k, u_k, p_k)``, the input box, and for every
constraint ``lb - s ≤ g ≤ ub + s`` (``s = 0`` for a hard one, ``s ≥ 0`` for a soft one),
with ``Δu_k = u_k - u_{k-1}`` and ``u_{-1}`` the last applied input (a per-step datum like
``x_init``).

Terms:

* :class:`StageCost` — ``r(x, u, p)ᵀ W r(x, u, p)`` at ``k = 0..N-1`` (weight optionally
  scaled by ``dt``, paper Remark 1);
* :class:`TerminalCost` — ``r(x, p)ᵀ W r(x, p)`` at ``k = N``;
* :class:`InputRateCost` — ``Δu_kᵀ W Δu_k`` at ``k = 0..N-1``;
* :class:`InputBox` — ``lb ≤ u_k ≤ ub`` (hard, on the decision variables);
* :class:`PathConstraint` — ``lb ≤ g(x_k, u_k, p_k) ≤ ub`` at chosen stages;
* :class:`TerminalConstraint` — ``lb ≤ g(x_N, p_N) ≤ ub``;
* :class:`InputRateConstraint` — ``|u_k - u_{k-1}| ≤ Δu_max dt``.

Each constraint but the box is hard or :class:`Soft`. An OCP is a convex QP when the
dynamics and every residual and constraint are affine in ``(x, u)``
(:meth:`OCP.nonlinearity`); backends and QP solvers refuse the others with a clear error.

Example:
    >>> import casadi as ca, numpy as np
    >>> x, u, p = ca.SX.sym("x", 1), ca.SX.sym("u", 1), ca.SX.sym("p", 0)
    >>> m = StageModel(x=x, u=u, p=p, f=x + 0.1 * u, r_x=x, r_u=u,
    ...                state_names=("x",), param_names=())
    >>> ocp = OCP.tracking(m, horizon=5, dt=0.1, Q=np.eye(1), R=np.eye(1), Qf=np.eye(1),
    ...                    u_min=[-1.0], u_max=[1.0])
    >>> [t.name for t in ocp.costs], ocp.is_qp
    (['state', 'input', 'terminal'], True)
    >>> ocp.add(PathConstraint("x_max", x, lb=[-np.inf], ub=[0.5], soft=Soft(l1=1e3))).is_qp
    True

"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from gmpc.errors import GMPCError, ValidationError

__all__ = [
    "StageModel",
    "Soft",
    "StageCost",
    "TerminalCost",
    "InputRateCost",
    "InputBox",
    "PathConstraint",
    "TerminalConstraint",
    "InputRateConstraint",
    "CostTerm",
    "Constraint",
    "OCP",
    "is_zero",
]


def align_angles(x: np.ndarray, x_init: np.ndarray, angles: tuple[int, ...]) -> None:
    """Shift angle columns of a state guess onto the branch of ``x_init`` (in place).

    Args:
        x: State guess ``(N + 1, nx)``; its row 0 is the guess of the current state.
        x_init: The current state ``(nx,)`` (or longer: extra states are ignored).
        angles: Indices of the angle components (:attr:`StageModel.angle_states`).

    Each listed column is shifted by ``2π k``, with ``k`` the integer nearest to
    ``(x_init[i] - x[0, i]) / 2π``; nothing changes when ``k = 0``.

    >>> x = np.array([[0.0, 3.1], [0.0, 3.2]])
    >>> align_angles(x, np.array([0.0, 3.1 - 2 * np.pi]), (1,))
    >>> np.round(x[:, 1], 4).tolist()
    [-3.1832, -3.0832]
    """
    for i in angles:
        k = np.round((x_init[i] - x[0, i]) / (2.0 * np.pi))
        if k != 0.0 and np.isfinite(k):
            x[:, i] += 2.0 * np.pi * k


def is_zero(expr: ca.SX) -> bool:
    """Whether every structural nonzero of ``expr`` is a zero constant."""
    return all(expr.nz[i].is_zero() for i in range(expr.nnz()))


def _is_affine(expr: ca.SX, var: ca.SX) -> bool:
    """Whether ``expr`` is affine in ``var`` (its second derivative is structurally zero)."""
    return is_zero(ca.jacobian(ca.vec(ca.jacobian(expr, var)), var))


@dataclass(frozen=True)
class StageModel:
    """Symbolic stage model of a formulation (CasADi SX).

    Attributes:
        x: State symbol ``(nx, 1)``.
        u: Input symbol ``(nu, 1)``.
        p: Stage-parameter symbol ``(np, 1)``.
        f: Discrete dynamics ``x⁺ = f(x, u, p)``, ``(nx, 1)``.
        r_x: State residual ``r_x(x, p)``, ``(nx, 1)``.
        r_u: Input residual ``r_u(u, p)``, ``(nu, 1)``.
        state_names: Names of the state components.
        param_names: Names of the stage parameters.
        angle_states: Indices of the state components that are angles (rad) defined up to
            ``2π`` (e.g. the Euler NMPC's heading ``θ``). A warm start shifts such a
            component of the previous plan by the multiple of ``2π`` that puts its first
            stage on the measured branch (:func:`align_angles`): the measured heading is
            wrapped to ``(-π, π]`` while a plan's heading is continuous, and a guess a full
            turn away from ``x_init`` is a poor linearization point (on the obstacles
            experiment it delayed the Euler NMPC's return by SQP-RTI by 3-4 s, by an
            amount that moved with the rounding of the start).

    """

    x: ca.SX
    u: ca.SX
    p: ca.SX
    f: ca.SX
    r_x: ca.SX
    r_u: ca.SX
    state_names: tuple[str, ...]
    param_names: tuple[str, ...]
    angle_states: tuple[int, ...] = ()

    @property
    def nx(self) -> int:
        """State dimension."""
        return int(self.x.numel())

    @property
    def nu(self) -> int:
        """Input dimension."""
        return int(self.u.numel())

    @property
    def np(self) -> int:
        """Stage-parameter dimension."""
        return int(self.p.numel())

    def functions(self) -> dict[str, ca.Function]:
        """CasADi functions ``f(x, u, p)``, ``r_x(x, p)``, ``r_u(u, p)``."""
        return {
            "f": ca.Function("f", [self.x, self.u, self.p], [self.f], ["x", "u", "p"], ["xn"]),
            "r_x": ca.Function("r_x", [self.x, self.p], [self.r_x], ["x", "p"], ["r"]),
            "r_u": ca.Function("r_u", [self.u, self.p], [self.r_u], ["u", "p"], ["r"]),
        }

    def affine(self, expr: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        """``(J_x, J_u, e)`` with ``expr = J_x x + J_u u + e``, as expressions of ``p``.

        Exact when ``expr`` is affine in ``(x, u)`` (otherwise the Jacobians at
        ``x = 0, u = 0``).
        """
        zx, zu = ca.DM.zeros(self.nx), ca.DM.zeros(self.nu)

        def at_zero(e: ca.SX) -> ca.SX:
            return ca.substitute(ca.substitute(e, self.x, zx), self.u, zu)

        return (at_zero(ca.jacobian(expr, self.x)), at_zero(ca.jacobian(expr, self.u)),
                at_zero(expr))

    def affine_pieces(self) -> dict[str, ca.SX]:
        """Coefficients of an affine model as expressions of ``p`` alone.

        ``f = A x + B u + c``, ``r_x = E_x x + e_x``, ``r_u = E_u u + e_u``; keys ``A, B,
        c, Ex, ex, Eu, eu``. Exact when :meth:`nonlinearity` is ``None`` (for other
        models these are the Jacobians at ``x = 0, u = 0``).
        """
        A, B, c = self.affine(self.f)
        Ex, _, ex = self.affine(self.r_x)
        _, Eu, eu = self.affine(self.r_u)
        return {"A": A, "B": B, "c": c, "Ex": Ex, "ex": ex, "Eu": Eu, "eu": eu}

    def nonlinearity(self) -> str | None:
        """Why the model is not a convex QP (affine f, affine residuals), or ``None``.

        Checked symbolically: the second derivatives of ``f`` in ``(x, u)`` and of the
        residuals in ``x`` / ``u`` must be structurally zero.
        """
        z = ca.vertcat(self.x, self.u)
        checks = [("dynamics f(x, u, p)", self.f, z), ("state residual r_x", self.r_x, self.x),
                  ("input residual r_u", self.r_u, self.u)]
        for what, expr, var in checks:
            if not _is_affine(expr, var):
                return f"{what} is not affine in the decision variables"
        return None


# ---------------------------------------------------------------------------- terms
def _weight(name: str, W: Any, n: int) -> np.ndarray:
    """A symmetric PSD ``(n, n)`` weight from a matrix, a diagonal or a scalar."""
    try:
        M = np.asarray(W, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValidationError(name, f"weight must be numeric, got {W!r}") from exc
    if M.ndim == 0:
        M = float(M) * np.eye(n)
    elif M.shape == (n,):
        M = np.diag(M)
    if M.shape != (n, n) or not np.all(np.isfinite(M)):
        raise ValidationError(name, f"weight must be a scalar, {n} diagonal entries or a finite "
                                    f"{n}x{n} matrix, got shape {M.shape}")
    if not np.allclose(M, M.T, atol=1e-12):
        raise ValidationError(name, "weight must be symmetric")
    if n and np.linalg.eigvalsh(M).min() < -1e-9 * max(1.0, float(np.abs(M).max())):
        raise ValidationError(name, "weight must be positive semidefinite")
    return M


def _bounds(name: str, lb: Any, ub: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    lo = np.broadcast_to(np.asarray(lb, dtype=float), (n,)).copy()
    hi = np.broadcast_to(np.asarray(ub, dtype=float), (n,)).copy()
    if np.any(np.isnan(lo)) or np.any(np.isnan(hi)):
        raise ValidationError(name, "bounds must not be NaN")
    if np.any(lo > hi):
        raise ValidationError(name, f"lower bound {lo.tolist()} exceeds upper bound {hi.tolist()}")
    return lo, hi


@dataclass(frozen=True)
class Soft:
    """Softening of a constraint: a slack ``s ≥ 0`` per row, ``lb - s ≤ g ≤ ub + s``.

    The penalty ``l1 Σ s + l2 Σ s²`` enters the cost. The L1 part is exact (the slack
    stays zero whenever the hard constraint is feasible) once ``l1`` exceeds the largest
    Lagrange multiplier of the hard problem; the default 1e5 is meant for the library's
    weights (``Q`` up to 2e4 per m², errors of centimetres).

    Attributes:
        l1: Linear penalty per unit violation (>= 0).
        l2: Quadratic penalty (>= 0).
    """

    l1: float = 1e5
    l2: float = 0.0

    def __post_init__(self) -> None:
        for name in ("l1", "l2"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ValidationError(f"soft.{name}", f"must be a finite number >= 0, got {v!r}")
        if self.l1 == 0 and self.l2 == 0:
            raise ValidationError("soft", "l1 and l2 are both 0: the slack would be free")


@dataclass(frozen=True)
class StageCost:
    """``r(x_k, u_k, p_k)ᵀ W r(x_k, u_k, p_k)`` summed over ``k = 0..N-1``.

    Attributes:
        name: Term name (unique in an OCP).
        residual: SX expression of the model's ``x``, ``u``, ``p``, ``(nr, 1)``.
        weight: ``(nr, nr)`` PSD (a diagonal or a scalar is expanded).
        scale_by_dt: Multiply ``W`` by ``dt`` (paper Remark 1).
    """

    name: str
    residual: ca.SX
    weight: np.ndarray
    scale_by_dt: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "weight", _weight(self.name, self.weight,
                                                   int(self.residual.numel())))


@dataclass(frozen=True)
class TerminalCost:
    """``r(x_N, p_N)ᵀ W r(x_N, p_N)``.

    Attributes:
        name: Term name.
        residual: SX expression of the model's ``x`` and ``p`` (not ``u``).
        weight: ``(nr, nr)`` PSD.
    """

    name: str
    residual: ca.SX
    weight: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "weight", _weight(self.name, self.weight,
                                                   int(self.residual.numel())))


@dataclass(frozen=True)
class InputRateCost:
    """``Δu_kᵀ W Δu_k`` over ``k = 0..N-1``, ``Δu_k = u_k - u_{k-1}`` (``u_{-1}``: last applied).

    Attributes:
        weight: ``(nu, nu)`` PSD (a diagonal or a scalar is expanded when compiled).
        name: Term name.
        scale_by_dt: Multiply ``W`` by ``dt``.
    """

    weight: Any
    name: str = "input_rate"
    scale_by_dt: bool = False


@dataclass(frozen=True)
class InputBox:
    """Hard box on the inputs, ``lb ≤ u_k ≤ ub`` for every ``k`` (units of ``u``).

    Attributes:
        lb: ``(nu,)``, may be ``-inf``.
        ub: ``(nu,)``, may be ``inf``.
        name: Term name.
    """

    lb: Any
    ub: Any
    name: str = "input_box"


@dataclass(frozen=True)
class PathConstraint:
    """``lb ≤ g(x_k, u_k, p_k) ≤ ub`` at the chosen stages.

    Attributes:
        name: Term name.
        expr: SX expression of the model's ``x``, ``u``, ``p``, ``(ng, 1)``.
        lb: Lower bounds ``(ng,)`` (a scalar broadcasts; ``-inf`` allowed).
        ub: Upper bounds ``(ng,)``.
        stages: Stage indices; ``None`` = every stage where it means something:
            ``0..N-1`` when ``g`` depends on ``u``, else ``1..N`` (``x_0`` is fixed by
            the measurement, so a state constraint there could only be violated).
        soft: ``None`` for a hard constraint, else its :class:`Soft` penalty.
    """

    name: str
    expr: ca.SX
    lb: Any
    ub: Any
    stages: tuple[int, ...] | None = None
    soft: Soft | None = None


@dataclass(frozen=True)
class TerminalConstraint:
    """``lb ≤ g(x_N, p_N) ≤ ub``.

    Attributes:
        name: Term name.
        expr: SX expression of the model's ``x`` and ``p``.
        lb: Lower bounds.
        ub: Upper bounds.
        soft: ``None`` (hard) or its :class:`Soft` penalty.
    """

    name: str
    expr: ca.SX
    lb: Any
    ub: Any
    soft: Soft | None = None


@dataclass(frozen=True)
class InputRateConstraint:
    """``|u_k - u_{k-1}| ≤ Δu_max dt`` per input, ``k = 0..N-1`` (``u_{-1}``: last applied).

    Attributes:
        max_rate: ``Δu_max`` ``(nu,)`` in input units per second (> 0; ``inf`` = none).
        name: Term name.
        soft: ``None`` (hard) or its :class:`Soft` penalty.
    """

    max_rate: Any
    name: str = "input_rate_limit"
    soft: Soft | None = None


CostTerm = StageCost | TerminalCost | InputRateCost
Constraint = InputBox | PathConstraint | TerminalConstraint | InputRateConstraint


# ---------------------------------------------------------------------------- the OCP
@dataclass(frozen=True)
class OCP:
    """A whole optimal control problem: stage model, horizon, cost terms, constraints.

    Attributes:
        model: The stage model.
        horizon: N (steps), >= 1.
        dt: Step (s), used by ``scale_by_dt`` weights and rate terms.
        costs: Cost terms.
        constraints: Constraints (at most one :class:`InputBox`).
        name: A label for error messages and CasADi function names.
        convex_declared: ``False`` when the formulation declares itself an NLP even if
            its expressions happen to be affine (it is then never sent to a QP solver).
        weight_params: ``(term name, index)`` pairs: the diagonal of that stage or
            terminal term's weight (dt scaling applied) is read from the stage parameters
            ``p[index : index + n]`` instead of its ``weight`` (which keeps the values
            and the sparsity; see :meth:`weight_at` and :mod:`gmpc.backends.lifting`).

    """

    model: StageModel
    horizon: int
    dt: float
    costs: tuple[CostTerm, ...] = ()
    constraints: tuple[Constraint, ...] = ()
    name: str = "mpc"
    convex_declared: bool = True
    weight_params: tuple[tuple[str, int], ...] = ()
    _check: bool = field(default=True, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "costs", tuple(self.costs))
        object.__setattr__(self, "constraints", tuple(self.constraints))
        if not isinstance(self.horizon, (int, np.integer)) or self.horizon < 1:
            raise ValidationError("horizon", f"must be an integer >= 1, got {self.horizon!r}")
        if not (isinstance(self.dt, (int, float)) and self.dt > 0):
            raise ValidationError("dt", f"must be > 0 (s), got {self.dt!r}")
        names = [t.name for t in self.costs + self.constraints]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValidationError("ocp", f"duplicate term names {dup}")
        if sum(isinstance(c, InputBox) for c in self.constraints) > 1:
            raise ValidationError("ocp", "at most one InputBox")
        m = self.model
        for t in self.costs:
            if isinstance(t, InputRateCost):
                _weight(t.name, t.weight, m.nu)
            elif isinstance(t, TerminalCost):
                self._check_expr(t.name, t.residual, allow_u=False)
            else:
                self._check_expr(t.name, t.residual, allow_u=True)
        for c in self.constraints:
            if isinstance(c, InputBox):
                _bounds(c.name, c.lb, c.ub, m.nu)
            elif isinstance(c, InputRateConstraint):
                r = np.broadcast_to(np.asarray(c.max_rate, dtype=float), (m.nu,))
                if np.any(~(r > 0)):
                    raise ValidationError(f"{c.name}.max_rate", f"must be > 0 per input "
                                                                f"(units/s), got {r.tolist()}")
            else:
                term = isinstance(c, TerminalConstraint)
                self._check_expr(c.name, c.expr, allow_u=not term)
                _bounds(c.name, c.lb, c.ub, int(c.expr.numel()))
                if isinstance(c, PathConstraint) and c.stages is not None:
                    bad = [k for k in c.stages if not 0 <= k <= self.horizon]
                    if bad or not c.stages:
                        raise ValidationError(f"{c.name}.stages", f"stages must be in 0..N = "
                                                                  f"0..{self.horizon}, got "
                                                                  f"{list(c.stages)}")
                    if self.horizon in c.stages and ca.depends_on(c.expr, m.u):
                        raise ValidationError(f"{c.name}.stages", "stage N has no input; "
                                                                  "g depends on u")

    def _check_expr(self, name: str, expr: Any, *, allow_u: bool) -> None:
        m = self.model
        if not isinstance(expr, ca.SX) or expr.shape[1] not in (1,) and expr.numel() > 0:
            raise ValidationError(name, "expression must be a CasADi SX column")
        allowed = [m.x, m.p] + ([m.u] if allow_u else [])
        free = ca.symvar(expr)
        known = {s.name() for a in allowed for s in ca.symvar(a)}
        stray = sorted({s.name() for s in free} - known)
        if stray:
            what = "x, u, p" if allow_u else "x and p (no u at the terminal stage)"
            raise ValidationError(name, f"expression uses symbols {stray} that are not the "
                                        f"model's {what}")

    # ------------------------------------------------------------------ construction
    @classmethod
    def tracking(cls, model: StageModel, horizon: int, dt: float, Q: Any, R: Any, Qf: Any,
                 u_min: Sequence[float], u_max: Sequence[float], *, scale_by_dt: bool = False,
                 name: str = "mpc", convex_declared: bool = True) -> OCP:
        """The library's standard tracking problem of a stage model.

        Costs ``state`` (``r_xᵀ Q r_x``), ``input`` (``r_uᵀ R r_u``), ``terminal``
        (``r_x(x_N)ᵀ Q_f r_x(x_N)``) and the input box. With ``scale_by_dt`` the stage
        weights are ``Q dt`` and ``R dt`` (``Q_f`` is not scaled).
        """
        return cls(model, horizon, dt, costs=(
            StageCost("state", model.r_x, Q, scale_by_dt),
            StageCost("input", model.r_u, R, scale_by_dt),
            TerminalCost("terminal", model.r_x, Qf),
        ), constraints=(InputBox(u_min, u_max),), name=name, convex_declared=convex_declared)

    def add(self, *terms: CostTerm | Constraint) -> OCP:
        """A copy with more cost terms and/or constraints appended."""
        costs = [t for t in terms if isinstance(t, (StageCost, TerminalCost, InputRateCost))]
        cons = [t for t in terms if not isinstance(t, (StageCost, TerminalCost,
                                                       InputRateCost))]
        for t in cons:
            if not isinstance(t, (InputBox, PathConstraint, TerminalConstraint,
                                  InputRateConstraint)):
                raise ValidationError("ocp", f"{t!r} is neither a cost term nor a constraint")
        return dataclasses.replace(self, costs=self.costs + tuple(costs),
                                   constraints=self.constraints + tuple(cons))

    def replace_model(self, model: StageModel) -> OCP:
        """A copy on another stage model (e.g. augmented); terms are re-expressed on it.

        The new model's state must start with the old state (augmentation appends), its
        input and parameters must be the same symbols.
        """
        old = self.model
        if not (ca.is_equal(model.u, old.u) and ca.is_equal(model.p, old.p)):
            raise GMPCError("replace_model needs the same input and parameter symbols")
        x_new = model.x[:old.nx]

        def sub(e: ca.SX) -> ca.SX:
            return ca.substitute(e, old.x, x_new)

        costs = [dataclasses.replace(t, residual=sub(t.residual))
                 if isinstance(t, (StageCost, TerminalCost)) else t for t in self.costs]
        cons = [dataclasses.replace(c, expr=sub(c.expr))
                if isinstance(c, (PathConstraint, TerminalConstraint)) else c
                for c in self.constraints]
        return dataclasses.replace(self, model=model, costs=tuple(costs), constraints=tuple(cons))

    # ------------------------------------------------------------------ queries
    @property
    def input_box(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lb, ub)`` of the input box (``∓inf`` where the OCP has none)."""
        for c in self.constraints:
            if isinstance(c, InputBox):
                return _bounds(c.name, c.lb, c.ub, self.model.nu)
        n = self.model.nu
        return np.full(n, -np.inf), np.full(n, np.inf)

    def stage_weight(self, term: StageCost | InputRateCost) -> np.ndarray:
        """The weight of a stage term as used at every stage (dt scaling applied)."""
        nr = self.model.nu if isinstance(term, InputRateCost) else int(term.residual.numel())
        W = _weight(term.name, term.weight, nr)
        return W * self.dt if term.scale_by_dt else W

    def weight_at(self, term: CostTerm, p: Any) -> Any:
        """A cost term's weight at a stage whose parameters are ``p`` (``(np, 1)``).

        The constant weight as a ``casadi.DM`` (:meth:`stage_weight`; a terminal term's
        own; ``p`` is not read, it may be ``None``), or, for a term of
        :attr:`weight_params`, the same matrix with its diagonal read from ``p`` (the
        same sparsity as the constant's).
        """
        W = term.weight if isinstance(term, TerminalCost) else self.stage_weight(term)
        at = dict(self.weight_params).get(term.name)
        if at is None:
            return ca.DM(W)
        M = ca.SX(ca.DM(W))
        for i in range(W.shape[0]):
            M[i, i] = p[at + i]
        return M

    @property
    def needs_u_prev(self) -> bool:
        """Whether a term uses the last applied input ``u_{-1}`` (a per-step datum)."""
        return any(isinstance(t, (InputRateCost, InputRateConstraint))
                   for t in self.costs + self.constraints)

    @property
    def general_constraints(self) -> tuple[Constraint, ...]:
        """Every constraint but the input box."""
        return tuple(c for c in self.constraints if not isinstance(c, InputBox))

    def path_stages(self, c: PathConstraint) -> tuple[int, ...]:
        """The stages of a path constraint (its default resolved, see :class:`PathConstraint`)."""
        if c.stages is not None:
            return tuple(sorted(set(c.stages)))
        if ca.depends_on(c.expr, self.model.u):
            return tuple(range(self.horizon))
        return tuple(range(1, self.horizon + 1))

    def nonlinearity(self) -> str | None:
        """Why the OCP is not a convex QP, or ``None`` when it is one.

        Dynamics, every cost residual and every constraint must be affine in ``(x, u)``
        (checked symbolically); a formulation registered as an NLP is never a QP.
        """
        if not self.convex_declared:
            return f"formulation {self.name!r} is registered as an NLP"
        m = self.model
        z = ca.vertcat(m.x, m.u)
        if not _is_affine(m.f, z):
            return "dynamics f(x, u, p) is not affine in the decision variables"
        for t in self.costs:
            if isinstance(t, (StageCost, TerminalCost)) and not _is_affine(t.residual, z):
                return f"cost term {t.name!r} has a residual that is not affine in (x, u)"
        for c in self.constraints:
            if isinstance(c, (PathConstraint, TerminalConstraint)) and not _is_affine(c.expr, z):
                return f"constraint {c.name!r} is not affine in (x, u)"
        return None

    @property
    def is_qp(self) -> bool:
        """Whether the OCP is a convex QP (:meth:`nonlinearity` is ``None``)."""
        return self.nonlinearity() is None

    def term_names(self) -> list[str]:
        """Names of every cost term and constraint, in order."""
        return [t.name for t in self.costs + self.constraints]

    @property
    def stage_separable(self) -> bool:
        """Whether every term couples one stage only and nothing but the box constrains.

        Structure-exploiting solvers (HPIPM, FATROP) take exactly such OCPs: stage and
        terminal costs of any residual, the dynamics and the input box; no input-rate
        term (it couples ``u_k`` and ``u_{k-1}``) and no path or terminal constraint.
        """
        return not self.general_constraints and not self.needs_u_prev
