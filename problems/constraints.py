r"""Constraints declared in a spec, turned into OCP terms for each formulation.

A spec's ``constraints`` field holds small frozen declarations (or dicts/TOML tables with a
``kind`` key):

* ``rate_limit`` — ``|u_k - u_{k-1}| ≤ Δu_max dt`` (``Δu_max`` per input, units/s); a
  convex QP stays one;
* ``rate_cost`` — ``Δu_kᵀ W Δu_k``; QP;
* ``corridor`` — ``|e_y| ≤ w`` (lateral offset from the reference, m), optionally
  ``|e_θ| ≤ θ_max``; affine for GMPC;
* ``obstacle`` — ``‖p - c(t)‖ ≥ r + m`` (a circle, its centre moving with velocity ``v``);
  affine for GMPC;
* ``cbf`` — ``h(x_{k+1}) ≥ (1 - γ) h(x_k)`` with ``h = ‖p - c‖ - r - m``; affine for GMPC.

An obstacle's ``detour`` (GMPC) adds soft lateral targets round it
(:func:`detour_targets`), for horizons too short to find the way round.

Each but ``rate_cost`` is hard or soft (``soft = true`` for the default exact L1 penalty,
or ``soft = {l1 = ..., l2 = ...}``).

**Geometry of a formulation.** A formulation that can express corridors and obstacles
gives the robot's pose relative to the reference, ``(t, φ)`` with ``p = p_d + R_d t`` and
``φ`` the heading error (:meth:`problems.base.Formulation.relative_pose`). For GMPC and the
Lie-group NMPC ``Ψ = X_d⁻¹X = Exp(ψ)``, so ``t = V(ψ_θ) ψ_ρ`` and ``φ = ψ_θ``; for the Euler
NMPC ``t = R_dᵀ(p - p_d)``.

**Exact vs affine.** An NLP formulation gets the exact expressions (obstacle:
``‖p - c‖² ≥ (r + m)²``). A convex formulation (GMPC) gets their first-order expansion
about a linearization point ``x̄_k``, a stage parameter the controller fills each step
(GMPC: the previous plan rolled out on the exact error dynamics, with the model's own
rollout ``x̃_k`` of it replacing ``x̄_k`` in ``x - x̄``; :class:`LinearizationUpdate`):
for an obstacle, with ``p̄ = p(x̄)``, ``P̄ = ∂p/∂x(x̄)`` and the unit normal
``n̄ = (p̄ - c)/‖p̄ - c‖`` (or ``(p_d - c)/‖p_d - c‖``, :attr:`Obstacle.normal`),

.. math::

    \bar n^T \big(\bar p + \bar P (x - \tilde x) - c\big) \ge r + m,

affine in the state, so each step stays a convex QP. Since ``n̄ᵀ(p - c) ≤ ‖p - c‖`` for
any unit ``n̄``, the half-plane in ``p`` is inside the free space; the approximations are
``p(x) ≈ p̄ + P̄(x - x̄)``, whose error is bounded in :func:`position_linearization_bound`,
plus the model's sensitivities in place of the exact ones (derivation and measurements:
docs, theory page "Constraints").

**Real-time iterations.** An NLP solved by a real-time iteration (``rti``, ``sqp_rti``)
gets its hard obstacles as the same feasible set written so that a Gauss–Newton step from
a guess inside the keep-out steers round the obstacle instead of stopping in front of it
(:func:`_exact_obstacle`); for the Euler NMPC, whose guess rests on the keep-out's boundary,
also within a band outside it at stages 1..N-1 (:data:`LINE_OF_TRAVEL_BAND`, a feasible set
inside the free space).

**Parameters.** Every per-step datum is a stage parameter, appended to the formulation's
own: the reference pose ``(x_d, y_d, cos θ_d, sin θ_d)``, the corridor bounds, the obstacle
centres at each stage's time, and (GMPC) the linearization data ``x̄``, ``x̃`` and a detour's
lateral targets (:func:`detour_targets`); a CBF also reads the next stage's block.
Nothing is rebuilt per step.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import casadi as ca
import numpy as np

from gmpc import metrics
from gmpc.errors import ValidationError, unknown_name
from gmpc.ocp import (
    OCP,
    InputRateConstraint,
    InputRateCost,
    PathConstraint,
    Soft,
    StageModel,
)
from gmpc.references import Reference


class Geometry(Protocol):
    """What this module needs of a formulation (:class:`problems.base.Formulation` has it)."""

    name: ClassVar[str]
    constraint_kinds: ClassVar[tuple[str, ...]]

    def relative_pose(self, x: ca.SX, ref: ca.SX) -> tuple[ca.SX, ca.SX]:
        """``(t (2), φ)``: the pose relative to the reference ``(x_d, y_d, cos θ_d, sin θ_d)``."""
        ...

__all__ = ["Geometry", "RateLimit", "RateCost", "Corridor", "Obstacle", "Declaration",
           "KINDS", "NORMALS", "parse", "to_dicts", "check_formulation", "check_start",
           "obstacles_of", "Layout", "extend_model", "add_terms", "stage_params",
           "LinearizationUpdate", "rollout_function", "evaluate", "position_linearization_bound",
           "REAL_TIME_SOLVERS", "LINE_OF_TRAVEL_SHELL", "LINE_OF_TRAVEL_BAND",
           "detour_targets", "DETOUR_WEIGHT"]


def _soft(field: str, value: Any) -> Soft | None:
    if value is None or value is False:
        return None
    if value is True:
        return Soft()
    if isinstance(value, Soft):
        return value
    if isinstance(value, dict):
        bad = sorted(set(value) - {"l1", "l2"})
        if bad:
            raise ValidationError(f"{field}.soft", f"unknown keys {bad}; valid: l1, l2")
        return Soft(**value)
    raise ValidationError(f"{field}.soft", f"must be true/false or {{l1, l2}}, got {value!r}")


def _pair(field: str, value: Any) -> tuple[float, float]:
    try:
        a = np.broadcast_to(np.asarray(value, dtype=float), (2,))
    except (TypeError, ValueError) as exc:
        raise ValidationError(field, f"expected 2 numbers, got {value!r}") from exc
    if not np.all(np.isfinite(a)):
        raise ValidationError(field, f"must be finite, got {a.tolist()}")
    return float(a[0]), float(a[1])


def _number(field: str, value: Any, *, low: float = 0.0, strict: bool = False) -> float:
    ok = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
    v = float(value) if ok else math.nan
    if not (math.isfinite(v) and (v > low if strict else v >= low)):
        rel = ">" if strict else ">="
        raise ValidationError(field, f"must be a finite number {rel} {low:g}, got {value!r}")
    return v


@dataclass(frozen=True)
class RateLimit:
    """Input-rate limit ``|u_k - u_{k-1}| ≤ max_rate dt`` (``u_{-1}``: the last applied input).

    Attributes:
        max_rate: ``(Δμ_max, Δω_max)`` in m/s² and rad/s² (> 0; ``inf`` = no limit).
        soft: ``None`` (hard) or a :class:`~gmpc.ocp.Soft` penalty.
    """

    max_rate: tuple[float, float]
    soft: Soft | None = None
    kind = "rate_limit"

    def __post_init__(self) -> None:
        try:
            r = np.broadcast_to(np.asarray(self.max_rate, dtype=float), (2,))
        except (TypeError, ValueError) as exc:
            raise ValidationError("constraints.rate_limit.max_rate",
                                  f"expected 2 numbers, got {self.max_rate!r}") from exc
        if np.any(~(r > 0)):
            raise ValidationError("constraints.rate_limit.max_rate",
                                  f"must be > 0 per input (units/s), got {r.tolist()}")
        object.__setattr__(self, "max_rate", (float(r[0]), float(r[1])))


@dataclass(frozen=True)
class RateCost:
    """Input-rate cost ``Δu_kᵀ W Δu_k`` (``W`` diagonal ``(w_μ, w_ω)``, >= 0)."""

    weight: tuple[float, float]
    kind = "rate_cost"

    def __post_init__(self) -> None:
        w = _pair("constraints.rate_cost.weight", self.weight)
        if min(w) < 0:
            raise ValidationError("constraints.rate_cost.weight", f"must be >= 0, got {list(w)}")
        object.__setattr__(self, "weight", w)


@dataclass(frozen=True)
class Corridor:
    """A corridor around the reference path: ``|e_y| ≤ half_width`` (and ``|e_θ| ≤ heading``).

    ``e_y`` is the robot's lateral offset in the reference pose's body frame (m), ``e_θ``
    the heading error (rad).

    Attributes:
        half_width: Half width ``w`` (m), >= 0.
        heading: Heading bound (rad), >= 0, or ``None`` for none.
        soft: ``None`` (hard) or a :class:`~gmpc.ocp.Soft` penalty.
    """

    half_width: float
    heading: float | None = None
    soft: Soft | None = None
    kind = "corridor"

    def __post_init__(self) -> None:
        object.__setattr__(self, "half_width",
                           _number("constraints.corridor.half_width", self.half_width))
        if self.heading is not None:
            object.__setattr__(self, "heading",
                               _number("constraints.corridor.heading", self.heading))


@dataclass(frozen=True)
class Obstacle:
    """A circular obstacle ``‖p - c(t)‖ ≥ radius + margin``, ``c(t) = centre + velocity t``.

    With ``gamma`` it is the discrete-time control barrier function condition
    ``h(x_{k+1}) ≥ (1 - γ) h(x_k)`` with ``h = ‖p - c‖ - radius - margin`` (kind ``cbf``).

    Attributes:
        centre: ``(x, y)`` at ``t = 0`` (m, world frame).
        radius: Radius (m), > 0.
        margin: Safety margin (m), >= 0.
        velocity: ``(v_x, v_y)`` (m/s); zero = static.
        gamma: CBF decay rate in ``(0, 1]``, or ``None`` for the distance constraint.
        soft: ``None`` (hard) or a :class:`~gmpc.ocp.Soft` penalty.
        normal: Convex formulations only — where the half-plane's normal comes from:
            ``prediction`` (from the centre to the predicted position; the tightest
            half-plane, but a robot heading straight at the centre can stall in front
            of it) or ``reference`` (to the reference position: the half-planes turn with
            the reference and sweep the robot round on the reference's side, but are
            conservative while the reference is deep inside the obstacle).
        detour: Convex formulations only — a planned detour round the obstacle: where
            the reference passes within ``radius + 2 margin`` of the centre, a soft
            lateral target (weight :data:`DETOUR_WEIGHT`) moves the plan to the side
            opposite to the centre's offset, by ``radius + 2 margin`` from the centre at
            the closest approach, ramped in and out over ``detour`` metres of reference
            path (> 0); ``None`` = none. For horizons too short to hold the way round
            (the paper's N = 10), where the robot would otherwise stop in front of an
            obstacle on its path.
    """

    centre: tuple[float, float]
    radius: float
    margin: float = 0.0
    velocity: tuple[float, float] = (0.0, 0.0)
    gamma: float | None = None
    soft: Soft | None = None
    normal: str = "prediction"
    detour: float | None = None

    @property
    def kind(self) -> str:
        """``obstacle`` or ``cbf``."""
        return "obstacle" if self.gamma is None else "cbf"

    def __post_init__(self) -> None:
        f = f"constraints.{self.kind}"
        object.__setattr__(self, "centre", _pair(f"{f}.centre", self.centre))
        object.__setattr__(self, "velocity", _pair(f"{f}.velocity", self.velocity))
        object.__setattr__(self, "radius", _number(f"{f}.radius", self.radius, strict=True))
        object.__setattr__(self, "margin", _number(f"{f}.margin", self.margin))
        if self.gamma is not None:
            g = _number(f"{f}.gamma", self.gamma, strict=True)
            if g > 1:
                raise ValidationError(f"{f}.gamma", f"must be in (0, 1], got {g}")
            object.__setattr__(self, "gamma", g)
        if self.normal not in NORMALS:
            raise unknown_name(f"{f}.normal", str(self.normal), NORMALS)
        if self.detour is not None:
            object.__setattr__(self, "detour",
                               _number(f"{f}.detour", self.detour, strict=True))

    @property
    def keep_out(self) -> float:
        """``radius + margin`` (m)."""
        return self.radius + self.margin

    def centre_at(self, t: Any) -> np.ndarray:
        """Centre ``(..., 2)`` at times ``t`` (s)."""
        t = np.asarray(t, dtype=float)
        return np.asarray(self.centre) + t[..., None] * np.asarray(self.velocity)


#: Quadratic weight of a detour's lateral target (per m², per stage): 500 times the default
#: position weight, so the plan follows the detour rather than the reference behind it.
DETOUR_WEIGHT = 1e7

#: Sources of an obstacle half-plane's normal (:attr:`Obstacle.normal`).
NORMALS = ("prediction", "reference")
Declaration = RateLimit | RateCost | Corridor | Obstacle
#: Declaration kinds and their TOML keys (besides ``kind``).
KINDS: dict[str, tuple[type, tuple[str, ...]]] = {
    "rate_limit": (RateLimit, ("max_rate", "soft")),
    "rate_cost": (RateCost, ("weight",)),
    "corridor": (Corridor, ("half_width", "heading", "soft")),
    "obstacle": (Obstacle, ("centre", "radius", "margin", "velocity", "soft", "normal",
                            "detour")),
    "cbf": (Obstacle, ("centre", "radius", "margin", "velocity", "gamma", "soft", "normal",
                       "detour")),
}


def _from_dict(i: int, d: dict[str, Any]) -> Declaration:
    field = f"constraints[{i}]"
    kind = d.get("kind")
    if kind not in KINDS:
        raise unknown_name(f"{field}.kind", str(kind), KINDS)
    cls, keys = KINDS[kind]
    bad = sorted(set(d) - set(keys) - {"kind"})
    if bad:
        raise ValidationError(field, f"unknown keys {bad} for kind {kind!r}; valid: "
                                     f"{', '.join(keys)}")
    args = {k: v for k, v in d.items() if k != "kind"}
    if "soft" in args:
        args["soft"] = _soft(f"{field}", args["soft"])
    if kind == "cbf" and "gamma" not in args:
        raise ValidationError(f"{field}.gamma", "a cbf needs gamma in (0, 1]")
    missing = [k for k in keys if k in ("max_rate", "weight", "half_width", "centre", "radius")
               and k not in args]
    if missing:
        raise ValidationError(field, f"kind {kind!r} needs {', '.join(missing)}")
    decl: Declaration = cls(**args)
    return decl


def parse(value: Any) -> tuple[Declaration, ...]:
    """Declarations from a sequence of declarations and/or dicts with a ``kind`` key.

    Raises:
        ValidationError: An unknown kind or key, a bad value (naming the field), more
            than one ``rate_limit``, ``rate_cost`` or ``corridor``.

    Example:
        >>> parse([{"kind": "obstacle", "centre": [1, 0], "radius": 0.1}])[0].keep_out
        0.1

    """
    if value is None:
        return ()
    if isinstance(value, (dict, str)) or not isinstance(value, Sequence):
        raise ValidationError("constraints", f"expected a list of constraint tables, got "
                                             f"{type(value).__name__}")
    out: list[Declaration] = []
    for i, d in enumerate(value):
        if isinstance(d, (RateLimit, RateCost, Corridor, Obstacle)):
            out.append(d)
        elif isinstance(d, dict):
            out.append(_from_dict(i, d))
        else:
            raise ValidationError(f"constraints[{i}]", f"expected a table with a kind "
                                                       f"({', '.join(KINDS)}), got {d!r}")
    for kind in ("rate_limit", "rate_cost", "corridor"):
        if sum(d.kind == kind for d in out) > 1:
            raise ValidationError("constraints", f"at most one {kind!r}")
    return tuple(out)


def to_dicts(decls: Sequence[Declaration]) -> list[dict[str, Any]]:
    """Plain-data tables (TOML-writable) of declarations; :func:`parse` inverts it."""
    out = []
    for d in decls:
        row: dict[str, Any] = {"kind": d.kind}
        for k in KINDS[d.kind][1]:
            v = getattr(d, k)
            if v is None:
                continue
            if isinstance(v, Soft):
                v = {"l1": v.l1, "l2": v.l2}
            elif isinstance(v, tuple):
                v = list(v)
            row[k] = v
        out.append(row)
    return out


def obstacles_of(decls: Sequence[Declaration]) -> list[Obstacle]:
    """The obstacles (both kinds) among declarations, in order."""
    return [d for d in decls if isinstance(d, Obstacle)]


def clearance_now(pose: np.ndarray, t: float, obstacles: Sequence[Obstacle]) -> np.ndarray:
    """Clearance ``‖p - c_j(t)‖ - r_j`` (m) of a pose ``(3, 3)`` to each obstacle, ``(M,)``.

    Negative is a collision; what the plants report after every step.
    """
    return metrics.clearance([pose[:2, 2]], [t], [o.centre for o in obstacles],
                             [o.velocity for o in obstacles], [o.radius for o in obstacles])[0]


def check_formulation(decls: Sequence[Declaration], formulation: Geometry) -> None:
    """Raise one :class:`ValidationError` if ``formulation`` cannot express a declaration."""
    for i, d in enumerate(decls):
        if d.kind not in formulation.constraint_kinds:
            raise ValidationError(
                f"constraints[{i}].kind", f"formulation {formulation.name!r} cannot express "
                f"{d.kind!r}; it takes {', '.join(formulation.constraint_kinds)}")


def check_start(decls: Sequence[Declaration], xy: Any, t: float = 0.0) -> None:
    """Raise if the start position ``xy`` (m) is inside an obstacle (radius + margin)."""
    for i, d in enumerate(decls):
        if isinstance(d, Obstacle):
            c = float(metrics.clearance([xy], [t], [d.centre], [d.velocity], [d.keep_out])[0, 0])
            if c < 0:
                raise ValidationError(
                    f"constraints[{i}].centre", f"obstacle at {list(d.centre)} (radius + "
                    f"margin {d.keep_out:.6g} m) overlaps the start position "
                    f"{list(map(float, xy))} by {-c:.4g} m; move the obstacle or the start")


# ---------------------------------------------------------------------------- layout
class Layout:
    """Where the constraint data sit in the stage-parameter vector.

    The block of one stage is ``[x_d, y_d, cos θ_d, sin θ_d]``, then ``[w, θ_max]`` for a
    corridor, then ``[c_x, c_y]`` per obstacle, then, when the formulation is convex, the
    linearization point ``x̄`` and the model's own prediction ``x̃`` of it (``nx`` each,
    :class:`LinearizationUpdate`), then ``[σ, b]`` per obstacle with a detour
    (:func:`detour_targets`); a CBF appends the block of the next stage. The
    columns follow the formulation's own ``np`` parameters.

    Args:
        decls: The declarations.
        np0: The formulation's own stage-parameter count.
        nx: Its state dimension (without input-lag states).
        linearize: Whether geometric constraints are linearized (a convex formulation).
        real_time: Whether an NLP is solved by a real-time iteration
            (:data:`REAL_TIME_SOLVERS`): its hard obstacles are written for a Gauss–Newton
            step (:func:`_exact_obstacle`); a converged NLP solver keeps the smooth
            ``‖p - c‖² ≥ (r + m)²`` (same feasible set and solutions).
    """

    def __init__(self, decls: Sequence[Declaration], np0: int, nx: int, linearize: bool,
                 real_time: bool = False) -> None:
        self.decls = tuple(decls)
        self.real_time = real_time and not linearize
        self.np0, self.nx = np0, nx
        self.corridor = next((d for d in decls if isinstance(d, Corridor)), None)
        self.obstacles = obstacles_of(decls)
        self.geometric = self.corridor is not None or bool(self.obstacles)
        self.linearize = linearize and self.geometric
        self.cbf = any(o.gamma is not None for o in self.obstacles)
        size = 0
        if self.geometric:
            size = 4 + (2 if self.corridor else 0) + 2 * len(self.obstacles)
            size += 2 * nx if self.linearize else 0
        #: indices (among the obstacles) of those with a detour (convex formulations)
        self.detours = ([j for j, o in enumerate(self.obstacles) if o.detour is not None]
                        if self.linearize else [])
        if self.geometric:
            size += 2 * len(self.detours)
        self.block = size
        self.size = size * (2 if self.cbf else 1)

    def offsets(self, next_stage: bool = False) -> dict[str, Any]:
        """Column offsets (in the full stage-parameter vector) of each datum."""
        o = self.np0 + (self.block if next_stage else 0)
        out: dict[str, Any] = {"ref": o}
        o += 4
        if self.corridor:
            out["corridor"] = o
            o += 2
        out["obstacles"] = [o + 2 * j for j in range(len(self.obstacles))]
        o += 2 * len(self.obstacles)
        out["xbar"] = o if self.linearize else None
        out["xlin"] = o + self.nx if self.linearize else None
        if self.linearize:
            o += 2 * self.nx
        out["detour"] = {j: o + 2 * i for i, j in enumerate(self.detours)}
        return out


def extend_model(model: StageModel, layout: Layout) -> StageModel:
    """The stage model with the constraint parameters appended to ``p``."""
    if not layout.size:
        return model
    extra = ca.SX.sym("pc", layout.size)
    names = tuple(f"constraint_{i}" for i in range(layout.size))
    return dataclasses.replace(model, p=ca.vertcat(model.p, extra),
                               param_names=model.param_names + names)


class _Stage:
    """Symbolic geometric data of one stage block (reference pose, bounds, centres, x̄)."""

    def __init__(self, p: ca.SX, layout: Layout, next_stage: bool) -> None:
        o = layout.offsets(next_stage)
        r = o["ref"]
        self.ref = p[r:r + 4]
        self.corridor = p[o["corridor"]:o["corridor"] + 2] if "corridor" in o else None
        self.centres = [p[j:j + 2] for j in o["obstacles"]]
        self.xbar = p[o["xbar"]:o["xbar"] + layout.nx] if o["xbar"] is not None else None
        self.xlin = p[o["xlin"]:o["xlin"] + layout.nx] if o["xlin"] is not None else None
        self.detour = {j: p[c:c + 2] for j, c in o["detour"].items()}


def _world(formulation: Geometry, x: ca.SX, ref: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """``(p (2), t_y, φ)``: world position, lateral offset and heading error of ``x``."""
    t, phi = formulation.relative_pose(x, ref)
    c, s = ref[2], ref[3]
    p = ca.vertcat(ref[0] + c * t[0] - s * t[1], ref[1] + s * t[0] + c * t[1])
    return p, t[1], phi


def _linear(expr: ca.SX, x: ca.SX, st: _Stage) -> ca.SX:
    """``expr(x̄) + ∇expr(x̄) (x - x̃)``: the expansion about ``x̄``, affine in ``x``.

    ``x̄`` is the exact rollout of the guess and ``x̃`` the model's prediction of the same
    guess (parameters): the model's ``x - x̃`` is the first-order change of the exact state.
    """
    assert st.xbar is not None and st.xlin is not None
    J = ca.jacobian(expr, x)
    at = ca.substitute([expr, J], [x], [st.xbar])
    return at[0] + ca.mtimes(at[1], x - st.xlin)


def _h_obstacle(formulation: Geometry, x: ca.SX, st: _Stage, j: int, ob: Obstacle,
                layout: Layout) -> ca.SX:
    """Barrier ``h = ‖p - c‖ - r - m`` (exact) or its half-plane form about ``x̄`` (affine)."""
    p, _, _ = _world(formulation, x, st.ref)
    c = st.centres[j]
    keep_out = ob.keep_out
    if not layout.linearize:
        d = p - c
        return ca.sqrt(ca.dot(d, d) + 1e-12) - keep_out
    assert st.xbar is not None
    # the normal points from the centre to the predicted or the reference position
    d = (st.ref[:2] if ob.normal == "reference" else ca.substitute(p, x, st.xbar)) - c
    dist = ca.sqrt(ca.dot(d, d))
    left = ca.vertcat(-st.ref[3], st.ref[2])  # left of the reference heading
    n = ca.if_else(dist > 1e-9, d / ca.fmax(dist, 1e-9), left)
    return ca.dot(n, _linear(p, x, st) - c) - keep_out


#: NLP solvers that take one or a few Gauss–Newton steps per control step from the shifted
#: plan (``rti``: the fused RTI; ``sqp_rti``: CasADi's SQP, one iteration): a hard obstacle
#: is written for their linearization (:func:`_exact_obstacle`).
REAL_TIME_SOLVERS = ("rti", "sqp_rti")
#: Hard obstacle of a real-time iteration: a guess point deeper inside the keep-out than
#: this fraction of its line-of-travel deficit ``r + m - |ℓ|`` takes the line-of-travel
#: branch (:func:`_exact_obstacle`). Measured (Lie NMPC, N = 30, the obstacles experiments
#: on the circle and the butterfly): the ``rti`` solver passes both with no failed step
#: from 0.02 to 0.1 (0.01: 139 failed steps on the butterfly; 0.3 stalls on the circle
#: like the plain distance); ``sqp_rti`` is more sensitive (0.02 and 0.1 stall on the
#: circle, 0.05 fails one butterfly step); 0.03 passes all four.
LINE_OF_TRAVEL_SHELL = 0.03
#: Hard obstacle of a real-time iteration on a formulation whose state is the world pose
#: (the Euler NMPC, its ``line_of_travel_band``): within this distance (m) outside the
#: keep-out the line-of-travel branch is taken too, at stages 1..N-1
#: (:func:`_exact_obstacle`, :func:`add_terms`). Measured (Euler NMPC, N = 30, the
#: obstacles experiment's circle and the butterfly with its two obstacles; heading
#: weight 20 with exact arcs and the defaults; ``rti`` with and without adaptive
#: iterations (tol 5e-3, at most 8) and ``sqp_rti``: 12 runs): 5 mm to 2 cm pass all 12
#: with clearance >= 4.9 mm and 6-10 failed steps in all (none on the experiment's
#: weights); 3 mm and 1 mm collide on the butterfly (RTI, heading weight 20: -25 mm,
#: 137 failed steps), as does 5 mm at stage N too (-4.7 mm, 290).
LINE_OF_TRAVEL_BAND = 0.01


def _exact_obstacle(formulation: Geometry, x: ca.SX, st: _Stage, j: int,
                    ob: Obstacle, band: float = 0.0) -> ca.SX:
    r"""A hard obstacle for a real-time iteration, ``h(x) ≥ 0`` ⇒ ``‖p - c‖ ≥ r + m`` (m).

    Outside the keep-out (and in a thin shell inside it) ``h = ‖p - c‖ - (r + m)``, the
    exact distance; deeper inside ``h = |ℓ| - (r + m)`` with ``ℓ = l_θᵀ(p - c)`` the
    distance from the centre to the robot's line of travel (``l_θ`` the unit normal to
    its heading): also negative there (``|ℓ| ≤ ‖p - c‖``), so the feasible set, the value
    and the gradient wherever a solution can lie, hence every NLP's solutions and KKT
    points, are those of the distance constraint. The branch is taken where
    ``r + m - ‖p - c‖ > α (r + m - |ℓ|)`` (:data:`LINE_OF_TRAVEL_SHELL` ``= α``).

    Why: a Gauss–Newton step (the ``rti`` solver, SQP-RTI) linearizes the distance at a
    guess point inside the keep-out into the tangent half-plane facing that point. When
    the guess first runs into an obstacle on the path, that half-plane faces the robot:
    the step stops the plan in front of the obstacle instead of steering round it, and a
    stopped plan never recovers (at zero speed the linearized position does not depend
    on the heading), so the robot waited while the reference drove up to 0.49 m ahead
    (Fig. 6 obstacles, Lie NMPC). The line-of-travel branch linearizes into
    ``|ℓ̄| + ∇|ℓ|(x - x̄) ≥ r + m``: move sideways and turn the heading so that the line
    of travel clears the obstacle. A soft obstacle keeps the smooth squared form (its
    slack measures the penetration, and a branch inside would make it jump).

    With ``band = b > 0`` (m; the Euler NMPC's stages 1..N-1,
    :data:`LINE_OF_TRAVEL_BAND`) the branch is taken also where ``‖p - c‖ < r + m + b``.
    The Euler NMPC's state is the world pose: its shifted guess keeps each planned pose
    where it was in the world (the tail repeats the last one), so a plan that runs into
    an obstacle rests on the keep-out's boundary, never inside the shell; and at the
    boundary every constraint with the exact feasible set linearizes into the tangent
    half-plane (a function zero on the whole circle for every heading has no heading
    derivative there), so the plan slid along it and came to rest in front of the
    obstacle (the experiment's heading weight 20: 629 infeasible steps, −33 mm). The
    Lie NMPC's tail repeats the error to the moving reference, so it enters the
    keep-out and the shell sees it. With the band the feasible set is
    ``‖p - c‖ ≥ r + m + b`` or ``|ℓ| ≥ r + m``, inside the free space
    (``|ℓ| ≤ ‖p - c‖``): within ``b`` of the keep-out the robot's line of travel must
    clear it, which the step reaches by turning, also at rest.
    """
    p, _, phi = _world(formulation, x, st.ref)
    v = p - st.centres[j]
    c, s = st.ref[2], st.ref[3]  # heading θ = θ_d + φ
    normal = ca.vertcat(-(s * ca.cos(phi) + c * ca.sin(phi)), c * ca.cos(phi) - s * ca.sin(phi))
    line = ca.fabs(ca.dot(normal, v)) - ob.keep_out
    dist = ca.sqrt(ca.dot(v, v) + 1e-12) - ob.keep_out
    branch = LINE_OF_TRAVEL_SHELL * line > dist
    if band > 0:
        branch = ca.logic_or(branch, dist < band)
    return ca.if_else(branch, line, dist)


def _banded_obstacle(formulation: Geometry, x: ca.SX, st: _Stage, j: int, ob: Obstacle,
                     band: float, tail: ca.SX, horizon: int) -> list[PathConstraint]:
    """``obstacle_j`` at stages 1..N-1 with the band, ``obstacle_j_tail`` (``tail``) at N."""
    out = []
    if horizon > 1:
        out.append(PathConstraint(f"obstacle_{j}",
                                  _exact_obstacle(formulation, x, st, j, ob, band), lb=0.0,
                                  ub=np.inf, stages=tuple(range(1, horizon))))
    out.append(PathConstraint(f"obstacle_{j}_tail", tail, lb=0.0, ub=np.inf,
                              stages=(horizon,)))
    return out


def add_terms(formulation: Geometry, ocp: OCP, layout: Layout) -> OCP:
    """The OCP with the declared terms appended (rate terms, corridor, obstacles, CBFs).

    Args:
        formulation: The formulation (its :meth:`relative_pose` gives the geometry).
        ocp: Its OCP, on a model extended by :func:`extend_model` (input-lag states may
            follow the formulation's state).
        layout: The parameter layout.

    Returns:
        The OCP with the new terms; term names are ``rate_limit``, ``rate_cost``,
        ``corridor``, ``corridor_heading``, ``obstacle_j`` / ``cbf_j`` (``j`` the index
        among the obstacles), and ``obstacle_j_tail`` for stage N of a real-time
        iteration's hard obstacle on a formulation with a ``line_of_travel_band``
        (``obstacle_j`` then holds stages 1..N-1 with the band).

    """
    m = ocp.model
    x = m.x[:layout.nx]
    terms: list[Any] = []
    here = _Stage(m.p, layout, False) if layout.geometric else None
    for d in layout.decls:
        if isinstance(d, RateLimit):
            terms.append(InputRateConstraint(d.max_rate, name="rate_limit", soft=d.soft))
        elif isinstance(d, RateCost):
            terms.append(InputRateCost(np.diag(d.weight), name="rate_cost"))
        elif isinstance(d, Corridor):
            assert here is not None and here.corridor is not None
            _, ty, phi = _world(formulation, x, here.ref)
            if layout.linearize:
                ty, phi = _linear(ty, x, here), _linear(phi, x, here)
            w, hmax = here.corridor[0], here.corridor[1]
            terms.append(PathConstraint("corridor", ca.vertcat(w - ty, w + ty), lb=0.0,
                                        ub=np.inf, soft=d.soft))
            if d.heading is not None:
                terms.append(PathConstraint("corridor_heading", ca.vertcat(hmax - phi,
                                                                           hmax + phi),
                                            lb=0.0, ub=np.inf, soft=d.soft))
    assert here is not None or not layout.obstacles
    for j, ob in enumerate(layout.obstacles):
        assert here is not None
        h = _h_obstacle(formulation, x, here, j, ob, layout)
        if ob.gamma is None:
            if not layout.linearize:
                if layout.real_time and ob.soft is None:
                    band = float(getattr(formulation, "line_of_travel_band", 0.0))
                    h = _exact_obstacle(formulation, x, here, j, ob)
                    if band > 0:
                        # stages 1..N-1 with the band; stage N, whose guess repeats the
                        # last planned pose, without (LINE_OF_TRAVEL_BAND)
                        terms += _banded_obstacle(formulation, x, here, j, ob, band, h,
                                                  ocp.horizon)
                        continue
                else:  # exact, smooth form ‖p - c‖² ≥ (r + m)²
                    p, _, _ = _world(formulation, x, here.ref)
                    dd = p - here.centres[j]
                    h = ca.dot(dd, dd) - ob.keep_out ** 2
            terms.append(PathConstraint(f"obstacle_{j}", h, lb=0.0, ub=np.inf, soft=ob.soft))
        else:
            nxt = _Stage(m.p, layout, True)
            x_next = m.f[:layout.nx]
            h_next = ca.substitute(_h_obstacle(formulation, x, nxt, j, ob, layout),
                                   x, x_next)
            terms.append(PathConstraint(f"cbf_{j}", h_next - (1.0 - ob.gamma) * h, lb=0.0,
                                        ub=np.inf, stages=tuple(range(ocp.horizon)),
                                        soft=ob.soft))
    if layout.detours:  # σ (b - t_y) ≥ 0, softly: the lateral target of a planned detour
        assert here is not None
        _, ty, _ = _world(formulation, x, here.ref)
        ty = _linear(ty, x, here)
        for j in layout.detours:
            side, b = here.detour[j][0], here.detour[j][1]
            terms.append(PathConstraint(f"detour_{j}", side * (b - ty), lb=0.0, ub=np.inf,
                                        soft=Soft(l1=0.0, l2=DETOUR_WEIGHT)))
    return ocp.add(*terms)


def stage_params(layout: Layout, reference: Reference) -> np.ndarray:
    """The constraint columns of the stage parameters, ``(K + 1, layout.size)``.

    Row ``k`` holds the data of time ``t_k = k dt``: the reference pose, the corridor
    bounds, the obstacle centres ``c + v t_k`` and a zero linearization point (the
    reference; the controller overwrites it each step, :class:`LinearizationUpdate`).
    """
    q = reference.xytheta
    K1 = q.shape[0]
    if not layout.size:
        return np.zeros((K1, 0))
    t = np.arange(K1) * reference.dt
    cols = [q[:, :2], np.cos(q[:, 2:3]), np.sin(q[:, 2:3])]
    if layout.corridor is not None:
        hmax = layout.corridor.heading if layout.corridor.heading is not None else 1e3
        cols.append(np.tile([layout.corridor.half_width, hmax], (K1, 1)))
    cols += [ob.centre_at(t) for ob in layout.obstacles]
    if layout.linearize:
        cols.append(np.zeros((K1, 2 * layout.nx)))
    for j in layout.detours:
        ob = layout.obstacles[j]
        assert ob.detour is not None
        cols.append(detour_targets(q, ob.centre_at(t), ob.keep_out, ob.margin, ob.detour))
    block = np.hstack(cols)
    if layout.cbf:
        block = np.hstack([block, np.vstack([block[1:], block[-1:]])])
    return block


def detour_targets(q: np.ndarray, centre: np.ndarray, keep_out: float, margin: float,
                   ramp: float) -> np.ndarray:
    r"""The detour's stage data ``(σ_k, b_k)``, ``(K + 1, 2)``: soft ``σ_k (b_k - t_y) ≥ 0``.

    Each closest approach of the reference to the centre within ``R = keep_out + margin``
    (a local minimum of the distance, at step ``m``, where the centre is ``e_m`` left of
    the reference) gets a lateral target on the other side, ``σ = sign(e_m)``:
    ``b_k = e_m - σ R β_k`` with the ramp ``β_k = clip(1 - (|s_k - s_m| - keep_out) /
    ramp, 0, 1)`` in the arc length ``s`` of the reference (1 within ``keep_out`` of the
    closest approach); at ``β = 1`` the plan is asked to be ``R`` from the centre, beyond
    the keep-out. Where no approach is near, ``σ = 0`` (the term is void).

    Args:
        q: Reference poses ``(K + 1, 3)``.
        centre: The centre at each step ``(K + 1, 2)`` (m).
        keep_out: ``radius + margin`` (m).
        margin: The obstacle's margin (m).
        ramp: Ramp length (m of reference path), > 0.

    Example:
        >>> q = np.column_stack([np.linspace(0, 1, 101), np.zeros(101), np.zeros(101)])
        >>> sb = detour_targets(q, np.tile([0.5, 0.015], (101, 1)), 0.045, 0.005, 0.2)
        >>> sb[50].round(3).tolist(), sb[0].tolist()
        ([1.0, -0.035], [0.0, 0.0])

    """
    seg = np.linalg.norm(np.diff(q[:, :2], axis=0), axis=1)
    s_arc = np.concatenate([[0.0], np.cumsum(seg)])
    d = np.asarray(centre) - q[:, :2]
    dist = np.linalg.norm(d, axis=1)
    lat = -np.sin(q[:, 2]) * d[:, 0] + np.cos(q[:, 2]) * d[:, 1]
    R = keep_out + margin
    prev, nxt = np.r_[np.inf, dist[:-1]], np.r_[dist[1:], np.inf]
    side, b, best = np.zeros(len(q)), np.zeros(len(q)), np.zeros(len(q))
    for m in np.flatnonzero((dist < R) & (dist <= prev) & (dist < nxt)):
        sg = 1.0 if lat[m] >= 0 else -1.0
        ramped = np.clip(1.0 - (np.abs(s_arc - s_arc[m]) - keep_out) / ramp, 0.0, 1.0)
        take = ramped > best
        best = np.where(take, ramped, best)
        side = np.where(take, sg, side)
        b = np.where(take, lat[m] - sg * R * ramped, b)
    return np.column_stack([side, b])


def rollout_function(model: StageModel, exact: StageModel, horizon: int,
                     initial: Any = None) -> ca.Function:
    """``(x₀, U, P) → (X̄, X̃)``: a guess rolled out on the exact dynamics and on the model.

    Args:
        model: The convex formulation's (affine) stage model, ``np0`` parameters.
        exact: The exact dynamics on the same variables and parameters.
        horizon: ``N``.
        initial: ``(pose, ref_pose_inv) → x₀`` on CasADi 3x3 matrices (the formulation's
            :meth:`initial_state`), or ``None``.

    Returns:
        A CasADi function of ``x₀`` ``(nx,)`` — or, with ``initial``, of the measured pose
        and the reference pose's inverse (3x3 each, given row-major) and the states that
        follow the formulation's (input lag) — then ``U`` ``(nu, N)``, ``P`` ``(np0, N)``,
        giving ``X̄`` and ``X̃`` ``(nx, N + 1)`` (column 0 is ``x₀`` in both).
    """
    x0 = ca.SX.sym("x0", model.nx)
    args = [x0]
    if initial is not None:
        pose, inv = ca.SX.sym("pose", 3, 3), ca.SX.sym("ref_inv", 3, 3)
        psi0 = initial(pose.T, inv.T)  # a row-major buffer is the transpose, column-major
        extra = ca.SX.sym("extra", model.nx - psi0.numel())
        x0, args = ca.vertcat(psi0, extra), [pose, inv, extra]
    U = ca.SX.sym("U", model.nu, horizon)
    P = ca.SX.sym("P", model.np, horizon)
    f_lin = ca.Function("f_lin", [model.x, model.u, model.p], [model.f])
    f_ex = ca.Function("f_exact", [exact.x, exact.u, exact.p], [exact.f])
    xb, xl = [x0], [x0]
    for k in range(horizon):
        xb.append(f_ex(xb[-1], U[:, k], P[:, k]))
        xl.append(f_lin(xl[-1], U[:, k], P[:, k]))
    return ca.Function("constraint_rollout", [*args, U, P],
                       [ca.horzcat(*xb), ca.horzcat(*xl)])


class LinearizationUpdate:
    r"""Writes the linearization data ``(x̄_k, x̃_k)`` of a window from a guess.

    With a :func:`rollout_function` (GMPC: its exact error dynamics,
    :meth:`problems.base.Formulation.exact_model`), the guess ``Ū`` — the last successful
    plan shifted to this step, tail repeated, or the reference inputs when there is
    none — is rolled out from the measured ``x₀`` on the exact dynamics (``x̄_k``, where
    the constraint is expanded and the half-plane's normal taken) and on the model
    (``x̃_k``). The QP's constraint at stage ``k`` is then
    ``g(x̄_k) + ∇g(x̄_k)(x_k - x̃_k)``: exact at the guess, first order in the change
    ``U - Ū`` with the model's sensitivities (the exact model's error is corrected,
    only its sensitivities are approximated).

    Without one (or without ``x₀``), ``x̄_k = x̃_k = x_{k+1}`` of the last successful
    prediction (shifted, the last state repeated), or the reference (``0``) when there
    is none. The next-stage copy a CBF reads is shifted once more.

    Args:
        layout: The parameter layout (``layout.linearize`` must be true).
        rollout: The rollout function, or ``None``.
    """

    def __init__(self, layout: Layout, rollout: ca.Function | None = None) -> None:
        self.layout = layout
        self.rollout = rollout
        if rollout is not None:  # zero-copy calls on bound arrays (no numpy -> DM conversion)
            n_in = rollout.n_in()
            self._from_pose = n_in == 5
            N = rollout.size2_in(n_in - 2)
            self._x0 = np.zeros(rollout.size1_in(0) if not self._from_pose else 0)
            self._pose, self._inv = np.zeros((3, 3)), np.zeros((3, 3))
            self._extra = np.zeros(rollout.size1_in(2) if self._from_pose else 0)
            self._U = np.zeros((N, rollout.size1_in(n_in - 2)))
            self._P = np.zeros((N, rollout.size1_in(n_in - 1)))
            nx0 = rollout.size1_out(0)
            self._xb, self._xl = np.zeros((N + 1, nx0)), np.zeros((N + 1, nx0))
            self._buf, self._eval = rollout.buffer()
            ins = ((self._pose, self._inv, self._extra) if self._from_pose else (self._x0,))
            for i, a in enumerate((*ins, self._U, self._P)):
                self._buf.set_arg(i, memoryview(a))  # type: ignore[call-arg,arg-type]
            for i, a in enumerate((self._xb, self._xl)):
                self._buf.set_res(i, memoryview(a))  # type: ignore[call-arg,arg-type]
        o = layout.offsets()
        self.cols = slice(o["xbar"], o["xbar"] + layout.nx)
        self.lin_cols = slice(o["xlin"], o["xlin"] + layout.nx)
        self.next_cols = self.next_lin_cols = None
        if layout.cbf:
            n = layout.offsets(True)
            self.next_cols = slice(n["xbar"], n["xbar"] + layout.nx)
            self.next_lin_cols = slice(n["xlin"], n["xlin"] + layout.nx)

    def __call__(self, params: np.ndarray, x_pred: np.ndarray | None,
                 x0: Any = None, u_guess: np.ndarray | None = None) -> np.ndarray:
        """A copy of the window ``params`` ``(N + 1, np)`` with ``x̄`` and ``x̃`` filled.

        Args:
            params: The stage parameters of the window.
            x_pred: The last successful predicted states ``(N + 1, nx')`` (``nx' >= nx``)
                or ``None`` (cold: the reference); used without a rollout.
            x0: The initial state ``(nx',)`` of this step (with any input-lag states), or,
                for a rollout built with ``initial``, ``(pose, ref_pose_inv, extra)``
                (3x3, 3x3, the input-lag states).
            u_guess: The guess ``Ū`` ``(N, nu)`` for the rollout.
        """
        out = params.copy()
        nx = self.layout.nx
        if self.rollout is not None and x0 is not None and u_guess is not None:
            # column-major (nx, N + 1) outputs are row-major (N + 1, nx) arrays
            if self._from_pose:
                self._pose[:], self._inv[:], self._extra[:] = x0
            else:
                self._x0[:] = x0
            self._U[:] = u_guess
            self._P[:] = params[:len(self._P), :self.layout.np0]
            self._eval()
            out[:, self.cols] = self._xb[:, :nx]
            out[:, self.lin_cols] = self._xl[:, :nx]
        elif x_pred is None:
            out[:, self.cols] = 0.0
            out[:, self.lin_cols] = 0.0
        else:
            out[:-1, self.cols] = x_pred[1:, :nx]
            out[-1, self.cols] = x_pred[-1, :nx]
            out[:, self.lin_cols] = out[:, self.cols]
        if self.next_cols is not None and self.next_lin_cols is not None:
            for here, nxt in ((self.cols, self.next_cols), (self.lin_cols, self.next_lin_cols)):
                out[:-1, nxt] = out[1:, here]
                out[-1, nxt] = out[-1, here]
        return out


def position_linearization_bound(psi: Any, psi_bar: Any) -> float:
    r"""Bound on ``‖t(ψ) - t̄ - T̄(ψ - ψ̄)‖`` (m), ``t(ψ) = V(ψ_θ) ψ_ρ`` (SE(2) Log's translation).

    ``t(ψ)`` is the translation of ``Exp(ψ)``; in complex form ``t = ρ ∫₀¹ e^{isφ} ds``, so
    ``|∂²t/∂φ²| ≤ |ρ|/3``, ``|∂²t/∂φ∂ρ| ≤ 1/2`` and ``∂²t/∂ρ² = 0``. Taylor's theorem on the
    segment from ``ψ̄`` to ``ψ`` gives

    .. math::

        \|t(\psi) - \bar t - \bar T (\psi - \bar\psi)\|
        \le \tfrac{1}{6} \max(|\rho|, |\bar\rho|)\, \delta\phi^2
        + \tfrac{1}{2} |\delta\phi|\, \|\delta\rho\|.

    Args:
        psi: ``(3,)`` state.
        psi_bar: ``(3,)`` linearization point.

    Example:
        >>> round(position_linearization_bound([0.1, 0.0, 0.4], [0.0, 0.0, 0.0]), 4)
        0.0227

    """
    a, b = np.asarray(psi, dtype=float), np.asarray(psi_bar, dtype=float)
    dphi = abs(a[2] - b[2])
    drho = float(np.linalg.norm(a[:2] - b[:2]))
    rho = max(float(np.linalg.norm(a[:2])), float(np.linalg.norm(b[:2])))
    return float(rho * dphi ** 2 / 6.0 + 0.5 * dphi * drho)


def evaluate(decls: Sequence[Declaration], t: Any, pose: Any, pose_ref: Any, u: Any,
             dt: float, u_prev0: Any = (0.0, 0.0)) -> dict[str, np.ndarray]:
    """The declared constraints measured on a run (the plant's poses, not the prediction).

    Args:
        decls: The declarations.
        t: Times ``(T,)`` (s).
        pose: Measured ``(x, y, θ)`` ``(T, 3)``.
        pose_ref: Reference ``(T, 3)``.
        u: Applied inputs ``(T, 2)``.
        dt: Step (s).
        u_prev0: The input before the first step (the robot starts at rest).

    Returns:
        ``clearance`` ``(T, M)`` (m, distance minus radius, < 0 = collision, one column per
        obstacle), ``violation`` ``(T,)`` the largest violation of an obstacle (radius +
        margin, m), corridor (m) or heading bound (rad), ``rate_active`` ``(T,)`` whether a
        rate limit is reached (within 1e-6 relative) and ``rate_violation`` ``(T,)`` its
        excess (units/s).
    """
    pose = np.asarray(pose, dtype=float)
    T = pose.shape[0]
    obs = obstacles_of(decls)
    if obs:
        cl = metrics.clearance(pose[:, :2], t, [o.centre for o in obs],
                               [o.velocity for o in obs], [o.radius for o in obs])
    else:
        cl = np.zeros((T, 0))
    viol = np.zeros(T)
    for j, o in enumerate(obs):
        viol = np.maximum(viol, o.margin - cl[:, j])
    for d in decls:
        if isinstance(d, Corridor):
            viol = np.maximum(viol, np.abs(metrics.lateral_offset(pose, pose_ref))
                              - d.half_width)
            if d.heading is not None:
                viol = np.maximum(viol, metrics.heading_error(pose, pose_ref) - d.heading)
    active, rviol = np.zeros(T, dtype=bool), np.zeros(T)
    for d in decls:
        if isinstance(d, RateLimit):
            rate = np.abs(np.diff(np.vstack([np.asarray(u_prev0, float), u]), axis=0)) / dt
            lim = np.asarray(d.max_rate)
            active = np.any(rate >= lim * (1 - 1e-6), axis=1)
            rviol = np.max(np.maximum(rate - lim, 0.0), axis=1)
    return {"clearance": cl, "violation": np.maximum(viol, 0.0), "rate_active": active,
            "rate_violation": rviol}
