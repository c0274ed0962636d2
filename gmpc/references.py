"""Reference trajectories on SE(2), integrated from their inputs on the group.

A :class:`Reference` of ``K`` steps holds ``K + 1`` poses ``X_d[k]`` and ``K`` inputs
``u_d[k] = (μ_d, ω_d)``, related by ``X_d[k+1] = X_d[k] Exp(C u_d[k] dt)`` with
``C = [[1, 0], [0, 0], [0, 1]]`` (the library conventions). Generators: :func:`circle`,
:func:`butterfly`, :func:`pose_regulation`, :func:`from_inputs`.

Shapes: poses ``(K + 1, 3, 3)``, inputs ``(K, 2)``, ``(x, y, θ)`` rows ``(K + 1, 3)``;
any ``K >= 1`` works (a 3-step reference is three steps, never a matrix). Every pose is
checked for SE(2) (:func:`gmpc.errors.check_se2`).

Padding (the documented rule for a reference shorter than a horizon): a horizon window
that runs past the end (:meth:`Reference.window`, and the MPC's stage parameters) holds
the last pose and repeats the last input. The held poses are then not consistent with
the repeated inputs; only the final ``N`` steps of a run that uses the whole reference,
or every step of a reference shorter than ``N``, see it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gmpc.budget import check_steps
from gmpc.errors import (
    ValidationError,
    check_finite,
    check_positive,
    check_se2,
    check_shape,
    unknown_name,
)
from gmpc.lie import se2
from gmpc.robots import get_robot

__all__ = [
    "Reference",
    "C",
    "from_inputs",
    "circle",
    "butterfly",
    "pose_regulation",
    "paper_defaults",
    "PAPER_REFERENCE_DEFAULTS",
    "as_pose",
]

#: Input-to-twist map ``ζ = C u`` of a nonholonomic wheeled robot.
C = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])


def as_pose(value: Any, field_name: str = "pose") -> np.ndarray:
    """One pose as a 3x3 matrix, from ``(x, y, θ)`` or a 3x3 homogeneous matrix.

    This takes exactly one pose, so the two shapes cannot be confused; a matrix is checked
    for SE(2) with :func:`gmpc.errors.check_se2` (tolerance
    :data:`gmpc.errors.SE2_TOL`).

    Raises:
        ValidationError: NaN/inf, a wrong shape, or a matrix that is not in SE(2).

    """
    arr = check_finite(field_name, value)
    if arr.shape == (3,):
        return se2.from_xytheta(arr)
    if arr.shape == (3, 3):
        return check_se2(field_name, arr).copy()
    raise ValidationError(field_name, f"expected (x, y, theta) or a 3x3 matrix, got {arr.shape}")


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Reference:
    """A reference trajectory: poses, inputs and twists sampled every ``dt``.

    Attributes:
        poses: Reference poses ``X_d``, ``(K + 1, 3, 3)``.
        u_d: Reference inputs ``(μ_d, ω_d)`` (m/s, rad/s), ``(K, 2)``.
        dt: Sample period (s).
        name: Generator name (``circle``, ``butterfly``, ...).
        params: Generator parameters, for provenance.

    """

    poses: np.ndarray
    u_d: np.ndarray
    dt: float
    name: str = "custom"
    params: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_positive("Reference.dt", self.dt)
        u = check_shape("Reference.u_d", self.u_d, (None, 2))
        if u.shape[0] < 1:
            raise ValidationError("Reference.u_d", "needs at least one step")
        X = check_shape("Reference.poses", self.poses, (u.shape[0] + 1, 3, 3))
        check_se2("Reference.poses", X)
        object.__setattr__(self, "u_d", _frozen(u))
        object.__setattr__(self, "poses", _frozen(X))
        object.__setattr__(self, "dt", float(self.dt))
        object.__setattr__(self, "_xyt", _frozen(se2.to_xytheta(X)))

    @property
    def steps(self) -> int:
        """Number of steps ``K`` (inputs)."""
        return self.u_d.shape[0]

    @property
    def t(self) -> np.ndarray:
        """Times of the poses (s), ``(K + 1,)``."""
        return np.arange(self.steps + 1) * self.dt

    @property
    def duration(self) -> float:
        """``K dt`` (s)."""
        return self.steps * self.dt

    @property
    def xytheta(self) -> np.ndarray:
        """Pose coordinates ``(x, y, θ)``, θ in (-π, π], ``(K + 1, 3)``."""
        return self._xyt  # type: ignore[attr-defined]

    @property
    def twists(self) -> np.ndarray:
        """Reference body twists ``ζ_d = C u_d``, ``(K, 3)``."""
        return self.u_d @ C.T

    def window(self, k: int, horizon: int) -> tuple[np.ndarray, np.ndarray]:
        """Poses ``X_d[k .. k+N]`` ``(N+1, 3, 3)`` and inputs ``u_d[k .. k+N-1]`` ``(N, 2)``.

        Indices past the end repeat the last pose / last input.
        """
        ip = np.minimum(np.arange(k, k + horizon + 1), self.steps)
        iu = np.minimum(np.arange(k, k + horizon), self.steps - 1)
        return self.poses[ip], self.u_d[iu]

    def __len__(self) -> int:
        return self.steps


def from_inputs(
    u_d: np.ndarray,
    dt: float,
    start: Any = (0.0, 0.0, 0.0),
    name: str = "custom",
    params: dict[str, Any] | None = None,
) -> Reference:
    """Integrate inputs on the group: ``X[k+1] = X[k] Exp(C u_d[k] dt)``.

    Args:
        u_d: Inputs ``(K, 2)`` (m/s, rad/s).
        dt: Sample period (s), > 0.
        start: Start pose, ``(x, y, θ)`` or 3x3.
        name: Generator name stored on the reference.
        params: Generator parameters stored on the reference.

    Returns:
        The :class:`Reference` of ``K`` steps.

    """
    dt = check_positive("dt", dt)
    u = check_shape("u_d", u_d, (None, 2))
    if u.shape[0] < 1:
        raise ValidationError("u_d", "needs at least one step")
    X0 = as_pose(start, "start")
    steps = se2.exp(u @ C.T * dt)
    poses = np.empty((u.shape[0] + 1, 3, 3))
    poses[0] = X0
    for k in range(u.shape[0]):
        poses[k + 1] = poses[k] @ steps[k]
    return Reference(poses, u, dt, name=name, params=dict(params or {}))


def circle(
    mu: float = 0.15,
    omega: float = 0.2,
    dt: float = 0.02,
    steps: int = 1000,
    start: Any = (0.0, 0.0, 0.0),
) -> Reference:
    """Circle of constant input ``(μ, ω)``; radius ``μ/ω`` (m), period ``2π/|ω|`` (s)."""
    steps = check_steps("steps", check_positive("steps", steps, integer=True), dt)
    check_finite("mu", mu)
    check_finite("omega", omega)
    u = np.tile([float(mu), float(omega)], (steps, 1))
    return from_inputs(
        u, dt, start, name="circle", params={"mu": mu, "omega": omega, "dt": dt, "steps": steps}
    )


def _butterfly_curve(scale: float, period: float, t: np.ndarray) -> tuple[np.ndarray, ...]:
    a, b = 4.0 * np.pi / period, 2.0 * np.pi / period
    dx, dy = scale * a * np.cos(a * t), scale * b * np.cos(b * t)
    ddx, ddy = -scale * a * a * np.sin(a * t), -scale * b * b * np.sin(b * t)
    return scale * np.sin(a * t), scale * np.sin(b * t), dx, dy, ddx, ddy


def butterfly(
    scale: float = 0.2,
    dt: float = 0.02,
    steps: int = 2500,
    period: float = 50.0,
    start: Any = None,
    official_feedforward: bool = False,
) -> Reference:
    """Figure-eight ("butterfly") ``x = s sin(4πt/T)``, ``y = s sin(2πt/T)`` (paper Fig. 3b).

    Inputs from the curve's derivatives at ``t_k``: ``μ = |ṗ|``,
    ``ω = (ẋ ÿ - ẏ ẍ) / |ṗ|²``; poses integrated from them on the group. The official
    code zeroes the first input and lags the feed-forward by one sample; by default we do
    not (``official_feedforward=True`` does: the same poses, inputs ``u_d[0] = 0``,
    ``u_d[k] = u[k-1]``; the inputs then lag the poses, and at the ±π heading crossing
    FBC's raw heading error makes the official code's 2π spin).

    Args:
        scale: ``s`` (m): 0.2 for Turtlebot 3, 1.8 for Scout mini in the paper.
        dt: Sample period (s).
        steps: Number of steps; 2500 = one period at dt = 0.02.
        period: ``T`` (s).
        start: Start pose; default the curve's own start ``(0, 0, atan2(1, 2))`` so the
            integrated poses follow the analytic curve. ``(0, 0, 0)`` gives the official
            code's orientation (the same shape rotated about the origin).
        official_feedforward: Use the official code's feed-forward (see above).

    """
    if not isinstance(official_feedforward, bool):
        raise ValidationError("official_feedforward", f"expected a bool, got "
                                                      f"{official_feedforward!r}")
    scale = check_positive("scale", scale)
    period = check_positive("period", period)
    steps = check_steps("steps", check_positive("steps", steps, integer=True), dt)
    t = np.arange(steps) * check_positive("dt", dt)
    _, _, dx, dy, ddx, ddy = _butterfly_curve(scale, period, t)
    speed2 = dx * dx + dy * dy
    u = np.stack([np.sqrt(speed2), (dx * ddy - dy * ddx) / speed2], -1)
    if start is None:
        start = (0.0, 0.0, float(np.arctan2(dy[0], dx[0])))
    params = {"scale": scale, "dt": dt, "steps": steps, "period": period}
    ref = from_inputs(u, dt, start, name="butterfly", params=params)
    if not official_feedforward:
        return ref
    lagged = np.vstack([np.zeros((1, 2)), u[:-1]])
    return Reference(ref.poses, lagged, ref.dt, name="butterfly",
                     params={**params, "official_feedforward": True})


def pose_regulation(goal: Any = (0.0, 0.0, 0.0), dt: float = 0.02, steps: int = 500) -> Reference:
    """Stand still at ``goal``: every pose is the goal, every input zero."""
    steps = check_steps("steps", check_positive("steps", steps, integer=True), dt)
    G = as_pose(goal, "goal")
    poses = np.broadcast_to(G, (steps + 1, 3, 3))
    return Reference(
        poses, np.zeros((steps, 2)), check_positive("dt", dt), name="pose_regulation",
        params={"goal": se2.to_xytheta(G).tolist(), "dt": dt, "steps": steps},
    )


#: The paper's reference settings — the ONE registry every entry point reads (CLI, experiment
#: files, dm_control tasks): ``kind -> parameter -> value``. Circle: μ = 0.15 m/s, ω = 0.2
#: rad/s (Fig. 6); butterfly: scale 0.2 m, period 50 s (Figs. 7/8, Turtlebot).
PAPER_REFERENCE_DEFAULTS: dict[str, dict[str, float]] = {
    "circle": {"mu": 0.15, "omega": 0.2},
    "butterfly": {"scale": 0.2, "period": 50.0},
}
#: Per-drive overrides: the paper's Scout mini (skid steer) flies a 9x larger butterfly.
DRIVE_REFERENCE_DEFAULTS: dict[str, dict[str, dict[str, float]]] = {
    "skid_steer": {"butterfly": {"scale": 1.8}},
}


def paper_defaults(kind: str, robot: Any = None) -> dict[str, float]:
    """The paper's parameters of reference ``kind`` for ``robot`` (a Robot, a name or None).

    Example:
        >>> paper_defaults("butterfly", "scout_mini")["scale"]
        1.8
        >>> paper_defaults("butterfly", "turtlebot3")["scale"]
        0.2

    Raises:
        UnknownNameError: ``kind`` has no paper defaults.
    """
    if kind not in PAPER_REFERENCE_DEFAULTS:
        raise unknown_name("reference", kind, PAPER_REFERENCE_DEFAULTS)
    out = dict(PAPER_REFERENCE_DEFAULTS[kind])
    if robot is not None:
        out.update(DRIVE_REFERENCE_DEFAULTS.get(get_robot(robot).drive, {}).get(kind, {}))
    return out
