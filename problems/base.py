r"""The small base every formulation module builds on, and the formulation registry.

A formulation writes its stage model ONCE as CasADi SX expressions
(:class:`~gmpc.ocp.StageModel`): the discrete dynamics ``x⁺ = f(x, u, p)`` (integrator
already applied), a state residual ``r_x(x, p)`` and an input residual ``r_u(u, p)``, and
builds the whole optimal control problem from a spec (:meth:`Formulation.ocp`, an
:class:`~gmpc.ocp.OCP`: cost terms and constraints as data). The default is the tracking
problem

.. math::

    \\min_{u_0..u_{N-1}} \\sum_{k=0}^{N-1} r_x(x_k,p_k)^T Q_k r_x(x_k,p_k)
        + r_u(u_k,p_k)^T R_k r_u(u_k,p_k) + r_x(x_N,p_N)^T Q_f r_x(x_N,p_N)

subject to ``x_0 = x_init``, ``x_{k+1} = f(x_k, u_k, p_k)`` and ``u_min <= u_k <= u_max``,
with ``Q_k = Q dt``, ``R_k = R dt`` when the spec scales stage weights by ``dt`` (paper
Remark 1) and ``Q_k = Q``, ``R_k = R`` otherwise (official code). The backends in
:mod:`gmpc.backends` compile any OCP; they never see the formulation.

Per-step data enters only through the parameters: ``x_init`` (from the measured pose and
the reference, :meth:`Formulation.initial_state`) and the stage parameters ``p_k``
(:meth:`Formulation.reference_params`). Registering: decorate the class with
:func:`register`; :func:`get` looks a formulation up by name.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, ClassVar

import casadi as ca
import numpy as np

from gmpc.errors import GMPCError, unknown_name
from gmpc.kinds import registry
from gmpc.kinds import terms as kind_terms
from gmpc.kinds.linearization import LinearizationUpdate, rollout_function
from gmpc.lag import with_input_lag
from gmpc.ocp import OCP, StageModel, is_zero

if TYPE_CHECKING:
    from gmpc.references import Reference
    from gmpc.spec import Spec

__all__ = ["Formulation", "register", "get", "names", "FORMULATIONS", "integrate"]


def integrate(
    rhs: Callable[[Any, Any, Any], Any],
    x: ca.SX,
    u: ca.SX,
    p: ca.SX,
    dt: float,
    method: str,
) -> ca.SX:
    """Discretize a continuous rhs ``ẋ = rhs(x, u, p)`` under a zero-order-held ``u``.

    Args:
        rhs: Continuous dynamics written with CasADi operations.
        x: State symbol.
        u: Input symbol.
        p: Parameter symbol.
        dt: Step (s).
        method: ``euler`` (``x + dt f``), ``rk4`` (classical Runge-Kutta) or ``zoh``
            (exact for rhs affine in x: ``Φ x + Γ`` with ``Φ = e^{A dt}``,
            ``Γ = ∫_0^dt e^{A s} ds b``, series to order 14 — exact to machine precision
            for ``|A dt| < 0.5``).

    Returns:
        The SX expression of ``x⁺``.

    """
    if method == "euler":
        return x + dt * rhs(x, u, p)
    if method == "rk4":
        k1 = rhs(x, u, p)
        k2 = rhs(x + 0.5 * dt * k1, u, p)
        k3 = rhs(x + 0.5 * dt * k2, u, p)
        k4 = rhs(x + dt * k3, u, p)
        return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    if method == "zoh":
        f = rhs(x, u, p)
        A = ca.jacobian(f, x)
        b = ca.substitute(f, x, ca.DM.zeros(x.shape))
        if not is_zero(ca.jacobian(ca.vec(A), x)):
            raise GMPCError("integrator 'zoh' needs dynamics affine in the state")
        n = x.numel()
        Phi, Gam, term = ca.SX.eye(n), ca.SX.eye(n) * dt, ca.SX.eye(n)
        for k in range(1, 15):
            term = ca.mtimes(term, A) * (dt / k)  # (A dt)^k / k!
            Phi = Phi + term
            Gam = Gam + term * (dt / (k + 1))
        return ca.mtimes(Phi, x) + ca.mtimes(Gam, b)
    raise unknown_name("integrator", method, ["euler", "rk4", "zoh"])


class Formulation(ABC):
    """A tracking formulation: symbolic stage model plus its numeric parameter maps.

    Class attributes:
        name: Registry name.
        schemes: Allowed ``spec.scheme`` values; the first is the default.
        integrators: Allowed ``spec.integrator`` values; the first is the default.
        convex: Whether the generated problem is a convex QP (checked symbolically).
        default_Q: Default state weight (diagonal).
        default_R: Default input weight (diagonal).
    """

    name: ClassVar[str]
    schemes: ClassVar[tuple[str, ...]]
    integrators: ClassVar[tuple[str, ...]]
    convex: ClassVar[bool]
    default_Q: ClassVar[tuple[float, ...]]
    default_R: ClassVar[tuple[float, ...]]
    summary: ClassVar[str] = ""
    #: Preferred CasADi solver when the spec names none (``None`` = the backend default).
    default_solver: ClassVar[str | None] = None
    #: Solver options by solver name that the formulation needs by default, merged under
    #: the spec's own ``solver_options`` by :meth:`gmpc.spec.Spec.resolved` (so they are
    #: recorded with the run), e.g. the Euler NMPC's adaptive RTI iterations.
    default_solver_options: ClassVar[dict[str, dict[str, Any]]] = {}
    #: Distance (m) outside an obstacle's keep-out within which a real-time iteration's
    #: hard obstacle takes the line-of-travel branch (:mod:`gmpc.kinds.obstacle`); 0 for
    #: a state that moves with the reference (the Lie NMPC), 1 cm for the Euler NMPC.
    line_of_travel_band: ClassVar[float] = 0.0
    #: What it can take, in one place: the capabilities the declaration kinds and their
    #: keys need (:data:`gmpc.kinds.registry.CAPABILITIES`): ``geometry`` (it gives
    #: :meth:`relative_pose`: corridors and keep-outs), ``linearized`` (a convex QP whose
    #: geometric constraints are expanded about a guess: half-plane options). Which kinds
    #: and keys that admits is derived from the registry (:meth:`supported_kinds`).
    capabilities: ClassVar[frozenset[str]] = frozenset()

    @classmethod
    def supported_kinds(cls, role: str = "constraint") -> tuple[str, ...]:
        """The declaration kinds of ``role`` it can take (from the registry)."""
        table = registry.CONSTRAINTS if role == "constraint" else registry.COSTS
        return tuple(sorted(k for k, c in table.items()
                            if registry.supports(cls.capabilities, c)))

    @abstractmethod
    def model(self, spec: Spec) -> StageModel:
        """The symbolic stage model for a (resolved) spec."""

    def ocp(self, spec: Spec) -> OCP:
        """The whole optimal control problem of a (resolved) spec.

        The default is the library's tracking problem (:meth:`gmpc.ocp.OCP.tracking`):
        state, input and terminal residual costs with the spec's weights and the input
        box, on :meth:`model`, with the spec's input lag put into the model
        (:func:`gmpc.lag.with_input_lag`), and the terms of ``spec.constraints`` and
        ``spec.costs``
        (:func:`gmpc.kinds.terms.add_terms`; their data appended to the stage
        parameters). A formulation that wants more terms overrides this and appends them
        with :meth:`gmpc.ocp.OCP.add`.
        """
        Q, R, Qf = spec.weights(unscaled=True)
        model = self.model(spec)
        assert spec.u_min is not None and spec.u_max is not None  # a resolved spec
        decls = self.declarations(spec)
        layout = kind_terms.Layout(decls, model.np, model.nx, self.convex,
                                   real_time=spec.solver in kind_terms.REAL_TIME_SOLVERS)
        model = kind_terms.extend_model(model, layout)
        if spec.input_lag > 0:
            model = with_input_lag(model, spec.input_lag, spec.dt)
        ocp = OCP.tracking(model, spec.horizon, spec.dt, Q, R, Qf, spec.u_min, spec.u_max,
                           scale_by_dt=spec.scale_by_dt, name=spec.formulation,
                           convex_declared=self.convex)
        return kind_terms.add_terms(self, ocp, layout, spec) if decls else ocp

    @staticmethod
    def declarations(spec: Spec) -> tuple[Any, ...]:
        """The spec's declarations whose terms the OCP gets: its constraints, then its costs."""
        return tuple(spec.constraints) + tuple(spec.costs)

    def constraint_layout(self, spec: Spec) -> kind_terms.Layout:
        """Where the declarations' data sit in the stage parameters (after its own)."""
        base = self.model(spec)
        return kind_terms.Layout(self.declarations(spec), base.np, base.nx, self.convex)

    def stage_params(self, spec: Spec, reference: Reference) -> np.ndarray:
        """Every stage parameter of ``spec``'s OCP for every reference step, ``(K + 1, np)``.

        :meth:`reference_params` followed by the constraint columns
        (:func:`gmpc.kinds.terms.stage_params`; none without constraints).
        """
        own = self.reference_params(reference)
        if not self.declarations(spec):
            return own
        return np.hstack([own, kind_terms.stage_params(self.constraint_layout(spec),
                                                       reference)])

    def param_update(self, spec: Spec) -> LinearizationUpdate | None:
        """The per-step update of the linearization points, or ``None`` when none is needed.

        With an :meth:`exact_model` the points come from rolling out the guess on it and
        on :meth:`model` (both with the spec's input lag).
        """
        layout = self.constraint_layout(spec) if self.declarations(spec) else None
        if layout is None or not layout.linearize:
            return None
        exact = self.exact_model(spec)
        if exact is None:
            return LinearizationUpdate(layout)
        model = self.model(spec)
        if spec.input_lag > 0:
            model = with_input_lag(model, spec.input_lag, spec.dt)
            exact = with_input_lag(exact, spec.input_lag, spec.dt)
        return LinearizationUpdate(
            layout, rollout_function(
                model, exact, spec.horizon, lambda pose, inv: self.initial_state(pose, None, inv)))

    def exact_model(self, spec: Spec) -> StageModel | None:
        """The exact discrete dynamics a convex :meth:`model` approximates, or ``None``.

        A convex formulation that has one gets its geometric constraints evaluated along
        the exact rollout of the guess (:class:`gmpc.kinds.linearization.LinearizationUpdate`).
        """
        return None

    def relative_pose(self, x: ca.SX, ref: ca.SX) -> tuple[ca.SX, ca.SX]:
        """The robot's pose relative to the reference, ``(t (2), φ)``, from the state.

        ``p = p_d + R_d t`` and ``φ`` is the heading error; ``ref`` is the stage's
        ``(x_d, y_d, cos θ_d, sin θ_d)``. Needed for corridor and obstacle constraints.

        Raises:
            GMPCError: The formulation does not give its geometry.
        """
        raise GMPCError(f"formulation {self.name!r} has no relative_pose()")

    @staticmethod
    def scheme_and_integrator(spec: Spec) -> tuple[str, str]:
        """``(spec.scheme, spec.integrator)`` of a resolved spec.

        Raises:
            GMPCError: The spec is not resolved (a name is still ``None``).

        """
        if spec.scheme is None or spec.integrator is None:
            raise GMPCError("model() needs a resolved spec (call spec.resolved())")
        return spec.scheme, spec.integrator

    @abstractmethod
    def initial_state(self, pose: np.ndarray, ref_pose: np.ndarray | None,
                      ref_pose_inv: np.ndarray | None = None) -> np.ndarray:
        """``x_init`` ``(nx,)`` from the measured pose and the reference pose at step k.

        ``ref_pose_inv`` (the inverse of ``ref_pose``, precomputed by the controller) may
        be used to save work; formulations that do not need it ignore it. ``ref_pose``
        may be ``None`` when ``ref_pose_inv`` is given (the fused step traces the map
        with the inverse only).
        """

    @abstractmethod
    def reference_params(self, reference: Reference) -> np.ndarray:
        """Stage parameters for every reference step, ``(K + 1, np)`` (last row padded)."""

    def initial_guess(self, x_init: np.ndarray, params: np.ndarray) -> np.ndarray:
        """Initial state trajectory guess ``(N + 1, nx)`` for a cold start (default zeros)."""
        return np.zeros((params.shape[0], x_init.shape[0]))


FORMULATIONS: dict[str, Formulation] = {}


def register(cls: type[Formulation]) -> type[Formulation]:
    """Class decorator adding a formulation to the registry (duplicate names are errors)."""
    if cls.name in FORMULATIONS:
        raise GMPCError(f"formulation {cls.name!r} is already registered")
    FORMULATIONS[cls.name] = cls()
    return cls


def get(name: str) -> Formulation:
    """The registered formulation ``name``; an unknown name lists the valid ones."""
    if name not in FORMULATIONS:
        raise unknown_name("formulation", name, FORMULATIONS)
    return FORMULATIONS[name]


def names() -> list[str]:
    """Registered formulation names."""
    return sorted(FORMULATIONS)
