"""Wheeled robots: input limits (paper Table I), control rate, geometry, wheel mixing.

A robot is a frozen :class:`Robot`. Its input is ``u = [μ, ω]`` (m/s, rad/s), its body
twist ``ζ = C u = [μ, 0, ω]``. Wheel mixing maps ``u`` to wheel angular speeds (rad/s,
positive = forward) and back:

* differential drive (Turtlebot 3): wheels ``[left, right]``,
  ``ω_{l,r} = (μ ∓ ω b/2) / r`` with track ``b`` and wheel radius ``r``;
* skid steer (Scout mini): wheels ``[front_left, front_right, rear_left, rear_right]``,
  each side turning at its side's speed with the effective track ``χ b`` (``χ =
  track_scale`` >= 1 accounts for lateral slip of a skid-steered base; 1 = ideal).

Dimensions:

* Turtlebot 3 Burger (ROBOTIS e-manual): 138 x 178 x 192 mm, about 1 kg, wheel radius
  0.033 m, track 0.160 m.
* Scout mini (AgileX, published size 612 x 580 x 245 mm, about 20 kg): our choice for
  the models is wheel radius 0.0875 m (175 mm tyres), wheel width 0.09 m, track 0.490 m
  (outer width 0.580 m minus one wheel width), wheelbase 0.463 m, effective-track factor
  χ = 1.9 (measured on the MuJoCo model; ``1 + (wheelbase/track)²`` for Coulomb friction).

The paper's own simulated robots, ``official_turtlebot`` and ``official_scout_mini``
(:mod:`dm_tasks.official`): limits are the command limits of the official code's PyBullet
environments (Turtlebot: μ ∈ [0, 0.22] m/s, no reversing, ω ∈ [-2.86, 2.86] rad/s; Scout
mini: μ ∈ [-3, 3] m/s, ω ∈ [-5, 5] rad/s), and ``wheel_radius``/``track`` are the values
those environments mix commands with (Kobuki: 0.035 m, 0.23 m; Scout mini: 0.175 m,
0.55 m — its real wheels are 0.082 m, so it drives at 0.46 of the command).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from gmpc.errors import ValidationError, check_finite, check_positive, unknown_name

__all__ = [
    "Robot",
    "wheel_map",
    "TURTLEBOT3",
    "SCOUT_MINI",
    "OFFICIAL_TURTLEBOT",
    "OFFICIAL_SCOUT_MINI",
    "ROBOTS",
    "get_robot",
    "unicycle",
]

#: Relative distance to a limit within which an input counts as saturated.
SATURATION_TOL = 1e-9

Drive = Literal["differential", "skid_steer", "unicycle"]


@dataclass(frozen=True)
class Robot:
    """A wheeled mobile robot.

    Attributes:
        name: Registry name.
        mu_min: Minimum linear velocity μ (m/s).
        mu_max: Maximum linear velocity μ (m/s).
        omega_min: Minimum angular velocity ω (rad/s).
        omega_max: Maximum angular velocity ω (rad/s).
        rate_hz: Control rate (Hz); ``dt = 1 / rate_hz``.
        drive: ``"differential"``, ``"skid_steer"`` or ``"unicycle"`` (no wheels).
        wheel_radius: Wheel radius r (m).
        track: Lateral distance b between left and right wheel centres (m).
        wheelbase: Distance between front and rear axles (m); 0 for two-wheel robots.
        wheel_width: Tyre width (m).
        mass: Total mass (kg).
        size: Body bounding box (length, width, height) (m).
        track_scale: Effective-track factor χ >= 1 of skid steering (1 = ideal).

    """

    name: str
    mu_min: float
    mu_max: float
    omega_min: float
    omega_max: float
    rate_hz: float = 50.0
    drive: Drive = "unicycle"
    wheel_radius: float = 0.0
    track: float = 0.0
    wheelbase: float = 0.0
    wheel_width: float = 0.0
    mass: float = 0.0
    size: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0))
    track_scale: float = 1.0

    def __post_init__(self) -> None:
        for f in ("mu_min", "mu_max", "omega_min", "omega_max"):
            check_finite(f"Robot.{f}", getattr(self, f))
        if self.mu_min > self.mu_max:
            raise ValidationError("Robot.mu_min", f"{self.mu_min} > mu_max {self.mu_max}")
        if self.omega_min > self.omega_max:
            raise ValidationError(
                "Robot.omega_min", f"{self.omega_min} > omega_max {self.omega_max}"
            )
        check_positive("Robot.rate_hz", self.rate_hz)
        if self.drive not in ("differential", "skid_steer", "unicycle"):
            drives = ["differential", "skid_steer", "unicycle"]
            raise unknown_name("Robot.drive", self.drive, drives)
        if self.drive != "unicycle":
            check_positive("Robot.wheel_radius", self.wheel_radius)
            check_positive("Robot.track", self.track)

    # ------------------------------------------------------------------ limits
    @property
    def dt(self) -> float:
        """Control period (s)."""
        return 1.0 / self.rate_hz

    @property
    def u_min(self) -> np.ndarray:
        """Lower input bound ``[μ_min, ω_min]``, shape ``(2,)``."""
        return np.array([self.mu_min, self.omega_min])

    @property
    def u_max(self) -> np.ndarray:
        """Upper input bound ``[μ_max, ω_max]``, shape ``(2,)``."""
        return np.array([self.mu_max, self.omega_max])

    def clip(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Saturate inputs to the limits.

        Args:
            u: Inputs ``(..., 2)`` (m/s, rad/s).

        Returns:
            ``(clipped (..., 2), saturated (...) bool)``; ``saturated`` is true where an
            input reaches or exceeds a limit (within ``SATURATION_TOL`` relative), so an
            MPC input sitting exactly on its bound counts, whatever its last-bit rounding.

        """
        u = np.asarray(u, dtype=float)
        lo, hi = np.asarray(self.u_min), np.asarray(self.u_max)
        c = np.clip(u, lo, hi)
        tol = SATURATION_TOL * np.maximum(1.0, np.maximum(np.abs(lo), np.abs(hi)))
        return c, np.any((u <= lo + tol) | (u >= hi - tol), axis=-1)

    # ------------------------------------------------------------------ wheels
    @property
    def n_wheels(self) -> int:
        """Number of driven wheels (0 for a bare unicycle)."""
        return {"differential": 2, "skid_steer": 4, "unicycle": 0}[self.drive]

    @property
    def wheel_names(self) -> tuple[str, ...]:
        """Wheel names in the order of :meth:`wheel_speeds`."""
        if self.drive == "differential":
            return ("left", "right")
        if self.drive == "skid_steer":
            return ("front_left", "front_right", "rear_left", "rear_right")
        return ()

    @property
    def effective_track(self) -> float:
        """Track used by the mixing (m): ``track`` times ``track_scale`` for skid steer."""
        return self.track * (self.track_scale if self.drive == "skid_steer" else 1.0)

    def _need_wheels(self) -> None:
        if self.drive == "unicycle":
            raise ValidationError("Robot.drive", f"{self.name!r} is a unicycle without wheels")

    def wheel_speeds(self, u: np.ndarray) -> np.ndarray:
        """Wheel angular speeds (rad/s) for inputs ``u`` ``(..., 2)``; ``(..., n_wheels)``."""
        self._need_wheels()
        u = np.asarray(u, dtype=float)
        half = 0.5 * self.effective_track
        left = (u[..., 0] - half * u[..., 1]) / self.wheel_radius
        right = (u[..., 0] + half * u[..., 1]) / self.wheel_radius
        if self.drive == "differential":
            return np.stack([left, right], -1)
        return np.stack([left, right, left, right], -1)

    def twist_from_wheels(self, w: np.ndarray) -> np.ndarray:
        """Inverse mixing: wheel speeds ``(..., n_wheels)`` (rad/s) to ``(μ, ω)``."""
        self._need_wheels()
        w = np.asarray(w, dtype=float)
        if w.shape[-1] != self.n_wheels:
            raise ValidationError("wheel speeds", f"expected (..., {self.n_wheels}), got {w.shape}")
        if self.drive == "differential":
            left, right = w[..., 0], w[..., 1]
        else:
            left, right = 0.5 * (w[..., 0] + w[..., 2]), 0.5 * (w[..., 1] + w[..., 3])
        r = self.wheel_radius
        return np.stack([0.5 * r * (left + right), r * (right - left) / self.effective_track], -1)

    @property
    def wheel_map(self) -> np.ndarray:
        """The wheel map ``E(r, l)`` of :func:`wheel_map`, shape ``(3, 2)``.

        Maps the side speeds ``(ω_L, ω_R)`` (rad/s; for skid steer each side's common
        speed) to the body twist ``ζ = E (ω_L, ω_R)``, with ``r = wheel_radius`` and
        ``l = effective_track``.
        """
        self._need_wheels()
        return wheel_map(self.wheel_radius, self.effective_track)

    def with_wheels(self, wheel_radius: float, track: float) -> Robot:
        """A copy of the robot with another wheel radius and track (m), e.g. learned ones.

        For skid steer ``track`` is the *effective* track ``χ b`` (what the wheel map
        uses); the geometric track is set to ``track / track_scale``.

        Raises:
            ValidationError: A robot without wheels, or a value that is not finite and > 0.

        """
        self._need_wheels()
        r = check_positive("wheel_radius", wheel_radius)
        b = check_positive("track", track)
        scale = self.track_scale if self.drive == "skid_steer" else 1.0
        return replace(self, wheel_radius=float(r), track=float(b) / scale)

    @property
    def max_wheel_speed(self) -> float:
        """Largest wheel speed (rad/s) any input within the limits can ask for."""
        self._need_wheels()
        corners = np.array(
            [[m, o] for m in (self.mu_min, self.mu_max) for o in (self.omega_min, self.omega_max)]
        )
        return float(np.abs(self.wheel_speeds(corners)).max())


TURTLEBOT3 = Robot(
    name="turtlebot3",
    mu_min=-0.22,
    mu_max=0.22,
    omega_min=-2.84,
    omega_max=2.84,
    rate_hz=50.0,
    drive="differential",
    wheel_radius=0.033,
    track=0.160,
    wheel_width=0.018,
    mass=1.0,
    size=(0.138, 0.178, 0.192),
)

SCOUT_MINI = Robot(
    name="scout_mini",
    mu_min=-3.0,
    mu_max=3.0,
    omega_min=-2.523,
    omega_max=2.523,
    rate_hz=50.0,
    drive="skid_steer",
    wheel_radius=0.0875,
    track=0.490,
    wheelbase=0.463,
    wheel_width=0.09,
    mass=20.0,
    size=(0.612, 0.580, 0.245),
    # Measured in the MuJoCo model (dm_tasks): with ideal mixing the base yaws at ω/1.90,
    # matching the Coulomb-friction estimate χ = 1 + (wheelbase/track)² = 1.89.
    track_scale=1.9,
)

# The paper's own simulated robots (its PyBullet environments, measured; dm_tasks.official):
# limits are those environments' command limits, wheel_radius and track the values their
# commands are mixed with (the Scout mini env mixes with 0.175 m / 0.55 m although its
# wheels are 0.082 m and its contact track about 0.454 m).
OFFICIAL_TURTLEBOT = Robot(
    name="official_turtlebot",
    mu_min=0.0,
    mu_max=0.22,
    omega_min=-2.86,
    omega_max=2.86,
    rate_hz=50.0,
    drive="differential",
    wheel_radius=0.035,
    track=0.23,
    wheel_width=0.02,
    mass=2.4,
    size=(0.35, 0.35, 0.1),
)

OFFICIAL_SCOUT_MINI = Robot(
    name="official_scout_mini",
    mu_min=-3.0,
    mu_max=3.0,
    omega_min=-5.0,
    omega_max=5.0,
    rate_hz=50.0,
    drive="skid_steer",
    wheel_radius=0.175,
    track=0.55,
    wheelbase=0.463,
    wheel_width=0.06,
    mass=73.0,
    size=(0.612, 0.580, 0.245),
)

ROBOTS: dict[str, Robot] = {
    r.name: r for r in (TURTLEBOT3, SCOUT_MINI, OFFICIAL_TURTLEBOT, OFFICIAL_SCOUT_MINI)
}


def wheel_map(wheel_radius: float, track: float) -> np.ndarray:
    """The wheel map ``E(r, l)`` of a differential drive, shape ``(3, 2)``.

    ``ζ = E(r, l) (ω_L, ω_R)`` maps the left and right wheel speeds (rad/s) to the body
    twist ``(v_x, v_y, ω)`` (m/s, m/s, rad/s)::

        E(r, l) = [[ r/2, r/2],
                   [   0,   0],
                   [-r/l, r/l]]

    with wheel radius ``r`` and track ``l`` (m). It is the matrix form of
    :meth:`Robot.twist_from_wheels`; the twist's first and third rows are the
    ``(μ, ω)`` input, so ``E = C M`` with the 2x2 mixing ``M`` that
    :meth:`Robot.wheel_speeds` inverts.

    Example:
        >>> wheel_map(0.036, 0.23) @ np.array([1.0, 1.0])   # both wheels forward at 1 rad/s
        array([0.036, 0.   , 0.   ])

    Raises:
        ValidationError: ``wheel_radius`` or ``track`` not finite and > 0.

    """
    r = check_positive("wheel_radius", wheel_radius)
    b = check_positive("track", track)
    return np.array([[0.5 * r, 0.5 * r], [0.0, 0.0], [-r / b, r / b]])


def get_robot(name: str | Robot) -> Robot:
    """Look up a robot by name (a key of :data:`ROBOTS`); a Robot passes through."""
    if isinstance(name, Robot):
        return name
    if name not in ROBOTS:
        raise unknown_name("robot", name, ROBOTS)
    return ROBOTS[name]


def unicycle(
    mu_max: float,
    omega_max: float,
    mu_min: float | None = None,
    omega_min: float | None = None,
    rate_hz: float = 50.0,
    name: str = "unicycle",
) -> Robot:
    """A generic wheel-less unicycle with the given limits (symmetric by default)."""
    return Robot(
        name=name,
        mu_min=-mu_max if mu_min is None else mu_min,
        mu_max=mu_max,
        omega_min=-omega_max if omega_min is None else omega_min,
        omega_max=omega_max,
        rate_hz=rate_hz,
    )
