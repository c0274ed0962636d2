"""dm_tasks: MJCF models, the tracking task, dm_env conformance, MujocoPlant, rendering."""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET

import numpy as np
import pytest

# without the 'mujoco' extra: skip this module with the message naming it
dm_tasks = pytest.importorskip("dm_tasks")

import dm_env  # noqa: E402

from dm_tasks import models, render  # noqa: E402
from dm_tasks.plant import MujocoPlant  # noqa: E402
from gmpc.errors import UnknownNameError, ValidationError  # noqa: E402
from gmpc.lie import se2  # noqa: E402
from gmpc.metrics import heading_error, position_error  # noqa: E402
from gmpc.plants import KinematicPlant, Plant  # noqa: E402
from gmpc.references import circle, from_inputs  # noqa: E402
from gmpc.robots import SCOUT_MINI, TURTLEBOT3, Robot  # noqa: E402

#: Effective-track factor measured for the Scout mini model (see dm_tasks.models).
SCOUT_TRACK_SCALE = 1.9
SCOUT_CALIBRATED = dataclasses.replace(SCOUT_MINI, track_scale=SCOUT_TRACK_SCALE)

TASK_IDS = [f"{r}-{ref}" for r, ref in dm_tasks.ALL_TASKS]


def fit_circle(xy: np.ndarray) -> tuple[float, np.ndarray]:
    """Algebraic (Kasa) least-squares circle fit: radius and centre."""
    A = np.column_stack([2 * xy, np.ones(len(xy))])
    b = np.sum(xy * xy, axis=1)
    cx, cy, c = np.linalg.lstsq(A, b, rcond=None)[0]
    return float(np.sqrt(c + cx * cx + cy * cy)), np.array([cx, cy])


def run_open_loop(robot: Robot, u, seconds: float) -> tuple[np.ndarray, np.ndarray, object]:
    steps = int(round(seconds / robot.dt))
    env = dm_tasks.load(robot, circle(mu=u[0], omega=u[1], steps=steps), start_offset=(0, 0, 0))
    ts = env.reset()
    poses, twists = [ts.observation["pose"]], []
    while not ts.last():
        ts = env.step(np.asarray(u, dtype=float))
        poses.append(ts.observation["pose"])
        twists.append(ts.observation["twist"])
    return np.array(poses), np.array(twists), env


# ---------------------------------------------------------------------------- models


@pytest.mark.parametrize("robot", [TURTLEBOT3, SCOUT_MINI], ids=lambda r: r.name)
def test_model_dimensions_masses_and_actuators(robot: Robot) -> None:
    physics = dm_tasks.Physics.from_robot(robot)
    m = physics.model
    assert m.opt.timestep <= 0.002
    assert m.body_subtreemass[m.body("base").id] == pytest.approx(robot.mass, abs=1e-9)
    assert m.nu == robot.n_wheels
    assert [m.actuator(i).name for i in range(m.nu)] == list(robot.wheel_names)
    np.testing.assert_allclose(
        m.actuator_ctrlrange, [[-robot.max_wheel_speed, robot.max_wheel_speed]] * m.nu
    )
    physics.set_planar_pose((0.0, 0.0, 0.0))
    for name, (x, y) in models.wheel_positions(robot).items():
        centre = physics.named.data.xpos[f"wheel_{name}"]
        assert centre[:2] == pytest.approx([x, y], abs=2e-3)
        assert m.geom(f"tyre_{name}").size[0] == pytest.approx(robot.wheel_radius)
    ys = [abs(y) for _, y in models.wheel_positions(robot).values()]
    assert ys == pytest.approx([0.5 * robot.track] * robot.n_wheels)


@pytest.mark.parametrize("robot", [TURTLEBOT3, SCOUT_MINI], ids=lambda r: r.name)
def test_every_mjcf_element_is_named(robot: Robot) -> None:
    root = ET.fromstring(models.model_xml(robot))
    named = {
        "body",
        "geom",
        "joint",
        "freejoint",
        "camera",
        "light",
        "texture",
        "material",
        "intvelocity",
    }
    sections = [root.find(tag) for tag in ("worldbody", "asset", "actuator")]
    elements = [e for sec in sections for e in sec.iter() if e.tag in named]
    assert len(elements) >= 10 + 3 * robot.n_wheels
    assert all(e.get("name") for e in elements), [e.tag for e in elements if not e.get("name")]
    for tag in named:  # MuJoCo names are unique per element type
        names = [e.get("name") for e in elements if e.tag == tag]
        assert len(names) == len(set(names)), tag


def test_model_rejects_a_unicycle_and_unknown_parameters() -> None:
    from gmpc.robots import unicycle

    with pytest.raises(ValidationError, match="robot.drive"):
        models.model_xml(unicycle(1.0, 1.0))
    with pytest.raises(UnknownNameError, match="turtlebot3"):
        models.params_for(dataclasses.replace(TURTLEBOT3, name="turtlebot4"))


# ---------------------------------------------------------------------------- open loop


def test_turtlebot_constant_input_drives_the_commanded_circle() -> None:
    u = (0.15, 0.5)  # radius 0.3 m, 10 s = 0.8 turns
    poses, twists, _ = run_open_loop(TURTLEBOT3, u, 10.0)
    radius, centre = fit_circle(poses[50:, :2])
    expected = u[0] / u[1]
    assert abs(radius / expected - 1) < 0.10
    assert np.linalg.norm(centre - [0.0, expected]) < 0.10 * expected
    assert twists[-100:, 2].mean() == pytest.approx(u[1], rel=0.05)
    assert twists[-100:, 0].mean() == pytest.approx(u[0], rel=0.05)


def test_scout_constant_input_drives_the_commanded_circle_with_calibrated_track() -> None:
    u = (0.5, 0.5)  # radius 1 m, 10 s = 0.8 turns
    poses, _, _ = run_open_loop(SCOUT_CALIBRATED, u, 10.0)
    radius, centre = fit_circle(poses[50:, :2])
    expected = u[0] / u[1]
    assert abs(radius / expected - 1) < 0.25
    assert np.linalg.norm(centre - [0.0, expected]) < 0.25 * expected


def test_scout_skid_steering_loses_yaw_rate_like_coulomb_friction() -> None:
    # Ideal mixing (track_scale 1): the base yaws at ω / χ with χ ≈ 1 + (l/b)² = 1.89.
    u = (0.5, 0.5)
    _, twists, _ = run_open_loop(dataclasses.replace(SCOUT_MINI, track_scale=1.0), u, 4.0)
    chi = u[1] / twists[-100:, 2].mean()
    coulomb = 1 + (SCOUT_MINI.wheelbase / SCOUT_MINI.track) ** 2
    assert chi == pytest.approx(coulomb, rel=0.10)
    assert twists[-100:, 0].mean() == pytest.approx(u[0], rel=0.05)


@pytest.mark.parametrize("robot", ["turtlebot3", "scout_mini"])
def test_zero_action_keeps_the_robot_still(robot: str) -> None:
    env = dm_tasks.load(
        robot, "circle", reference_kwargs={"steps": 100}, start_offset=(0.3, -0.2, 2.0)
    )
    ts = env.reset()
    start = ts.observation["pose"]
    while not ts.last():
        ts = env.step(np.zeros(2))
    end = ts.observation["pose"]
    assert np.hypot(*(end[:2] - start[:2])) < 1e-3
    assert abs(end[2] - start[2]) < 1e-3
    assert np.abs(ts.observation["twist"]).max() < 1e-3


@pytest.mark.parametrize("robot", [TURTLEBOT3, SCOUT_MINI], ids=lambda r: r.name)
def test_actions_outside_the_limits_are_clipped_and_flagged(robot: Robot) -> None:
    env = dm_tasks.load(robot, "circle", reference_kwargs={"steps": 10})
    env.reset()
    ts = env.step(np.array([10.0, -10.0]))
    assert env.task.last_saturated is True
    assert ts.observation["saturated"][0] == 1.0
    np.testing.assert_allclose(env.task.last_applied, [robot.mu_max, robot.omega_min])
    np.testing.assert_allclose(
        env.physics.wheel_commands(), robot.wheel_speeds([robot.mu_max, robot.omega_min])
    )
    assert np.abs(env.physics.wheel_commands()).max() <= robot.max_wheel_speed + 1e-12
    ts = env.step(0.5 * robot.u_max)
    assert env.task.last_saturated is False
    assert ts.observation["saturated"][0] == 0.0
    np.testing.assert_allclose(env.task.last_applied, 0.5 * robot.u_max)
    with pytest.raises(ValidationError, match="action"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValidationError, match="action"):
        env.step(np.zeros(3))


# ---------------------------------------------------------------------------- dm_env


@pytest.mark.parametrize(("robot", "ref"), dm_tasks.ALL_TASKS, ids=TASK_IDS)
def test_dm_env_conformance(robot: str, ref: str) -> None:
    env = dm_tasks.load(robot, ref, reference_kwargs={"steps": 50}, random=3)
    obs_spec, act_spec = env.observation_spec(), env.action_spec()
    np.testing.assert_array_equal(act_spec.minimum, env.task.robot.u_min)
    np.testing.assert_array_equal(act_spec.maximum, env.task.robot.u_max)
    assert env.control_timestep() == pytest.approx(0.02)
    n_sub = 40 if robot.startswith("official_") else 10  # official models: 0.5 ms physics
    assert env.control_timestep() / env.physics.timestep() == pytest.approx(n_sub)
    ts = env.reset()
    assert ts.step_type == dm_env.StepType.FIRST and ts.reward is None and ts.discount is None
    types, rewards = [], []
    for _ in range(1000):
        for key, spec in obs_spec.items():
            spec.validate(ts.observation[key])
        if ts.last():
            break
        action = act_spec.validate(
            np.clip(ts.observation["reference_input"], act_spec.minimum, act_spec.maximum)
        )
        ts = env.step(action)
        types.append(ts.step_type)
        rewards.append(ts.reward)
    assert len(types) == env.task.reference.steps == 50
    assert all(t == dm_env.StepType.MID for t in types[:-1])
    assert types[-1] == dm_env.StepType.LAST and ts.discount == 1.0
    assert all(0.0 <= r <= 1.0 for r in rewards)
    assert env.step(np.zeros(2)).step_type == dm_env.StepType.FIRST  # auto-reset


@pytest.mark.parametrize(("robot", "ref"), dm_tasks.ALL_TASKS, ids=TASK_IDS)
def test_same_seed_gives_identical_episodes(robot: str, ref: str) -> None:
    def episode(seed: int) -> list[np.ndarray]:
        env = dm_tasks.load(robot, ref, reference_kwargs={"steps": 20}, random=seed)
        ts = env.reset()
        out = [np.concatenate([np.ravel(v) for v in ts.observation.values()])]
        while not ts.last():
            ts = env.step(ts.observation["reference_input"] + [0.05, 0.1])
            out.append(np.concatenate([np.ravel(v) for v in ts.observation.values()]))
        return out

    a, b, c = episode(11), episode(11), episode(12)
    assert len(a) == 21
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])  # another seed samples another start offset


def test_observations_reference_window_error_and_reward() -> None:
    ref = circle(steps=12)
    env = dm_tasks.load("turtlebot3", ref, start_offset=(0.0, 0.0, 0.0), n_lookahead=5)
    ts = env.reset()
    obs = ts.observation
    assert list(obs) == [
        "pose",
        "twist",
        "wheel_speeds",
        "reference_pose",
        "reference_input",
        "reference_lookahead",
        "tracking_error",
        "saturated",
    ]
    np.testing.assert_allclose(obs["pose"], ref.xytheta[0], atol=1e-9)
    np.testing.assert_allclose(obs["tracking_error"], [0.0, 0.0], atol=1e-9)
    assert env.task.get_reward(env.physics) == pytest.approx(1.0)
    for k in range(1, 13):
        ts = env.step(np.array([0.2, -0.5]))
        obs = ts.observation
        np.testing.assert_array_equal(obs["reference_pose"], ref.xytheta[k])
        np.testing.assert_array_equal(obs["reference_input"], ref.u_d[min(k, 11)])
        idx = np.minimum(np.arange(k + 1, k + 6), 12)
        np.testing.assert_array_equal(obs["reference_lookahead"], ref.xytheta[idx])
        e = obs["tracking_error"]
        assert e[0] == pytest.approx(position_error(obs["pose"], ref.xytheta[k]), abs=1e-12)
        assert e[1] == pytest.approx(heading_error(obs["pose"], ref.xytheta[k]), abs=1e-12)
    assert obs["reference_lookahead"].shape == (5, 3)
    assert 0.0 < ts.reward < 1.0


def test_start_pose_composes_the_offset_or_samples_it() -> None:
    ref = from_inputs(np.tile([0.1, 0.3], (10, 1)), 0.02, start=(1.0, -2.0, 2.5))
    offset = np.array([0.05, -0.08, 0.15])
    env = dm_tasks.load("scout_mini", ref, start_offset=offset)
    ts = env.reset()
    expected = se2.to_xytheta(ref.poses[0] @ se2.from_xytheta(offset))
    np.testing.assert_allclose(ts.observation["pose"], expected, atol=1e-9)
    env = dm_tasks.load("turtlebot3", ref, random=5)
    for _ in range(5):
        pose = env.reset().observation["pose"]
        sampled = se2.to_xytheta(se2.inverse(ref.poses[0]) @ se2.from_xytheta(pose))
        assert np.all(np.abs(sampled) <= np.array(dm_tasks.task.START_OFFSET_RANGE) + 1e-9)


def test_physics_accessors_agree_with_the_wheels() -> None:
    poses, twists, env = run_open_loop(TURTLEBOT3, (0.2, 0.0), 1.0)
    physics = env.physics
    np.testing.assert_allclose(physics.pose_matrix(), se2.from_xytheta(physics.planar_pose()))
    assert twists[-1] == pytest.approx([0.2, 0.0, 0.0], abs=5e-3)
    np.testing.assert_allclose(
        physics.wheel_speeds(), TURTLEBOT3.wheel_speeds([0.2, 0.0]), rtol=0.02
    )
    assert poses[-1][0] == pytest.approx(0.2 * 1.0, abs=0.02)  # 20 ms command lag


def test_load_names_and_errors() -> None:
    tb = dm_tasks.load("turtlebot3", "butterfly", reference_kwargs={"steps": 5})
    sc = dm_tasks.load(SCOUT_MINI, "butterfly", reference_kwargs={"steps": 5})
    assert tb.task.reference.params["scale"] == 0.2
    assert sc.task.reference.params["scale"] == 1.8
    c = dm_tasks.load("scout_mini", "circle").task.reference
    assert (c.params["mu"], c.params["omega"], c.steps) == (0.15, 0.2, 1000)
    assert dm_tasks.ALL_TASKS == (
        ("turtlebot3", "circle"),
        ("turtlebot3", "butterfly"),
        ("scout_mini", "circle"),
        ("scout_mini", "butterfly"),
        ("official_turtlebot", "circle"),
        ("official_turtlebot", "butterfly"),
        ("official_scout_mini", "circle"),
        ("official_scout_mini", "butterfly"),
    )
    with pytest.raises(UnknownNameError, match="Did you mean 'turtlebot3'"):
        dm_tasks.load("turtlebot", "circle")
    with pytest.raises(UnknownNameError, match="butterfly"):
        dm_tasks.load("turtlebot3", "figure8")
    with pytest.raises(ValidationError, match="reference_kwargs"):
        dm_tasks.load("turtlebot3", circle(steps=5), reference_kwargs={"steps": 3})
    with pytest.raises(ValidationError, match="reference.dt"):
        dm_tasks.load("turtlebot3", circle(steps=5, dt=0.015))
    with pytest.raises(ValidationError, match="n_lookahead"):
        dm_tasks.load("turtlebot3", "circle", n_lookahead=0)
    env = dm_tasks.load("turtlebot3", "circle", reference_kwargs={"steps": 5})
    env._task = dm_tasks.TrackTrajectory(env.task.reference, SCOUT_MINI)
    with pytest.raises(ValidationError, match="4 wheels but the physics has 2"):
        env.reset()


# ---------------------------------------------------------------------------- MujocoPlant


def test_mujoco_plant_interface_and_reset() -> None:
    plant = MujocoPlant("turtlebot3")
    assert isinstance(plant, Plant)
    assert plant.robot is TURTLEBOT3 and plant.dt == pytest.approx(0.02)
    for start in [(0.4, -0.3, 3.0), se2.from_xytheta([-1.0, 2.0, -2.0])]:
        pose = plant.reset(start)
        assert pose.shape == (3, 3)
        want = start if np.ndim(start) == 2 else se2.from_xytheta(start)
        np.testing.assert_allclose(pose, want, atol=1e-6)
        np.testing.assert_allclose(plant.pose, want, atol=1e-6)
        assert not plant.saturated and np.array_equal(plant.applied, np.zeros(2))
        assert plant.time == 0.0
    out = plant.step([1.0, 0.1])
    assert out.shape == (3, 3) and out is plant.pose
    assert plant.saturated and plant.applied == pytest.approx([0.22, 0.1])
    assert plant.time == pytest.approx(0.02)
    plant.step(np.array([0.1, 0.1]))
    assert not plant.saturated
    with pytest.raises(ValidationError, match="u"):
        plant.step([0.1])
    with pytest.raises(ValidationError, match="start"):
        plant.reset((np.nan, 0.0, 0.0))


def test_mujoco_plant_wraps_an_environment() -> None:
    env = dm_tasks.load("scout_mini", "butterfly", reference_kwargs={"steps": 5})
    plant = MujocoPlant(env)
    np.testing.assert_allclose(plant.pose, env.task.reference.poses[0], atol=1e-6)
    for _ in range(10):  # runs past the environment's 5-step episode
        plant.step([0.3, 0.0])
    assert plant.time == pytest.approx(0.2)
    assert plant.twist[0] == pytest.approx(0.3, rel=0.1)
    with pytest.raises(ValidationError, match="reference"):
        MujocoPlant(env, reference=circle(steps=5))
    with pytest.raises(ValidationError, match="env_or_robot"):
        MujocoPlant(object())


def test_mujoco_plant_follows_the_kinematic_plant_for_the_turtlebot() -> None:
    t = np.arange(150) * TURTLEBOT3.dt  # 3 s
    inputs = np.column_stack([0.15 + 0.05 * np.sin(t), 0.8 * np.sin(2.0 * t)])
    start = (0.2, -0.1, 0.5)
    mj_plant, kin = MujocoPlant(TURTLEBOT3, start=start), KinematicPlant(TURTLEBOT3, start=start)
    err_p, err_r = [], []
    for u in inputs:
        a, b = se2.to_xytheta(mj_plant.step(u)), se2.to_xytheta(kin.step(u))  # rows
        err_p.append(position_error(a, b))
        err_r.append(heading_error(a, b))
    assert max(err_p) < 0.03  # a few cm
    assert max(err_r) < 0.1  # the servos follow a speed step with about 0.1 s lag
    assert max(err_p) > 1e-4  # it is a different plant


# ---------------------------------------------------------------------------- rendering

GL_OK, GL_REASON = render.gl_available()


def test_render_error_message_names_backend_and_package() -> None:
    message = render._backend_message(RuntimeError("no display"))
    assert "MUJOCO_GL" in message and "libegl1" in message and "libosmesa6" in message


@pytest.mark.skipif(not GL_OK, reason=GL_REASON)
def test_top_view_png(tmp_path) -> None:
    env = dm_tasks.load(
        "turtlebot3", "circle", reference_kwargs={"steps": 250}, start_offset=(0.0, -0.15, 0.0)
    )
    ts = env.reset()
    path = [ts.observation["pose"]]
    while not ts.last():
        ts = env.step(ts.observation["reference_input"])
        path.append(ts.observation["pose"])
    image = render.top_view(env, np.array(path), width=400, height=300)
    assert image.shape == (300, 400, 3) and image.dtype == np.uint8
    blue = (image[..., 2] > 150) & (image[..., 0] < 100) & (image[..., 1] < 150)
    green = (image[..., 1] > 120) & (image[..., 0] < 100) & (image[..., 2] < 120)
    assert blue.sum() > 100 and green.sum() > 100  # path and reference drawn
    file = render.save_png(tmp_path / "run.png", image)
    assert file.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValidationError, match="width"):
        render.top_view(env, width=5000)
