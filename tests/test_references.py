from __future__ import annotations

import numpy as np
import pytest

from gmpc.errors import ValidationError
from gmpc.lie import se2
from gmpc.references import as_pose, butterfly, circle, from_inputs, pose_regulation


def test_circle_radius_and_closure():
    mu, omega, dt = 0.15, 0.2, 0.02
    period = 2 * np.pi / omega  # 31.4159... s; choose dt so the period is a whole number of steps
    dt = period / 1571
    ref = circle(mu, omega, dt, steps=1571)
    center = np.array([0.0, mu / omega])  # start at the origin heading +x, turning left
    r = np.linalg.norm(ref.xytheta[:, :2] - center, axis=1)
    np.testing.assert_allclose(r, mu / omega, atol=1e-9)
    np.testing.assert_allclose(ref.poses[-1], ref.poses[0], atol=1e-9)
    assert ref.steps == 1571 and ref.t[-1] == pytest.approx(period)
    np.testing.assert_allclose(ref.twists, np.tile([mu, 0, omega], (1571, 1)))


def test_butterfly_extents_match_scale():
    for s in (0.2, 1.8):
        ref = butterfly(scale=s, dt=0.02, steps=2500)
        xy = ref.xytheta[:, :2]
        np.testing.assert_allclose(xy.max(0), [s, s], rtol=0.02)
        np.testing.assert_allclose(xy.min(0), [-s, -s], rtol=0.02)
        # follows the analytic curve x = s sin(4πt/T), y = s sin(2πt/T)
        t = ref.t
        curve = np.stack([s * np.sin(4 * np.pi * t / 50), s * np.sin(2 * np.pi * t / 50)], 1)
        assert np.max(np.linalg.norm(xy - curve, axis=1)) < 0.01 * s
        assert np.all(ref.u_d[:, 0] > 0)


def test_from_inputs_reproduces_reference():
    ref = butterfly(scale=0.2, steps=500)
    again = from_inputs(ref.u_d, ref.dt, start=ref.poses[0])
    np.testing.assert_allclose(again.poses, ref.poses, atol=1e-12)
    np.testing.assert_allclose(again.u_d, ref.u_d)


def test_window_pads_with_last_pose_and_input():
    ref = circle(steps=10)
    poses, u = ref.window(8, 5)
    assert poses.shape == (6, 3, 3) and u.shape == (5, 2)
    np.testing.assert_array_equal(poses[2:], np.broadcast_to(ref.poses[-1], (4, 3, 3)))
    np.testing.assert_array_equal(u[1:], np.broadcast_to(ref.u_d[-1], (4, 2)))
    np.testing.assert_array_equal(poses[:3], ref.poses[8:11])


def test_pose_regulation_is_still():
    ref = pose_regulation((1.0, 2.0, 0.3), steps=5)
    np.testing.assert_allclose(ref.xytheta, np.tile([1.0, 2.0, 0.3], (6, 1)))
    assert np.all(ref.u_d == 0)


def test_start_pose_rigidly_moves_the_reference():
    a = circle(steps=100)
    b = circle(steps=100, start=(1.0, -1.0, 0.7))
    G = se2.from_xytheta(np.array([1.0, -1.0, 0.7]))
    np.testing.assert_allclose(b.poses, G @ a.poses, atol=1e-12)


@pytest.mark.parametrize(
    "call, field",
    [
        (lambda: circle(dt=0.0), "dt"),
        (lambda: circle(dt=-1.0), "dt"),
        (lambda: circle(steps=0), "steps"),
        (lambda: circle(mu=np.nan), "mu"),
        (lambda: butterfly(scale=-1), "scale"),
        (lambda: from_inputs(np.zeros((3, 3)), 0.02), "u_d"),
        (lambda: from_inputs(np.array([[np.nan, 0.0]]), 0.02), "u_d"),
        (lambda: circle(start=(0.0, np.nan, 0.0)), "start"),
        (lambda: circle(start=(0.0, 0.0)), "start"),
        (lambda: as_pose(np.ones((3, 3))), "pose"),
    ],
)
def test_bad_input_raises_one_clear_error(call, field):
    with pytest.raises(ValidationError) as info:
        call()
    assert info.value.field == field
    assert str(info.value).startswith(field + ":")
