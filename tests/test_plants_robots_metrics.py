from __future__ import annotations

import numpy as np
import pytest

from gmpc import metrics
from gmpc.errors import UnknownNameError, ValidationError
from gmpc.lie import se2
from gmpc.plants import KinematicPlant
from gmpc.references import circle
from gmpc.robots import SCOUT_MINI, TURTLEBOT3, get_robot, unicycle


def test_constant_input_reproduces_analytic_circle():
    plant = KinematicPlant("turtlebot3", start=(0.0, 0.0, 0.0))
    mu, omega, dt = 0.15, 0.2, plant.dt
    poses = np.array([plant.step([mu, omega]) for _ in range(500)])
    t = dt * np.arange(1, 501)
    R = mu / omega
    expect = np.stack([R * np.sin(omega * t), R * (1 - np.cos(omega * t))], 1)
    np.testing.assert_allclose(poses[:, :2, 2], expect, atol=1e-12)
    np.testing.assert_allclose(poses, circle(mu, omega, dt, 500).poses[1:], atol=1e-12)
    assert not plant.saturated


def test_saturation_clips_and_records():
    plant = KinematicPlant(TURTLEBOT3)
    plant.step([1.0, -5.0])
    assert plant.saturated
    np.testing.assert_array_equal(plant.applied, [0.22, -2.84])
    np.testing.assert_allclose(plant.pose, se2.exp(np.array([0.22, 0, -2.84]) * 0.02))
    plant.step([0.1, 0.1])
    assert not plant.saturated


def test_delay_and_noise_are_seeded():
    p = KinematicPlant(TURTLEBOT3, delay=2)
    p.step([0.1, 0.0])
    np.testing.assert_array_equal(p.applied, [0, 0])
    p.step([0.2, 0.0])
    p.step([0.0, 0.0])
    np.testing.assert_array_equal(p.applied, [0.1, 0.0])
    runs = []
    for _ in range(2):
        q = KinematicPlant(TURTLEBOT3, twist_noise_std=(0.01, 0.01, 0.02), seed=3)
        runs.append(np.array([q.step([0.1, 0.1]) for _ in range(20)]))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert np.abs(runs[0][-1] - circle(0.1, 0.1, 0.02, 20).poses[-1]).max() > 1e-4


def test_robot_limits_and_mixing():
    assert TURTLEBOT3.u_max.tolist() == [0.22, 2.84] and TURTLEBOT3.rate_hz == 50
    assert SCOUT_MINI.u_min.tolist() == [-3.0, -2.523]
    u = np.array([[0.1, 0.5], [-0.2, 2.0]])
    for robot in (TURTLEBOT3, SCOUT_MINI):
        w = robot.wheel_speeds(u)
        assert w.shape == (2, robot.n_wheels)
        np.testing.assert_allclose(robot.twist_from_wheels(w), u, atol=1e-14)
    w = TURTLEBOT3.wheel_speeds([0.1, 0.5])
    np.testing.assert_allclose(w, [(0.1 - 0.04) / 0.033, (0.1 + 0.04) / 0.033])
    assert TURTLEBOT3.max_wheel_speed == pytest.approx((0.22 + 2.84 * 0.08) / 0.033)
    assert get_robot("scout_mini") is SCOUT_MINI
    with pytest.raises(UnknownNameError, match="turtlebot3"):
        get_robot("turtlebot")
    uni = unicycle(1.0, 2.0)
    assert uni.u_min.tolist() == [-1.0, -2.0]
    with pytest.raises(ValidationError, match="wheels"):
        uni.wheel_speeds([0.0, 0.0])
    with pytest.raises(ValidationError, match="mu_min"):
        unicycle(1.0, 1.0, mu_min=2.0)


def test_plant_bad_input():
    with pytest.raises(ValidationError, match="^start:"):
        KinematicPlant(TURTLEBOT3, start=(np.nan, 0, 0))
    with pytest.raises(ValidationError, match="^u:"):
        KinematicPlant(TURTLEBOT3).step([0.1])
    with pytest.raises(ValidationError, match="^u:"):
        KinematicPlant(TURTLEBOT3).step([np.inf, 0.0])
    with pytest.raises(ValidationError, match="^dt:"):
        KinematicPlant(TURTLEBOT3, dt=0)
    with pytest.raises(ValidationError, match="^delay:"):
        KinematicPlant(TURTLEBOT3, delay=-1)


def test_metrics_hand_computed():
    p = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, np.pi - 0.1]])
    q = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -np.pi + 0.1]])
    np.testing.assert_allclose(metrics.position_error(p, q), [0.0, 5.0])
    np.testing.assert_allclose(metrics.heading_error(p, q), [0.0, 0.2], atol=1e-12)
    np.testing.assert_allclose(
        metrics.heading_error(se2.to_xytheta(se2.from_xytheta(p)),
                              se2.to_xytheta(se2.from_xytheta(q))), [0.0, 0.2], atol=1e-12)
    e = np.array([[1.0, 2.0, 3.0, 4.0], [0.0, 0.0, 0.0, 2.0]])  # 2 runs x 4 steps
    np.testing.assert_allclose(metrics.rmse(e), [np.sqrt(7.5), 1.0])
    np.testing.assert_allclose(metrics.steady_state(e, dt=0.5, last=1.0), [3.5, 1.0])
    np.testing.assert_allclose(metrics.max_error(e), [4.0, 2.0])
    with pytest.raises(ValidationError, match="pose"):
        metrics.position_error(np.zeros(2), np.zeros(2))


def test_an_input_exactly_on_its_limit_counts_as_saturated():
    from gmpc.robots import TURTLEBOT3

    tb = TURTLEBOT3
    hi = np.array(tb.u_max)
    _, sat = tb.clip(np.stack([hi, hi * (1 - 1e-12), hi * 0.999, -hi, hi * 1.5]))
    assert sat.tolist() == [True, True, False, True, True]
    clipped, _ = tb.clip(hi * 1.5)
    np.testing.assert_allclose(clipped, hi)


@pytest.mark.extra("mujoco")  # dm_tasks.identify
def test_mean_delay_recovers_the_lag_of_the_discrete_first_order_model():
    from dm_tasks.identify import mean_delay

    plant = KinematicPlant("turtlebot3", input_lag=0.05)
    plant.reset((0.0, 0.0, 0.0))
    mus = []
    for _ in range(200):
        plant.step(np.array([0.1, 0.0]))
        mus.append(plant.applied[0])
    D = mean_delay(np.array(mus), 0.02)
    a = 1.0 - 0.02 / D
    assert -0.02 / np.log(a) == pytest.approx(0.05, rel=1e-6)
