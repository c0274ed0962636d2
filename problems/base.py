r"""The small base every formulation module builds on, and the formulation registry.

A formulation writes its stage model ONCE as CasADi SX expressions
(:class:`StageModel`): the discrete dynamics ``x⁺ = f(x, u, p)`` (integrator already
applied), a state residual ``r_x(x, p)`` and an input residual ``r_u(u, p)``. The
optimal control problem every backend generates from it is

.. math::

    \\min_{u_0..u_{N-1}} \\sum_{k=0}^{N-1} r_x(x_k,p_k)^T Q_k r_x(x_k,p_k)
        + r_u(u_k,p_k)^T R_k r_u(u_k,p_k) + r_x(x_N,p_N)^T Q_f r_x(x_N,p_N)

subject to ``x_0 = x_init``, ``x_{k+1} = f(x_k, u_k, p_k)`` and ``u_min <= u_k <= u_max``,
with ``Q_k = Q dt``, ``R_k = R dt`` when the spec scales stage weights by ``dt`` (paper
Remark 1) and ``Q_k = Q``, ``R_k = R`` otherwise (official code).

Per-step data enters only through the parameters: ``x_init`` (from the measured pose and
the reference, :meth:`Formulation.initial_state`) and the stage parameters ``p_k``
(:meth:`Formulation.reference_params`). Registering: decorate the class with
:func:`register`; :func:`get` looks a formulation up by name.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import casadi as ca
import numpy as np

from gmpc.errors import GMPCError, unknown_name

if TYPE_CHECKING:
    from gmpc.references import Reference
    from gmpc.spec import Spec

__all__ = ["StageModel", "Formulation", "register", "get", "names", "FORMULATIONS", "integrate",
           "with_input_lag"]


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

    """

    x: ca.SX
    u: ca.SX
    p: ca.SX
    f: ca.SX
    r_x: ca.SX
    r_u: ca.SX
    state_names: tuple[str, ...]
    param_names: tuple[str, ...]

    @property
    def nx(self) -> int:
        """State dimension."""
        return self.x.numel()

    @property
    def nu(self) -> int:
        """Input dimension."""
        return self.u.numel()

    @property
    def np(self) -> int:
        """Stage-parameter dimension."""
        return self.p.numel()

    def functions(self) -> dict[str, ca.Function]:
        """CasADi functions ``f(x, u, p)``, ``r_x(x, p)``, ``r_u(u, p)``."""
        return {
            "f": ca.Function("f", [self.x, self.u, self.p], [self.f], ["x", "u", "p"], ["xn"]),
            "r_x": ca.Function("r_x", [self.x, self.p], [self.r_x], ["x", "p"], ["r"]),
            "r_u": ca.Function("r_u", [self.u, self.p], [self.r_u], ["u", "p"], ["r"]),
        }

    def affine_pieces(self) -> dict[str, ca.SX]:
        """Coefficients of an affine model as expressions of ``p`` alone.

        ``f = A x + B u + c``, ``r_x = E_x x + e_x``, ``r_u = E_u u + e_u``; keys ``A, B,
        c, Ex, ex, Eu, eu``. Exact when :meth:`nonlinearity` is ``None`` (for other
        models these are the Jacobians at ``x = 0, u = 0``).
        """
        zx, zu = ca.DM.zeros(self.nx), ca.DM.zeros(self.nu)

        def at_zero(e: ca.SX) -> ca.SX:
            return ca.substitute(ca.substitute(e, self.x, zx), self.u, zu)

        return {
            "A": at_zero(ca.jacobian(self.f, self.x)), "B": at_zero(ca.jacobian(self.f, self.u)),
            "c": at_zero(self.f),
            "Ex": at_zero(ca.jacobian(self.r_x, self.x)), "ex": at_zero(self.r_x),
            "Eu": at_zero(ca.jacobian(self.r_u, self.u)), "eu": at_zero(self.r_u),
        }

    def nonlinearity(self) -> str | None:
        """Why the model is not a convex QP (affine f, affine residuals), or ``None``.

        Checked symbolically: the second derivatives of ``f`` in ``(x, u)`` and of the
        residuals in ``x`` / ``u`` must be structurally zero.
        """
        z = ca.vertcat(self.x, self.u)
        checks = [("dynamics f(x, u, p)", self.f, z), ("state residual r_x", self.r_x, self.x),
                  ("input residual r_u", self.r_u, self.u)]
        for what, expr, var in checks:
            if not _is_zero(ca.jacobian(ca.vec(ca.jacobian(expr, var)), var)):
                return f"{what} is not affine in the decision variables"
        return None


def with_input_lag(model: StageModel, tau: float, dt: float) -> StageModel:
    """``model`` with a first-order lag between the commanded and the applied input.

    The applied input ``ū`` (as many entries as ``u``) joins the state,
    ``x' = [x; ū]``, and follows the command with time constant ``τ``: under a
    zero-order-held command ``ū⁺ = a ū + (1 - a) u``, ``a = exp(-dt / τ)`` (exact for the
    lag). The original dynamics are driven by ``ū``, held over the step:
    ``x⁺ = f(x, ū, p)``. Residuals are unchanged (``r_x`` on ``x``, ``r_u`` on the
    command), so an affine model stays affine and a convex QP stays one.

    Args:
        model: The stage model.
        tau: Time constant (s), > 0.
        dt: Step (s).

    Returns:
        The augmented model, ``nx + nu`` states (names ``<input>_applied`` appended).

    """
    nx, nu = model.nx, model.nu
    a = math.exp(-dt / tau)
    z = ca.SX.sym("x_lag", nx + nu)
    x, ubar = z[:nx], z[nx:]
    fns = model.functions()
    f = ca.vertcat(fns["f"](x, ubar, model.p), a * ubar + (1.0 - a) * model.u)
    names = tuple(f"u{i}_applied" for i in range(nu))
    return StageModel(x=z, u=model.u, p=model.p, f=f, r_x=fns["r_x"](x, model.p),
                      r_u=model.r_u, state_names=model.state_names + names,
                      param_names=model.param_names)


def _is_zero(expr: ca.SX) -> bool:
    return all(expr.nz[i].is_zero() for i in range(expr.nnz()))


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
        if not _is_zero(ca.jacobian(ca.vec(A), x)):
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

    @abstractmethod
    def model(self, spec: Spec) -> StageModel:
        """The symbolic stage model for a (resolved) spec."""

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
