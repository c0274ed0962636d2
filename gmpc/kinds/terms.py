r"""From declarations to OCP terms and stage parameters, and back to measurements.

**Geometry of a formulation.** A formulation that can express corridors and keep-outs
(capability ``geometry``) gives the robot's pose relative to the reference, ``(t, φ)``
with ``p = p_d + R_d t`` and ``φ`` the heading error
(:meth:`problems.base.Formulation.relative_pose`). For GMPC and the Lie-group NMPC
``Ψ = X_d⁻¹X = Exp(ψ)``, so ``t = V(ψ_θ) ψ_ρ`` and ``φ = ψ_θ``; for the Euler NMPC
``t = R_dᵀ(p - p_d)``.

**Exact vs affine.** An NLP formulation gets the exact expressions. A convex formulation
(capability ``linearized``: GMPC) gets their first-order expansion about a linearization
point ``x̄_k``, a stage parameter the controller fills each step (the previous plan rolled
out on the exact error dynamics, with the model's own rollout ``x̃_k`` of it replacing
``x̄_k`` in ``x - x̄``; :class:`gmpc.kinds.linearization.LinearizationUpdate`):
:func:`linear`.

**Parameters.** Every per-step datum is a stage parameter, appended to the formulation's
own. The block of one stage is, when a declaration is geometric, the reference pose
``(x_d, y_d, cos θ_d, sin θ_d)`` and (convex formulations) ``x̄`` and ``x̃`` (``nx``
each); then each declaration's own columns in declaration order
(:meth:`~gmpc.kinds.registry.Declaration.params`); a declaration that reads the next
stage (a CBF) makes every stage carry the next stage's block too. Nothing is rebuilt
per step.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import casadi as ca
import numpy as np

from gmpc.ocp import OCP, StageModel

if TYPE_CHECKING:
    from gmpc.kinds.registry import Declaration
    from gmpc.references import Reference

__all__ = ["Geometry", "Layout", "StageData", "TermContext", "extend_model",
           "stage_params", "add_terms", "world", "linear", "keep_outs_of", "REAL_TIME_SOLVERS"]

#: NLP solvers that take one or a few Gauss–Newton steps per control step from the shifted
#: plan (``rti``: the fused RTI; ``sqp_rti``: CasADi's SQP, one iteration): a hard keep-out
#: is written for their linearization (:mod:`gmpc.kinds.obstacle`).
REAL_TIME_SOLVERS = ("rti", "sqp_rti")


class Geometry(Protocol):
    """What the terms need of a formulation (:class:`problems.base.Formulation` has it)."""

    name: ClassVar[str]
    capabilities: ClassVar[frozenset[str]]

    def relative_pose(self, x: ca.SX, ref: ca.SX) -> tuple[ca.SX, ca.SX]:
        """``(t (2), φ)``: the pose relative to the reference ``(x_d, y_d, cos θ_d, sin θ_d)``."""
        ...


def keep_outs_of(decls: Sequence[Any]) -> list[Any]:
    """The keep-outs among declarations (every kind with ``is_keep_out``), in order."""
    return [d for d in decls if getattr(d, "is_keep_out", False)]


class Layout:
    """Where the declarations' data sit in the stage-parameter vector.

    Args:
        decls: The declarations.
        np0: The formulation's own stage-parameter count.
        nx: Its state dimension (without input-lag states).
        linearize: Whether geometric constraints are linearized (a convex formulation).
        real_time: Whether an NLP is solved by a real-time iteration
            (:data:`REAL_TIME_SOLVERS`): its hard keep-outs are written for a Gauss–Newton
            step; a converged NLP solver keeps the smooth form (same feasible set).
    """

    def __init__(self, decls: Sequence[Declaration], np0: int, nx: int, linearize: bool,
                 real_time: bool = False) -> None:
        self.decls = tuple(decls)
        self.real_time = real_time and not linearize
        self.np0, self.nx = np0, nx
        self.geometric = any("geometry" in d.needs for d in self.decls)
        self.linearize = linearize and self.geometric
        #: whether a stage carries the next stage's block (a CBF reads it)
        self.cbf = any(d.reads_next_stage for d in self.decls)
        self.keep_outs = keep_outs_of(self.decls)
        size = 0
        if self.geometric:
            size = 4 + (2 * nx if self.linearize else 0)
        self._own: list[tuple[int, int]] = []  # (offset in the block, width) per declaration
        for d in self.decls:
            w = d.param_width(self)
            self._own.append((size, w))
            size += w
        self.block = size
        self.size = size * (2 if self.cbf else 1)

    def offsets(self, next_stage: bool = False) -> dict[str, Any]:
        """Column offsets (in the full stage-parameter vector) of each datum.

        ``ref``, ``xbar``, ``xlin`` (``None`` unless linearized) and ``decls`` (offset,
        width) per declaration.
        """
        o = self.np0 + (self.block if next_stage else 0)
        return {"ref": o,
                "xbar": o + 4 if self.linearize else None,
                "xlin": o + 4 + self.nx if self.linearize else None,
                "decls": [(o + a, w) for a, w in self._own]}


def extend_model(model: StageModel, layout: Layout) -> StageModel:
    """The stage model with the declarations' parameters appended to ``p``."""
    if not layout.size:
        return model
    extra = ca.SX.sym("pc", layout.size)
    names = tuple(f"constraint_{i}" for i in range(layout.size))
    return dataclasses.replace(model, p=ca.vertcat(model.p, extra),
                               param_names=model.param_names + names)


class StageData:
    """Symbolic data of one stage block: reference pose, ``x̄``, ``x̃``, each declaration's."""

    def __init__(self, p: ca.SX, layout: Layout, next_stage: bool) -> None:
        o = layout.offsets(next_stage)
        self.ref = p[o["ref"]:o["ref"] + 4]
        self.xbar = p[o["xbar"]:o["xbar"] + layout.nx] if o["xbar"] is not None else None
        self.xlin = p[o["xlin"]:o["xlin"] + layout.nx] if o["xlin"] is not None else None
        self.own = [p[a:a + w] for a, w in o["decls"]]


def world(formulation: Geometry, x: ca.SX, ref: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """``(p (2), t_y, φ)``: world position, lateral offset and heading error of ``x``."""
    t, phi = formulation.relative_pose(x, ref)
    c, s = ref[2], ref[3]
    p = ca.vertcat(ref[0] + c * t[0] - s * t[1], ref[1] + s * t[0] + c * t[1])
    return p, t[1], phi


def linear(expr: ca.SX, x: ca.SX, st: StageData) -> ca.SX:
    """``expr(x̄) + ∇expr(x̄) (x - x̃)``: the expansion about ``x̄``, affine in ``x``.

    ``x̄`` is the exact rollout of the guess and ``x̃`` the model's prediction of the same
    guess (parameters): the model's ``x - x̃`` is the first-order change of the exact state.
    """
    assert st.xbar is not None and st.xlin is not None
    J = ca.jacobian(expr, x)
    at = ca.substitute([expr, J], [x], [st.xbar])
    return at[0] + ca.mtimes(at[1], x - st.xlin)


class TermContext:
    """What a declaration's ``terms`` get: formulation, OCP, layout, state, stage data.

    Attributes:
        formulation: The formulation (its :meth:`relative_pose`).
        ocp: The OCP being extended (its model carries the parameters).
        layout: The parameter layout.
        x: The formulation's state (without input-lag states).
        here: This stage's data (``None`` without parameters).
        position: Index of the declaration among ``layout.decls``.
        spec: The (resolved) spec being built (:class:`gmpc.spec.Spec`), or ``None``.
    """

    def __init__(self, formulation: Geometry, ocp: OCP, layout: Layout,
                 spec: Any = None) -> None:
        self.formulation, self.ocp, self.layout, self.spec = formulation, ocp, layout, spec
        self.x = ocp.model.x[:layout.nx]
        self.here = StageData(ocp.model.p, layout, False) if layout.size else None
        self._next: StageData | None = None
        self.position = -1

    def at(self, position: int) -> TermContext:
        """A copy of the context for the declaration at ``position``."""
        ctx = copy.copy(self)
        ctx.position = position
        return ctx

    @property
    def next(self) -> StageData:
        """The next stage's data (only when the layout carries it)."""
        assert self.layout.cbf
        if self._next is None:
            self._next = StageData(self.ocp.model.p, self.layout, True)
        return self._next

    @property
    def stage(self) -> StageData:
        """The data of the current stage (asserts the layout has some)."""
        assert self.here is not None
        return self.here

    def data(self, stage: StageData | None = None) -> ca.SX:
        """The declaration's own parameters at ``stage`` (default this stage)."""
        return (stage or self.stage).own[self.position]

    @property
    def keep_out_index(self) -> int:
        """Index of the declaration among the keep-outs (term names, clearance columns)."""
        decls = self.layout.decls
        return sum(1 for d in decls[:self.position] if d.is_keep_out)

    def world(self, stage: StageData | None = None) -> tuple[ca.SX, ca.SX, ca.SX]:
        """:func:`world` of the state at ``stage`` (default this stage)."""
        return world(self.formulation, self.x, (stage or self.stage).ref)

    def linear(self, expr: ca.SX, stage: StageData | None = None) -> ca.SX:
        """:func:`linear` of ``expr`` at ``stage`` (default this stage)."""
        return linear(expr, self.x, stage or self.stage)


def stage_params(layout: Layout, reference: Reference) -> np.ndarray:
    """The declarations' columns of the stage parameters, ``(K + 1, layout.size)``.

    Row ``k`` holds the data of time ``t_k = k dt``: the reference pose, a zero
    linearization point (the reference; the controller overwrites it each step) and each
    declaration's own columns.
    """
    q = reference.xytheta
    K1 = q.shape[0]
    if not layout.size:
        return np.zeros((K1, 0))
    t = np.arange(K1) * reference.dt
    cols = []
    if layout.geometric:
        cols += [q[:, :2], np.cos(q[:, 2:3]), np.sin(q[:, 2:3])]
        if layout.linearize:
            cols.append(np.zeros((K1, 2 * layout.nx)))
    for d in layout.decls:
        if d.param_width(layout):
            cols.append(np.asarray(d.params(reference, t, layout), dtype=float))
    block = np.hstack(cols)
    if layout.cbf:
        block = np.hstack([block, np.vstack([block[1:], block[-1:]])])
    return block


def add_terms(formulation: Geometry, ocp: OCP, layout: Layout, spec: Any = None) -> OCP:
    """The OCP with every declaration's terms appended, then every guidance term.

    Args:
        formulation: The formulation (its :meth:`relative_pose` gives the geometry).
        ocp: Its OCP, on a model extended by :func:`extend_model` (input-lag states may
            follow the formulation's state).
        layout: The parameter layout.
        spec: The spec being built (the terms' hooks read it), or ``None``.

    Returns:
        The OCP with the new terms (names: each kind's, e.g. ``rate_limit``,
        ``corridor``, ``obstacle_j`` with ``j`` the index among the keep-outs).
    """
    ctx = TermContext(formulation, ocp, layout, spec)
    terms: list[Any] = []
    for i, d in enumerate(layout.decls):
        terms += d.terms(ctx.at(i))
    for i, d in enumerate(layout.decls):
        terms += d.guidance_terms(ctx.at(i))
    return ocp.add(*terms)
