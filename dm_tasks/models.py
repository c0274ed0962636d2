"""MJCF models of the Turtlebot 3 Burger and the Scout mini, generated from :mod:`gmpc.robots`.

One source of dimensions: every length (wheel radius, track, wheelbase, tyre width, body
size) and the total mass come from the :class:`~gmpc.robots.Robot`; this module only adds
what a kinematic description lacks — how the mass is split, the motor servos, the
suspension, friction and the solver — in :class:`ModelParams` (defaults per robot in
:data:`PARAMS`). :func:`model_xml` writes the MJCF from primitives only (no meshes);
saved to a file it opens in MuJoCo's ``simulate`` viewer.

Frames. World z up, ground plane ``floor``. The base body ``base`` hangs on the free
joint ``root``; its frame origin is the wheel-axle midpoint (the point the unicycle model
moves), x forward, y left, at the wheel-centre height. Wheel ``<w>`` (names from
:attr:`Robot.wheel_names`) is body ``wheel_<w>`` on hinge ``<w>`` about the body y axis (a
positive speed rolls forward), driven by actuator ``<w>``.

Turtlebot 3 Burger (``drive="differential"``):
    two wheels, r = 0.033 m, width 0.018 m, at y = ±0.080 m (track 0.160 m); chassis box
    0.138 x 0.132 x 0.172 m, 10 mm above the floor, centred 32 mm behind the axle (as the
    ROBOTIS URDF's ``base_link``); ball caster of radius 10 mm, 81 mm behind the axle.
    Masses: wheels 0.030 kg each, caster 0.010 kg, chassis 0.930 kg (total 1.0 kg).
Scout mini (``drive="skid_steer"``):
    four wheels, r = 0.0875 m, width 0.09 m, at x = ±0.2315 m (wheelbase 0.463 m) and
    y = ±0.245 m (track 0.490 m), each on a sprung vertical slide (``suspension_<w>``,
    10 mm static deflection, critically damped) that stands in for the real robot's
    independent suspension; chassis box 0.612 x 0.38 x 0.13 m, 0.115 m above the floor.
    Masses: wheels 0.8 kg and struts 0.05 kg each, chassis 16.6 kg (total 20 kg).

Actuators: one MuJoCo ``<intvelocity>`` (integrated-velocity servo) per wheel, named like
the wheel. Its control is the wheel speed ``w_cmd`` (rad/s) with ``ctrlrange =
±robot.max_wheel_speed``, the largest wheel speed an input inside Table I's limits asks
for. MuJoCo integrates the command into a target angle ``q*`` and applies
``τ = kp (q* - q) - kv q̇``:

* zero steady-state speed error however hard the tyres scrub, as a motor driver's PI
  speed loop gives;
* ``kp = I_eff ω_n²``, ``kv = 2 ζ I_eff ω_n`` (:func:`servo_gains`), ``ζ = 1``, with
  ``I_eff`` the wheel's inertia plus the robot's mass reflected through it
  (``m r² / n_wheels``), ``ω_n`` = 20 rad/s (Turtlebot) and 60 rad/s (Scout): a speed step
  is followed smoothly with a lag of about ``2 ζ / ω_n`` (0.1 s / 0.033 s);
* the Turtlebot's bandwidth is limited by its pitch mode: the light, top-heavy robot with
  one rear caster rocks forward when it brakes, and at ``ω_n`` >= 25 rad/s the servo
  excites the rocking (speed overshoot, closed loops that chatter);
* the Scout's hub motors must be stiffer: the paper's GMPC weights tolerate little delay
  with the Scout's large input limits (a 2-step input delay on the kinematic plant
  already makes that loop oscillate);
* not a plain ``<velocity>`` servo: without integral action scrubbing tyres (about
  4 N m per Scout wheel) become a large speed error unless ``kv`` is huge, and a ``kv``
  whose time constant nears the timestep breaks the contact solver (it computes contact
  forces with the undamped mass matrix while ``implicitfast`` damps the wheel, and a
  stiff velocity servo launched the robot at three times the commanded speed);
* no torque limit: the traction limit ``μ N r`` binds first (0.1 N m per Turtlebot wheel
  vs the Dynamixel XL430's 1.5 N m stall torque), and a clamped actuator force loses its
  implicit damping and chatters.

Contacts and friction, chosen so that skid steering behaves:

* Tyres are ellipsoids with semi-axes ``(r, width/2, r)``: a round wheel in the rolling
  plane that touches the floor in one point. (MuJoCo's cylinder-plane collider gives a
  contact at each tyre edge; their scrubbing resists yaw and makes even the differential
  Turtlebot lose 10-20 % of its yaw rate.)
* Isotropic Coulomb friction ``μ = 1.0`` (rubber on a hard floor), ``condim = 3``, on
  tyres and floor; only the tyres and the caster collide, only with the floor.
* The Turtlebot's caster is a sphere with ``condim = 1`` (frictionless) and
  ``priority = 1`` so that its condim, not the floor's, is used: it carries load but
  neither brakes nor steers.
* ``solimp = "0 0.95 0.001"`` on tyres and floor: the contact impedance rises from 0 at
  first touch to 0.95 at 1 mm penetration. In MuJoCo's convex soft-contact model a
  sliding contact also produces a separating normal velocity; with the default stiff
  impedance a skid-steered wheel then hops, loses contact and the yaw rate becomes
  erratic. Soft first touch (the usual fix for MuJoCo cars) keeps all four contacts
  closed; at rest the tyres sink less than 1 mm into the floor.
* ``cone="elliptic"``, ``impratio = 10``: elliptic cones do not give the pyramid's
  extra grip on the diagonal (a skid-steered wheel slips obliquely), and the large
  impratio makes friction stiff relative to the normal force, so a rolling wheel barely
  creeps. Newton solver, 50 iterations, tolerance 1e-10; integrator ``implicitfast``.

Result. With isotropic Coulomb friction and equal wheel loads a skid-steered base yaws
slower than ideal mixing predicts, as if its track were ``χ b`` with ``χ = 1 + (l/b)² =
1.89`` (``l`` the wheelbase). The model reproduces this: with ideal mixing the Scout yaws
at ``ω / 1.90`` for inputs from (0.15 m/s, 0.2 rad/s) to (2 m/s, 1.5 rad/s); with
:attr:`Robot.track_scale` = 1.9 its open-loop circles have radii within 5 % of ``μ/ω``.
The differential Turtlebot follows ideal mixing to 0.1 %.

Timing: physics timestep 2 ms (:data:`TIMESTEP`); a 50 Hz control period is 10 substeps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from gmpc.errors import ValidationError, unknown_name
from gmpc.kinds import keep_outs_of as obstacles_of
from gmpc.kinds import parse
from gmpc.robots import Robot

__all__ = [
    "GRAVITY",
    "ModelParams",
    "PARAMS",
    "TIMESTEP",
    "model_xml",
    "params_for",
    "effective_inertia",
    "servo_gains",
    "wheel_positions",
]

#: Physics timestep (s). Control periods must be integer multiples of it.
TIMESTEP = 0.002

#: Gravitational acceleration (m/s²), MuJoCo's default.
GRAVITY = 9.81


@dataclass(frozen=True)
class ModelParams:
    """Physical parameters a :class:`~gmpc.robots.Robot` does not hold.

    Attributes:
        wheel_mass: Mass of one wheel (kg), a solid ellipsoid.
        caster_mass: Mass of the caster ball (kg).
        caster_radius: Caster ball radius (m); 0 = no caster.
        caster_x: Caster position along the body x axis (m, negative = behind the axle).
        chassis_x: Chassis box centre along the body x axis (m).
        chassis_size: Chassis box (length, width, height) (m).
        clearance: Height of the chassis bottom above the floor (m).
        servo_bandwidth: Natural frequency ω_n (rad/s) of the wheel speed servo.
        servo_damping: Damping ratio ζ of the wheel speed servo.
        suspension_travel: Static deflection (m) of a sprung, critically damped vertical
            slide per wheel; 0 = wheels rigidly on the chassis.
        strut_mass: Mass of each suspension strut body (kg), when there is a suspension.
        friction: Tyre and floor sliding friction coefficient μ (-).
        contact_solimp: MuJoCo ``solimp`` of tyre and floor contacts.

    """

    wheel_mass: float
    caster_mass: float
    caster_radius: float
    caster_x: float
    chassis_x: float
    chassis_size: tuple[float, float, float]
    clearance: float
    servo_bandwidth: float
    servo_damping: float = 1.0
    suspension_travel: float = 0.0
    strut_mass: float = 0.05
    friction: float = 1.0
    contact_solimp: tuple[float, float, float] = (0.0, 0.95, 0.001)


#: Default parameters per robot name.
PARAMS: dict[str, ModelParams] = {
    "turtlebot3": ModelParams(
        wheel_mass=0.030,
        caster_mass=0.010,
        caster_radius=0.010,
        caster_x=-0.081,
        chassis_x=-0.032,
        chassis_size=(0.138, 0.132, 0.172),
        clearance=0.010,
        servo_bandwidth=20.0,
    ),
    "scout_mini": ModelParams(
        wheel_mass=0.8,
        caster_mass=0.0,
        caster_radius=0.0,
        caster_x=0.0,
        chassis_x=0.0,
        chassis_size=(0.612, 0.380, 0.130),
        clearance=0.115,
        servo_bandwidth=60.0,
        suspension_travel=0.01,
    ),
}


def params_for(robot: Robot) -> ModelParams:
    """Default :class:`ModelParams` of a robot (looked up by its name).

    Raises:
        UnknownNameError: No parameters for this robot's name.

    """
    if robot.name not in PARAMS:
        raise unknown_name("robot.name (MuJoCo model)", robot.name, PARAMS)
    return PARAMS[robot.name]


def _f(*values: float) -> str:
    return " ".join(repr(round(float(v), 15)) for v in values)


def wheel_positions(robot: Robot) -> dict[str, tuple[float, float]]:
    """Wheel centres ``(x, y)`` (m) in the base frame, keyed by wheel name."""
    half_b, half_l = 0.5 * robot.track, 0.5 * robot.wheelbase
    if robot.drive == "differential":
        return {"left": (0.0, half_b), "right": (0.0, -half_b)}
    return {
        "front_left": (half_l, half_b),
        "front_right": (half_l, -half_b),
        "rear_left": (-half_l, half_b),
        "rear_right": (-half_l, -half_b),
    }


def effective_inertia(robot: Robot, params: ModelParams) -> float:
    """Inertia (kg m²) one wheel's motor sees: ``m_w r² / 2 + m r² / n_wheels``."""
    r = robot.wheel_radius
    return 0.5 * params.wheel_mass * r * r + robot.mass * r * r / robot.n_wheels


def servo_gains(robot: Robot, params: ModelParams) -> tuple[float, float]:
    """Gains ``(kp, kv)`` (N m/rad, N m s/rad) of the wheel speed servo.

    ``kp = I_eff ω_n²``, ``kv = 2 ζ I_eff ω_n`` with :func:`effective_inertia` ``I_eff``.
    """
    inertia = effective_inertia(robot, params)
    w = params.servo_bandwidth
    return inertia * w * w, 2.0 * params.servo_damping * inertia * w


def _wheel(robot: Robot, p: ModelParams, name: str, x: float, y: float) -> str:
    r, w = robot.wheel_radius, robot.wheel_width
    wheel = (
        f'<joint name="{name}" type="hinge" axis="0 1 0"/>\n'
        f'<geom name="tyre_{name}" class="tyre" size="{_f(r, 0.5 * w, r)}" '
        f'mass="{_f(p.wheel_mass)}"/>\n'
        f'<geom name="hub_{name}" class="visual" type="box" '
        f'size="{_f(0.6 * r, 0.5 * w + 0.001, 0.12 * r)}" material="hub"/>'
    )
    if p.suspension_travel <= 0:
        return f'<body name="wheel_{name}" pos="{_f(x, y, 0.0)}">\n{_indent(wheel, 2)}\n</body>'
    m_corner = robot.mass / robot.n_wheels
    k = m_corner * GRAVITY / p.suspension_travel
    c = 2.0 * (k * m_corner) ** 0.5
    strut = (
        f'<joint name="suspension_{name}" type="slide" axis="0 0 1" stiffness="{_f(k)}" '
        f'damping="{_f(c)}" springref="{_f(-p.suspension_travel)}" '
        f'range="{_f(-0.5 * r, 0.5 * r)}"/>\n'
        f'<geom name="strut_{name}" class="visual" type="sphere" size="{_f(0.2 * r)}" '
        f'mass="{_f(p.strut_mass)}" material="hub"/>\n'
        f'<body name="wheel_{name}">\n{_indent(wheel, 2)}\n</body>'
    )
    return f'<body name="strut_{name}" pos="{_f(x, y, 0.0)}">\n{_indent(strut, 2)}\n</body>'


def _actuator(name: str, kp: float, kv: float, wmax: float) -> str:
    return (
        f'<intvelocity name="{name}" joint="{name}" kp="{_f(kp)}" kv="{_f(kv)}" '
        f'ctrlrange="{_f(-wmax, wmax)}"/>'
    )


def _indent(text: str, n: int) -> str:
    return "\n".join(" " * n + line for line in text.splitlines())


#: Height (m) of the obstacle cylinders.
OBSTACLE_HEIGHT = 0.3


def obstacle_xml(obstacles: Any) -> str:
    """Geoms ``obstacle_j`` for keep-outs (world frame), and the assets they need.

    Each keep-out gives its own geom (:meth:`gmpc.kinds.keepout.KeepOut.mjcf`): a
    cylinder for a circle, an ellipsoid for an ellipse, a prism mesh for a polygon,
    :data:`OBSTACLE_HEIGHT` tall. A static one is a geom of the world body; a moving one
    (non-zero velocity) the geom of a mocap body ``obstacle_body_j`` at its ``t = 0``
    place, which :meth:`dm_tasks.physics.Physics.move_obstacles` moves along
    ``origin + v t``. They collide with the robot's tyres and caster (``conaffinity`` 1)
    but not with the floor; :meth:`dm_tasks.physics.Physics.obstacle_contacts` counts the
    contacts.

    Args:
        obstacles: Keep-out declarations (:mod:`gmpc.kinds`, or their tables).

    Returns:
        The geoms (for the world body); :func:`obstacle_assets` gives the assets they
        need (a polygon's mesh), for the top level.
    """
    out = []
    for j, ob in enumerate(obstacles_of(parse(list(obstacles)))):
        _, geom = ob.mjcf(f"obstacle_{j}", 0.5 * OBSTACLE_HEIGHT)
        out.append(geom)
    return "\n".join(out)


def obstacle_assets(obstacles: Any) -> str:
    """The ``<asset>`` section the keep-outs' geoms need (``""`` when none do)."""
    assets = [ob.mjcf(f"obstacle_{j}", 0.5 * OBSTACLE_HEIGHT)[0]
              for j, ob in enumerate(obstacles_of(parse(list(obstacles))))]
    assets = [a for a in assets if a]
    return f"<asset>{''.join(assets)}</asset>" if assets else ""


def model_xml(robot: Robot, params: ModelParams | None = None, obstacles: Any = ()) -> str:
    """Write the MJCF model of a wheeled robot on a ground plane.

    Args:
        robot: A robot with wheels (``drive`` differential or skid_steer), mass > 0.
        params: Physical parameters; default :func:`params_for` ``(robot)``.
        obstacles: Keep-outs, geoms in the world (:func:`obstacle_xml`).

    Returns:
        The MJCF XML string (every element named).

    Raises:
        ValidationError: A unicycle without wheels, a non-positive mass, or wheels,
            struts and caster heavier than the robot.

    """
    if robot.drive == "unicycle":
        raise ValidationError("robot.drive", "a MuJoCo model needs 'differential' or 'skid_steer'")
    if not robot.mass > 0:
        raise ValidationError("robot.mass", f"must be > 0 for a MuJoCo model, got {robot.mass}")
    p = params_for(robot) if params is None else params
    if not p.servo_bandwidth > 0:
        raise ValidationError("ModelParams.servo_bandwidth", "must be > 0")
    r = robot.wheel_radius
    struts = robot.n_wheels * p.strut_mass if p.suspension_travel > 0 else 0.0
    chassis_mass = robot.mass - robot.n_wheels * p.wheel_mass - p.caster_mass - struts
    if chassis_mass <= 0:
        raise ValidationError(
            "ModelParams.wheel_mass", "wheels, struts and caster outweigh the robot"
        )
    wmax = robot.max_wheel_speed
    kp, kv = servo_gains(robot, p)
    cl, cw, ch = p.chassis_size
    cz = p.clearance + 0.5 * ch - r  # the base frame sits at the wheel-centre height r
    extent = max(robot.size[0], robot.size[1], 2 * r)
    fric = f"{_f(p.friction)} 0.005 0.0001"
    solimp = _f(*p.contact_solimp)

    body = [
        f'<geom name="chassis" class="visual" type="box" pos="{_f(p.chassis_x, 0.0, cz)}" '
        f'size="{_f(0.5 * cl, 0.5 * cw, 0.5 * ch)}" mass="{_f(chassis_mass)}" material="body"/>',
        f'<geom name="heading" class="visual" type="box" '
        f'pos="{_f(p.chassis_x + 0.3 * cl, 0.0, cz + 0.5 * ch + 0.002)}" '
        f'size="{_f(0.18 * cl, 0.08 * cw, 0.002)}" material="heading"/>',
    ]
    if p.caster_radius > 0:
        body.append(
            f'<geom name="caster" class="caster" pos="{_f(p.caster_x, 0.0, p.caster_radius - r)}" '
            f'size="{_f(p.caster_radius)}" mass="{_f(p.caster_mass)}"/>'
        )
    body += [_wheel(robot, p, n, x, y) for n, (x, y) in wheel_positions(robot).items()]
    actuators = [_actuator(n, kp, kv, wmax) for n in robot.wheel_names]

    return f"""<mujoco model="{robot.name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{_f(TIMESTEP)}" integrator="implicitfast" cone="elliptic" impratio="10"
          solver="Newton" iterations="50" tolerance="1e-10"/>
  <visual>
    <global offwidth="1280" offheight="1280"/>
    <headlight ambient=".35 .35 .35" diffuse=".35 .35 .35" specular="0 0 0"/>
    <quality shadowsize="2048"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".82 .82 .82" rgb2=".72 .72 .72"
             width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="4 4" texuniform="true" specular="0"/>
    <material name="body" rgba=".25 .30 .38 1"/>
    <material name="tyre" rgba=".08 .08 .08 1"/>
    <material name="hub" rgba=".85 .55 .10 1"/>
    <material name="caster" rgba=".6 .6 .6 1"/>
    <material name="heading" rgba=".9 .15 .15 1"/>
  </asset>
  {obstacle_assets(obstacles)}
  <default>
    <default class="tyre">
      <geom type="ellipsoid" condim="3" friction="{fric}" solimp="{solimp}" material="tyre"
            contype="1" conaffinity="0"/>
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
    <light name="sun" pos="0 0 6" dir="0 0 -1" directional="true" diffuse=".45 .45 .45"
           specular=".05 .05 .05"/>
    <geom name="floor" type="plane" size="50 50 0.1" material="grid" condim="3"
          friction="{fric}" solimp="{solimp}" contype="0" conaffinity="1"/>
    <camera name="top" pos="0 0 {_f(8 * extent + 1)}" mode="fixed"/>
{_indent(obstacle_xml(obstacles), 4)}
    <body name="base" pos="0 0 {_f(r)}">
      <freejoint name="root"/>
      <camera name="chase" pos="{_f(-6 * extent, 0, 3 * extent)}" xyaxes="0 -1 0 .45 0 .9"
              mode="trackcom"/>
{_indent(chr(10).join(body), 6)}
    </body>
  </worldbody>
  <actuator>
{_indent(chr(10).join(actuators), 4)}
  </actuator>
</mujoco>
"""
