"""MJCF models of the paper's own simulated robots: ``official_turtlebot``, ``official_scout_mini``.

The paper's Figs. 7/8 come from a PyBullet simulator whose robots are not the real
Turtlebot 3 and Scout mini of :mod:`dm_tasks.models`. Measured on that simulator (its own
environments, run headless), they behave as follows; these figures are the calibration
targets of this module (see ``docs/reproducing.rst``, "The paper's simulator"):

* **Turtlebot env** — a Kobuki base (track 0.23 m, about 2.4 kg) whose wheels reach the
  commanded speed within one 20 ms control step: step gains 0.99-1.00, 93 % of a ``μ``
  step and 82 % of an ``ω`` step in the first sample, 7 % overshoot on ``ω``; the gain of
  an ``ω`` step while driving at 0.11 m/s is 0.96.
* **Scout mini env** — 73 kg (60 kg body without rotational inertia, lateral friction 0.5).
  Commands are mapped to wheel speeds with a wheel radius of 0.175 m and a track of 0.55 m,
  while the wheels are 0.082 m and the contact track about 0.454 m: the robot drives at
  0.463 of the commanded speed (friction-limited acceleration about 5 m/s², t90 0.14 s)
  and, skid-steering, yaws at 0.112 of the commanded rate (72 % of the final value in the
  first step, then a slow creep, t90 about 1.2 s); at 0.7 rad/s 0.104, driving at 0.5 m/s
  0.101, at 1.5 m/s 0.091.

Where the numbers come from (each model parameter is one of):

* *given* — stated by the simulator's environment: the command mapping (held by the
  :class:`~gmpc.robots.Robot`: ``wheel_radius`` and ``track`` are the values the command
  is mixed with), masses, the Scout's lateral friction 0.5, the Kobuki's track, the
  command limits, the 20 ms control step;
* *geometry* — the Kobuki's 0.035 m wheels and two casters, the Scout mini's 0.463 m
  wheelbase and 0.082 m wheels (the mesh the simulator drives);
* *identified* — fitted here to the step responses above with
  :func:`dm_tasks.identify.step_response` (the fit is pinned by
  ``tests/test_official_robots.py``): the Scout's torsional contact friction (sets the
  final yaw gain: 0.185 m gives 0.11), its wheel-speed loop (a proportional part ``kv``
  sets the fast part of the yaw response, an integral part ``ki`` the creep), and the
  Kobuki's wheel-speed loop (stiff enough to follow within one step);
* *mapping* — the Scout's yaw-command fade ``yaw_fade_speed`` (below), fitted with
  :func:`dm_tasks.identify.yaw_fade_speed` to the two cruising yaw gains.

Speed-dependent yaw gain. In the paper's simulator the Scout's yaw gain falls with forward
speed (0.104 from rest at 0.7 rad/s, 0.101 cruising at 0.5 m/s; 0.112 at 0.841 rad/s, 0.091
cruising at 1.5 m/s). The MuJoCo contact physics cannot give this: the yaw equilibrium of
a skid-steered base is set by the slip velocities at its contacts, and a common forward
speed of body and wheel surfaces leaves them unchanged, so no friction law of the slip —
isotropic, anisotropic or torsional — makes the gain depend on the speed (the only
speed-dependent force, the centripetal ``m v ω``, is 2 % of the friction limit at 1.5 m/s;
measured: without a fade the model yaws at 0.110 at rest and 0.110 at 1.5 m/s). Rolling
friction (``condim = 6``), the one contact term that sees the wheel's spin, moved the gain
the wrong way (+25 % at 1.5 m/s with 0.01 m), and pyramidal cones lost the fast-part/creep
shape. So the model keeps its physics for what it reproduces (the 0.46 forward gain, the
0.11 yaw gain from rest, the fast part and the creep) and adds one documented mapping in
front of the wheel mixing:
:func:`official_command` scales the commanded ``ω`` by ``1 / (1 + |μ| / v0)``, ``v0 =
7.2 m/s`` (fitted; 0.94 at 0.5 m/s, 0.83 at 1.5 m/s, 0.71 at the 3 m/s limit).
:meth:`dm_tasks.physics.Physics.wheel_command` applies it; the Turtlebot has none.

Actuation: each wheel has two actuators fed the same wheel-speed command — a ``<velocity>``
servo (``kv (w_cmd - q̇)``, the proportional part) and an ``<intvelocity>`` servo with
``kp = ki`` (``ki (∫ w_cmd dt - q)``, the integral part) — a PI speed loop, as PyBullet's
velocity motor (a constraint with a force limit) holds the wheel at the commanded speed
unless the contact forces exceed the loop's authority. :meth:`dm_tasks.task.TrackTrajectory.
before_step` repeats the wheel speeds for every actuator group.

Contacts: ellipsoidal tyres (one contact point), ``condim = 4`` (torsional friction),
elliptic cones, ``impratio = 10``, soft first touch (``solimp = 0 0.95 0.001``) as in
:mod:`dm_tasks.models`. Physics timestep 0.5 ms (40 substeps per 20 ms control step): a
wheel loop that follows within one control step has a time constant near 2 ms, and the
contact solver needs a timestep well below it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gmpc.errors import ValidationError, check_time_constant, unknown_name
from gmpc.robots import Robot

__all__ = [
    "OFFICIAL_PARAMS",
    "OfficialParams",
    "is_official",
    "official_command",
    "official_model_xml",
    "official_params_for",
]


@dataclass(frozen=True)
class OfficialParams:
    """Physical parameters of an official-simulator robot (see the module docstring).

    Attributes:
        wheel_radius: Physical wheel radius (m) (the command mapping's is on the Robot).
        contact_track: Lateral distance between left and right contact points (m).
        wheelbase: Distance between front and rear axles (m); 0 for two wheels.
        wheel_width: Tyre width (m).
        wheel_mass: Mass of one wheel (kg).
        body_inertia: Principal inertia of the body without the wheels (kg m²), (3,).
        body_com_height: Height of the body's centre of mass above the axle (m).
        casters: Positions along the body x axis (m) of frictionless caster balls.
        caster_radius: Caster ball radius (m).
        friction: Coulomb sliding friction coefficient of tyres and floor.
        torsional_friction: Torsional friction of a tyre contact (m).
        servo_kv: Proportional gain of the wheel speed loop (N m s/rad).
        servo_ki: Integral gain of the wheel speed loop (N m/rad); 0 = none.
        servo_kd: Damping (N m s/rad) of the integral servo (MuJoCo ``intvelocity`` kv).
        wheel_armature: Rotor inertia reflected through the gearbox (kg m²), per wheel.
        timestep: Physics timestep (s).
        yaw_fade_speed: Forward speed ``v0`` (m/s) of the yaw-command fade: the commanded
            ``ω`` is scaled by ``1 / (1 + |μ| / v0)`` before it is mixed into wheel speeds
            (:func:`official_command`); 0 = no fade.
        command_gain: Multipliers ``(g_μ, g_ω)`` (> 0) of the command before the fade and
            the mixing: a model-mismatch knob (``(1, 1)`` = the simulator; the study
            ``experiments/mismatch_mujoco.toml`` sweeps it). The wheel servos' control
            range grows with the larger of the two when it exceeds 1.
        command_lag: Time constant (s, >= 0; 0 = none) of a first-order lag on the command
            before the gain (the discretization of :mod:`gmpc.lag`, per control step),
            applied by :meth:`dm_tasks.physics.Physics.wheel_command`.

    """

    wheel_radius: float
    contact_track: float
    wheelbase: float
    wheel_width: float
    wheel_mass: float
    body_inertia: tuple[float, float, float]
    body_com_height: float
    casters: tuple[float, ...] = ()
    caster_radius: float = 0.0
    friction: float = 1.0
    torsional_friction: float = 0.0
    servo_kv: float = 1.0
    servo_ki: float = 0.0
    servo_kd: float = 0.0
    wheel_armature: float = 0.0
    timestep: float = 0.0005
    yaw_fade_speed: float = 0.0
    command_gain: tuple[float, float] = (1.0, 1.0)
    command_lag: float = 0.0


#: Parameters per robot name (sources in the module docstring).
OFFICIAL_PARAMS: dict[str, OfficialParams] = {
    "official_turtlebot": OfficialParams(
        wheel_radius=0.035,  # geometry (Kobuki); the command mapping uses the same
        contact_track=0.23,  # given
        wheelbase=0.0,
        wheel_width=0.02,
        wheel_mass=0.1,
        body_inertia=(0.019, 0.019, 0.037),  # a 2.2 kg disc of radius 0.175 m
        body_com_height=0.0,  # low battery pack: the base does not rock on its casters
        casters=(0.115, -0.115),
        caster_radius=0.012,
        friction=1.0,
        servo_kv=4.0,  # identified: about 90 % of a speed step in the first sample
        wheel_armature=0.002,  # geometry-like: a geared motor's reflected rotor inertia
    ),
    "official_scout_mini": OfficialParams(
        wheel_radius=0.082,  # geometry: the wheel mesh
        contact_track=0.454,  # given
        wheelbase=0.463,  # geometry: Scout mini wheelbase
        wheel_width=0.06,
        wheel_mass=3.25,  # given: 73 kg minus the 60 kg body, over four wheels
        body_inertia=(2.0, 2.0, 1e-3),  # given: no yaw inertia; roll/pitch kept finite
        body_com_height=0.05,
        friction=0.5,  # given
        torsional_friction=0.185,  # identified: final yaw gain
        servo_kv=11.0,  # identified: 72 % in the first step
        servo_ki=10.0,  # identified: the creep, t90 about 1 s
        yaw_fade_speed=7.2,  # identified: identify.yaw_fade_speed, cruising yaw gains
    ),
}

def official_command(params: OfficialParams, u: Any) -> np.ndarray:
    """The input ``(μ, ω)`` after the command gain and the yaw fade of ``params``, ``(2,)``.

    First ``(μ, ω) <- (g_μ μ, g_ω ω)`` with ``params.command_gain`` (``(1, 1)`` by
    default), then ``ω <- ω / (1 + |μ| / v0)`` with ``v0 = params.yaw_fade_speed`` (none
    when 0). The fade is the one part of the official Scout mini model that is a mapping
    rather than physics (see the module docstring, "Speed-dependent yaw gain"). The
    command lag, which has state, is applied before this by
    :meth:`dm_tasks.physics.Physics.wheel_command`.
    """
    out = np.array(u, dtype=float).reshape(2) * np.asarray(params.command_gain, dtype=float)
    if params.yaw_fade_speed > 0:
        out[1] /= 1.0 + abs(out[0]) / params.yaw_fade_speed
    return out


def _body_mass(robot: Robot, p: OfficialParams) -> float:
    """Body mass (kg): the robot's total minus its wheels."""
    n = robot.n_wheels
    return robot.mass - n * p.wheel_mass


def is_official(robot: Robot) -> bool:
    """Whether ``robot`` is modelled by this module (looked up by name)."""
    return robot.name in OFFICIAL_PARAMS


def official_params_for(robot: Robot) -> OfficialParams:
    """Default :class:`OfficialParams` of an official robot.

    Raises:
        UnknownNameError: Not an official robot.

    """
    if robot.name not in OFFICIAL_PARAMS:
        raise unknown_name("robot.name (official MuJoCo model)", robot.name, OFFICIAL_PARAMS)
    return OFFICIAL_PARAMS[robot.name]


def _f(*values: float) -> str:
    return " ".join(repr(round(float(v), 15)) for v in values)


def _positions(robot: Robot, p: OfficialParams) -> dict[str, tuple[float, float]]:
    hb, hl = 0.5 * p.contact_track, 0.5 * p.wheelbase
    if robot.drive == "differential":
        return {"left": (0.0, hb), "right": (0.0, -hb)}
    return {"front_left": (hl, hb), "front_right": (hl, -hb),
            "rear_left": (-hl, hb), "rear_right": (-hl, -hb)}


def official_model_xml(robot: Robot, params: OfficialParams | None = None) -> str:
    """Write the MJCF of an official-simulator robot (frames and names as in ``models``).

    The base frame is the wheel-axle midpoint at wheel-centre height; wheel ``<w>`` is body
    ``wheel_<w>`` on hinge ``<w>``; actuators ``<w>`` (proportional) and ``<w>_i``
    (integral, when ``servo_ki > 0``), in :attr:`Robot.wheel_names` order.

    Raises:
        ValidationError: A unicycle, wheels heavier than the robot, a non-positive
            radius, timestep or command gain, a negative command lag or yaw fade speed.

    """
    if robot.drive == "unicycle":
        raise ValidationError("robot.drive", "a MuJoCo model needs 'differential' or 'skid_steer'")
    p = official_params_for(robot) if params is None else params
    for name in ("wheel_radius", "contact_track", "timestep"):
        if not getattr(p, name) > 0:
            raise ValidationError(f"OfficialParams.{name}", f"must be > 0, got {getattr(p, name)}")
    gain = np.asarray(p.command_gain, dtype=float)
    if gain.shape != (2,) or not np.all(gain > 0):
        raise ValidationError("OfficialParams.command_gain",
                              f"must be two gains > 0, got {p.command_gain!r}")
    check_time_constant("OfficialParams.command_lag", p.command_lag)
    if p.yaw_fade_speed < 0:
        raise ValidationError("OfficialParams.yaw_fade_speed",
                              f"must be >= 0 (0 = no fade), got {p.yaw_fade_speed}")
    body_mass = _body_mass(robot, p)
    if body_mass <= 0:
        raise ValidationError("OfficialParams.wheel_mass", "the wheels outweigh the robot")
    r = p.wheel_radius
    wmax = robot.max_wheel_speed * max(1.0, float(gain.max()))
    tors = p.torsional_friction
    fric = f"{_f(p.friction)} {_f(tors)} 0.0001"
    condim = 4 if tors > 0 else 3
    body = [
        f'<inertial pos="0 0 {_f(p.body_com_height)}" mass="{_f(body_mass)}" '
        f'diaginertia="{_f(*p.body_inertia)}"/>',
        f'<geom name="chassis" class="visual" type="box" pos="0 0 {_f(p.body_com_height)}" '
        f'size="{_f(0.5 * max(p.wheelbase, 2 * r) + r, 0.5 * p.contact_track, 0.03)}" '
        'material="body"/>',
    ]
    for i, x in enumerate(p.casters):
        body.append(
            f'<geom name="caster{i}" class="caster" '
            f'pos="{_f(x, 0.0, p.caster_radius - r + 0.001)}" '
            f'size="{_f(p.caster_radius)}" mass="0.01"/>'
        )
    actuators = []
    for n, (x, y) in _positions(robot, p).items():
        body.append(
            f'<body name="wheel_{n}" pos="{_f(x, y, 0.0)}">\n'
            f'  <joint name="{n}" type="hinge" axis="0 1 0" armature="{_f(p.wheel_armature)}"/>\n'
            f'  <geom name="tyre_{n}" class="tyre" size="{_f(r, 0.5 * p.wheel_width, r)}" '
            f'mass="{_f(p.wheel_mass)}"/>\n</body>'
        )
        if p.servo_kv > 0:
            actuators.append(f'<velocity name="{n}" joint="{n}" kv="{_f(p.servo_kv)}" '
                             f'ctrlrange="{_f(-wmax, wmax)}"/>')
    if p.servo_ki > 0:
        actuators += [f'<intvelocity name="{n}_i" joint="{n}" kp="{_f(p.servo_ki)}" '
                      f'kv="{_f(p.servo_kd)}" '
                      f'ctrlrange="{_f(-wmax, wmax)}" actrange="-1e9 1e9"/>'
                      for n in robot.wheel_names]
    return f"""<mujoco model="{robot.name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{_f(p.timestep)}" integrator="implicitfast" cone="elliptic" impratio="10"
          solver="Newton" iterations="50" tolerance="1e-10"/>
  <visual>
    <global offwidth="1280" offheight="1280"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".82 .82 .82" rgb2=".72 .72 .72"
             width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="4 4" texuniform="true" specular="0"/>
    <material name="body" rgba=".45 .30 .25 1"/>
    <material name="tyre" rgba=".08 .08 .08 1"/>
    <material name="caster" rgba=".6 .6 .6 1"/>
  </asset>
  <default>
    <default class="tyre">
      <geom type="ellipsoid" condim="{condim}" friction="{fric}" solimp="0 0.95 0.001"
            material="tyre" contype="1" conaffinity="0"/>
    </default>
    <default class="caster">
      <geom type="sphere" condim="1" priority="1" friction="0 0 0" material="caster"
            contype="1" conaffinity="0"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" mass="0"/>
    </default>
  </default>
  <worldbody>
    <light name="sun" pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="50 50 0.1" material="grid" condim="{condim}"
          friction="{fric}" solimp="0 0.95 0.001" contype="0" conaffinity="1"/>
    <camera name="top" pos="0 0 {_f(8 * max(p.contact_track, 0.3) + 1)}" mode="fixed"/>
    <body name="base" pos="0 0 {_f(r)}">
      <freejoint name="root"/>
{chr(10).join("      " + line for b in body for line in b.splitlines())}
    </body>
  </worldbody>
  <actuator>
{chr(10).join("    " + a for a in actuators)}
  </actuator>
</mujoco>
"""
