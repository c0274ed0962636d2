"""Transitions ``(x, u, x⁺)`` collected with exploration noise, and noise-free evaluation runs.

:func:`collect` rolls a :class:`~gmpc.learning.drive.WheelDrive` (any plant, commanded in
wheel speeds) out along the circle of an :class:`~gmpc.learning.model.ErrorModel` under a
policy ``u = K x + k`` plus Gaussian exploration noise on the wheel speeds, and records
the error ``x = Log(X_d⁻¹ X)`` before and after each step with the input the wheels
really got. :func:`evaluate` runs a policy without noise and measures the position error.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from gmpc.errors import ValidationError, check_finite, check_positive, check_shape, unknown_name
from gmpc.learning.drive import WheelDrive
from gmpc.learning.model import ErrorModel, Policy
from gmpc.lie import se2
from gmpc.references import as_pose

__all__ = ["Transitions", "collect", "evaluate", "WHEEL_INPUTS"]

#: What :func:`collect` records as the input ``u_i`` of a step.
WHEEL_INPUTS = ("applied", "encoders")
WheelInput = Literal["applied", "encoders"]


@dataclass(frozen=True)
class Transitions:
    """Samples of the error dynamics.

    Attributes:
        x: Errors ``x_i = Log(X_d,i⁻¹ X_i)`` ``(N, 3)``.
        u: Wheel speeds ``u_i`` (rad/s) that drove step ``i``, ``(N, 2)``.
        x_next: Errors ``x_{i+1}`` ``(N, 3)``.
        saturated: Steps at which the plant saturated the command, ``(N,)`` bool.

    """

    x: np.ndarray
    u: np.ndarray
    x_next: np.ndarray
    saturated: np.ndarray

    def __post_init__(self) -> None:
        x = check_shape("Transitions.x", check_finite("Transitions.x", self.x), (None, 3))
        n = x.shape[0]
        check_shape("Transitions.u", check_finite("Transitions.u", self.u), (n, 2))
        check_shape("Transitions.x_next", check_finite("Transitions.x_next", self.x_next),
                    (n, 3))
        if np.shape(self.saturated) != (n,):
            raise ValidationError("Transitions.saturated", f"expected shape ({n},), got "
                                                           f"{np.shape(self.saturated)}")
        if n < 1:
            raise ValidationError("Transitions.x", "needs at least one sample")

    def __len__(self) -> int:
        return int(self.x.shape[0])

    @classmethod
    def from_model(cls, model: ErrorModel, B: np.ndarray, policy: Policy, steps: int,
                   noise_std: float, rng: np.random.Generator,
                   x0: Any = (0.0, 0.0, 0.0)) -> Transitions:
        """Samples of the *linear* model ``x⁺ = A x + B u + c`` itself (no plant).

        The input is ``policy(x) + n``, ``n ~ N(0, noise_std² I)``; noise-free data for
        checking that a learning route recovers ``B`` exactly.
        """
        steps = check_positive("steps", steps, integer=True)
        x = np.empty((steps + 1, 3))
        x[0] = check_shape("x0", check_finite("x0", x0), (3,))
        u = np.empty((steps, 2))
        for i in range(steps):
            u[i] = policy(x[i]) + rng.normal(0.0, noise_std, 2)
            x[i + 1] = model.step(x[i], u[i], B)
        return cls(x[:-1], u, x[1:], np.zeros(steps, dtype=bool))


def _reference_step(model: ErrorModel) -> np.ndarray:
    return np.asarray(se2.exp(model.twist_d * model.dt))


def collect(
    drive: WheelDrive,
    model: ErrorModel,
    policy: Policy,
    steps: int,
    noise_std: float,
    rng: np.random.Generator,
    start: Any = (0.0, 0.0, 0.0),
    wheel_input: WheelInput = "applied",
    noise_hold: int = 1,
) -> Transitions:
    """Roll ``policy`` plus exploration noise out along the model's circle.

    The reference starts at ``start`` and moves by ``Exp(ζ_d dt)`` each step; the robot
    starts there at rest. Step ``i`` commands ``u = K x_i + k + n_i``,
    ``n_i ~ N(0, noise_std² I₂)`` (rad/s), a fresh sample every ``noise_hold`` steps.

    Args:
        drive: The plant, commanded in wheel speeds.
        model: The error model (its circle and ``dt``, which must be the plant's).
        policy: The behaviour policy.
        steps: Number of transitions ``N``.
        noise_std: Exploration noise standard deviation (rad/s, >= 0).
        rng: Random generator of the noise.
        start: Start pose of robot and reference, ``(x, y, θ)`` or 3x3.
        wheel_input: The ``u_i`` recorded: ``"applied"`` = the command after the plant's
            saturation; ``"encoders"`` = the change of the measured wheel angles over the
            step divided by ``dt``, the mean wheel speed of the step (for a plant whose
            wheels lag their command, e.g. the MuJoCo servos).
        noise_hold: Steps each noise sample is held (>= 1; 1 = white noise). Holding it
            keeps the excitation within the bandwidth of wheels that lag their command.

    Returns:
        The :class:`Transitions`.

    Raises:
        ValidationError: Bad ``steps``, ``noise_std``, ``wheel_input``, a ``dt`` that is not
            the plant's, or ``"encoders"`` with a plant without wheel encoders.

    """
    steps = check_positive("steps", steps, integer=True)
    hold = check_positive("noise_hold", noise_hold, integer=True)
    if not (np.isfinite(noise_std) and noise_std >= 0):
        raise ValidationError("noise_std", f"must be a finite number >= 0, got {noise_std!r}")
    if wheel_input not in WHEEL_INPUTS:
        raise unknown_name("wheel_input", wheel_input, WHEEL_INPUTS)
    if not np.isclose(drive.dt, model.dt, rtol=1e-9, atol=0):
        raise ValidationError("dt", f"plant dt {drive.dt} s != model dt {model.dt} s")
    encoders = wheel_input == "encoders"
    if encoders:
        drive.encoders()  # raises before any step when the plant has none
    Xd = as_pose(start, "start")
    step_d = _reference_step(model)
    drive.reset(Xd)
    x = np.empty((steps + 1, 3))
    u = np.empty((steps, 2))
    sat = np.zeros(steps, dtype=bool)
    x[0] = se2.log(se2.inverse(Xd) @ drive.pose)
    angle = drive.encoders() if encoders else None
    noise = np.zeros(2)
    for i in range(steps):
        if i % hold == 0:
            noise = rng.normal(0.0, noise_std, 2)
        drive.step_wheels(policy(x[i]) + noise)
        if angle is not None:
            angle_next = drive.encoders()
            u[i] = (angle_next - angle) / drive.dt
            angle = angle_next
        else:
            u[i] = drive.applied_wheels
        sat[i] = drive.saturated
        Xd = Xd @ step_d
        x[i + 1] = se2.log(se2.inverse(Xd) @ drive.pose)
    return Transitions(x[:-1], u, x[1:], sat)


def evaluate(
    drive: WheelDrive,
    model: ErrorModel,
    policy: Policy,
    steps: int = 299,
    start: Any = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """Run ``policy`` without noise along the model's circle; position errors (m).

    Returns:
        ``e_p[i] = ‖p_{i+1} − p_d,{i+1}‖`` after each of the ``steps`` steps, ``(steps,)``.

    """
    steps = check_positive("steps", steps, integer=True)
    if not np.isclose(drive.dt, model.dt, rtol=1e-9, atol=0):
        raise ValidationError("dt", f"plant dt {drive.dt} s != model dt {model.dt} s")
    Xd = as_pose(start, "start")
    step_d = _reference_step(model)
    drive.reset(Xd)
    e = np.empty(steps)
    for i in range(steps):
        drive.step_wheels(policy(se2.log(se2.inverse(Xd) @ drive.pose)))
        Xd = Xd @ step_d
        e[i] = float(np.hypot(*(drive.pose[:2, 2] - Xd[:2, 2])))
    return e
