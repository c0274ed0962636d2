"""Off-policy Q-learning of the wheel parameters (policy iteration without a model of B).

For a policy ``u = K x + k`` on the model ``x⁺ = A x + B u + c`` the Q-function is a
quadratic form of ``z = [x; v]``, ``v = u − k``, plus a linear term (the constant ``c``
enters through it) and the policy's average cost ``λ``::

    Q(x, u) = zᵀ H z + 2 gᵀ z,   Q(z_i) − Q(z'_i) = x_iᵀ Q x_i + v_iᵀ R v_i − λ,
    z'_i = [x_{i+1}; K x_{i+1}]

(derivation: ``docs/theory/learning.rst``). :func:`fit_q_kernel` solves this Bellman
equation for ``(H, g, λ)`` by linear least squares over the samples,
:func:`policy_iteration` improves the policy ``K = −H₂₂⁻¹ H₁₂ᵀ``, recovers
``B = A (H₁₁ − Q)⁻¹ H₁₂`` and projects it onto the wheels, repeating on the same data
until the policy stops changing; :func:`learn_wheels` repeats that with fresh data.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gmpc.errors import ValidationError, check_positive, unknown_name
from gmpc.learning.data import Transitions, WheelInput, collect
from gmpc.learning.drive import WheelDrive
from gmpc.learning.errors import NotIdentifiableError
from gmpc.learning.identify import identify_wheels
from gmpc.learning.lstsq import RANK_RTOL, least_squares
from gmpc.learning.model import ErrorModel, Policy, project_wheels

__all__ = ["QKernel", "fit_q_kernel", "recover_b", "policy_iteration", "PolicyIteration",
           "learn_wheels", "LearningIteration", "METHODS"]

#: Learning routes of :func:`learn_wheels`.
METHODS = ("q_learning", "least_squares")

_N = 5  # dim of z = [x (3); v (2)]
_IU = np.triu_indices(_N)
_MULT = np.where(_IU[0] == _IU[1], 1.0, 2.0)


@dataclass(frozen=True)
class QKernel:
    """A fitted Q-function ``zᵀ H z + 2 gᵀ z`` of ``z = [x; u − k]``.

    Attributes:
        H: Kernel ``(5, 5)``, symmetric; blocks ``H₁₁`` (3x3, x), ``H₁₂`` (3x2), ``H₂₂`` (2x2).
        g: Linear term ``(5,)`` (the products of the kernel's ``c`` blocks with ``c``).
        average_cost: The policy's cost per step ``λ`` in the samples' steady state.
        residual_rms: RMS residual of the Bellman equation over the samples.

    """

    H: np.ndarray
    g: np.ndarray
    average_cost: float
    residual_rms: float

    @property
    def gain(self) -> np.ndarray:
        """The improved policy's gain ``K = −H₂₂⁻¹ H₁₂ᵀ``, ``(2, 3)``.

        Raises:
            NotIdentifiableError: ``H₂₂`` is not positive definite (no minimum over ``u``).

        """
        H22 = self.H[3:, 3:]
        if np.linalg.eigvalsh(H22).min() <= 0:
            raise NotIdentifiableError("Q-function", f"H22 = {H22.tolist()} is not positive "
                                                     "definite: the fit has no minimizing input")
        return -np.linalg.solve(H22, self.H[:3, 3:].T)


def fit_q_kernel(data: Transitions, model: ErrorModel, policy: Policy) -> QKernel:
    """Fit the Q-function of ``policy`` to the samples by least squares (21 unknowns).

    Raises:
        NotIdentifiableError: Fewer than 21 samples or a rank-deficient regressor (no
            exploration noise).

    """
    z = np.hstack([data.x, data.u - policy.k])
    zn = np.hstack([data.x_next, data.x_next @ policy.K.T])
    quad = (z[:, _IU[0]] * z[:, _IU[1]] - zn[:, _IU[0]] * zn[:, _IU[1]]) * _MULT
    Phi = np.hstack([quad, 2.0 * (z - zn), np.ones((len(data), 1))])
    v = z[:, 3:]
    y = np.einsum("ni,ij,nj->n", data.x, model.Q, data.x) + np.einsum("ni,ij,nj->n", v,
                                                                       model.R, v)
    theta, res = least_squares(Phi, y, "Q-function fit")
    nq = _IU[0].size
    H = np.zeros((_N, _N))
    H[_IU] = theta[:nq]
    H = H + np.triu(H, 1).T
    return QKernel(H, theta[nq:nq + _N], float(theta[-1]), res)


def recover_b(kernel: QKernel, model: ErrorModel) -> np.ndarray:
    """``B = A (H₁₁ − Q)⁻¹ H₁₂`` from a fitted kernel, ``(3, 2)``.

    Raises:
        NotIdentifiableError: ``H₁₁ − Q`` is singular (it is ``AᵀPA`` with ``P > 0`` for an
            exact fit).

    """
    M = kernel.H[:3, :3] - model.Q
    if np.linalg.cond(M) > 1.0 / RANK_RTOL:
        raise NotIdentifiableError("Q-function", f"H11 - Q is singular (condition number "
                                                 f"{np.linalg.cond(M):.2e}): B cannot be recovered")
    return model.A @ np.linalg.solve(M, kernel.H[:3, 3:])


@dataclass(frozen=True)
class PolicyIteration:
    """The result of :func:`policy_iteration` on one data set.

    Attributes:
        policy: The improved policy (``K`` from the last kernel, ``k = −B⁺c``).
        B: The last recovered input matrix (before projection), ``(3, 2)``.
        wheel_radius: Projected wheel radius r (m).
        track: Projected track l (m).
        iterations: Kernel fits done.
        converged: Whether the policy changed by less than the tolerance at the last fit.
        kernel: The last fitted kernel.

    """

    policy: Policy
    B: np.ndarray
    wheel_radius: float
    track: float
    iterations: int
    converged: bool
    kernel: QKernel


def policy_iteration(data: Transitions, model: ErrorModel, policy: Policy, tol: float = 0.01,
                     max_iterations: int = 50) -> PolicyIteration:
    """Fit, improve, recover and project on the same data until the policy settles.

    Each pass: :func:`fit_q_kernel` for the current policy, ``K = −H₂₂⁻¹ H₁₂ᵀ``,
    :func:`recover_b`, :func:`~gmpc.learning.model.project_wheels` and ``k = −B(r, l)⁺ c``;
    it stops when ``max(‖ΔK‖, ‖Δk‖) < tol`` or after ``max_iterations`` passes (then
    ``converged`` is false; the caller records it).

    Raises:
        NotIdentifiableError: A fit, recovery or projection the data cannot support.

    """
    tol = check_positive("tol", tol)
    max_iterations = check_positive("max_iterations", max_iterations, integer=True)
    converged, it = False, 0
    while it < max_iterations:
        it += 1
        kernel = fit_q_kernel(data, model, policy)
        B = recover_b(kernel, model)
        r, l = project_wheels(B, model.dt)
        new = Policy(kernel.gain, model.feedforward(model.B(r, l)))
        converged = new.distance(policy) < tol
        policy = new
        if converged:
            break
    return PolicyIteration(policy, B, r, l, it, converged, kernel)


@dataclass(frozen=True)
class LearningIteration:
    """One iteration of :func:`learn_wheels` (iteration 0 = the initial guess).

    Attributes:
        iteration: 0 for the initial guess, then 1, 2, ...
        wheel_radius: r (m) after this iteration.
        track: l (m) after this iteration.
        policy: The policy after this iteration.
        inner_iterations: Kernel fits of the iteration's policy iteration (0 at iteration 0).
        converged: Whether that policy iteration converged (true at iteration 0).
        saturation_fraction: Fraction of the iteration's data steps the plant saturated.
        extra: Diagnostics of the Q-learning fit: ``average_cost`` (λ) and
            ``bellman_residual_rms`` of the last kernel.

    """

    iteration: int
    wheel_radius: float
    track: float
    policy: Policy
    inner_iterations: int = 0
    converged: bool = True
    saturation_fraction: float = 0.0
    extra: dict[str, float] = field(default_factory=dict)


def learn_wheels(
    drive: WheelDrive,
    model: ErrorModel,
    wheel_radius: float,
    track: float,
    rng: np.random.Generator,
    iterations: int = 3,
    steps: int = 2000,
    noise_std: float = 2.0,
    tol: float = 0.01,
    max_inner: int = 50,
    wheel_input: WheelInput = "applied",
    noise_hold: int = 1,
    method: str = "q_learning",
) -> list[LearningIteration]:
    """Learn ``(r, l)`` on a plant: collect with noise, run policy iteration, repeat.

    Iteration 0 is the initial guess with its LQR policy; each later iteration collects
    ``steps`` noisy transitions (:func:`~gmpc.learning.data.collect`) with the current
    policy and runs :func:`policy_iteration` on them.

    Args:
        drive: The plant, commanded in wheel speeds.
        model: The error model (circle, dt, Q, R).
        wheel_radius: Initial guess of r (m).
        track: Initial guess of l (m).
        rng: Random generator of the exploration noise.
        iterations: Data-collection iterations (>= 1).
        steps: Transitions per iteration.
        noise_std: Exploration noise on each wheel (rad/s).
        tol: Policy change at which policy iteration stops.
        max_inner: Most kernel fits per iteration.
        wheel_input: The input recorded (:func:`~gmpc.learning.data.collect`).
        noise_hold: Steps each noise sample is held (:func:`~gmpc.learning.data.collect`).
        method: ``"q_learning"`` (:func:`policy_iteration`) or ``"least_squares"``: the
            baseline (:func:`~gmpc.learning.identify.identify_wheels`) on the same data,
            followed by the LQR of the identified ``B``.

    Returns:
        ``iterations + 1`` :class:`LearningIteration` records.

    Raises:
        NotIdentifiableError: The data of an iteration cannot identify the parameters.
        ValidationError: Bad arguments, before any step.

    """
    iterations = check_positive("iterations", iterations, integer=True)
    if method not in METHODS:
        raise unknown_name("method", method, METHODS)
    if not noise_std > 0:
        raise ValidationError("noise_std", "must be > 0 for Q-learning (the fit needs inputs "
                                           f"excited apart from the state), got {noise_std!r}")
    policy = model.lqr(model.B(wheel_radius, track))
    out = [LearningIteration(0, float(wheel_radius), float(track), policy)]
    for j in range(1, iterations + 1):
        data = collect(drive, model, policy, steps, noise_std, rng, wheel_input=wheel_input,
                       noise_hold=noise_hold)
        sat = float(np.mean(data.saturated))
        if method == "least_squares":
            r, l = identify_wheels(data, model)
            policy = model.lqr(model.B(r, l))
            out.append(LearningIteration(j, r, l, policy, 1, True, sat))
            continue
        res = policy_iteration(data, model, policy, tol=tol, max_iterations=max_inner)
        policy = res.policy
        out.append(LearningIteration(j, res.wheel_radius, res.track, policy, res.iterations,
                                     res.converged, sat,
                                     {"average_cost": res.kernel.average_cost,
                                      "bellman_residual_rms": res.kernel.residual_rms}))
    return out
