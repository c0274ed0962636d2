"""Chaos checks (issue #24): perturbed starts for tests and experiments."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.experiment import load_experiment
from gmpc.errors import ValidationError
from gmpc.ocp import align_angles
from gmpc.testing import CHAOS_OFFSETS, over_perturbed_starts, perturbed_starts


def test_perturbed_starts_move_x_and_y_by_each_offset():
    starts = perturbed_starts((0.5, -0.25, 0.3))
    assert len(starts) == len(CHAOS_OFFSETS) == 5
    for (x, y, th), d in zip(starts, CHAOS_OFFSETS, strict=True):
        assert x - 0.5 == pytest.approx(d, abs=1e-16)
        assert y + 0.25 == pytest.approx(d, abs=1e-16)
        assert th == 0.3
    assert set(CHAOS_OFFSETS) == {0.0, 1e-12, -1e-12, 1e-9, -1e-9}
    assert over_perturbed_starts(lambda s: s[0], (1.0, 0.0, 0.0), (0.0, 1e-9)) == [
        1.0, 1.0 + 1e-9]


def test_an_experiments_start_offset_moves_every_task_start():
    exp = load_experiment("obstacles")
    base = [t.start for t in exp.tasks()]
    moved = [t.start for t in exp.with_overrides({"start": {"offset": 1e-9}}).tasks()]
    assert len(base) == len(moved) > 0
    for a, b in zip(base, moved, strict=True):
        assert b[0] - a[0] == pytest.approx(1e-9, abs=1e-15)
        assert b[1] - a[1] == pytest.approx(1e-9, abs=1e-15)
        assert b[2] == a[2]
    fig6 = load_experiment("fig6")  # sampled starts: the same draws, moved
    a = fig6.tasks()[3].start
    b = fig6.with_overrides({"start": {"offset": -1e-9}}).tasks()[3].start
    assert b[0] - a[0] == pytest.approx(-1e-9, abs=1e-15)


@pytest.mark.parametrize("bad", [2.0, float("nan"), "x"])
def test_an_offset_outside_a_metre_or_not_a_number_is_refused(bad):
    with pytest.raises(ValidationError, match="start.offset"):
        load_experiment("obstacles").with_overrides({"start": {"offset": bad}})


def test_align_angles_moves_the_guess_onto_the_measured_branch():
    x = np.array([[0.0, 0.0, 3.1], [0.1, 0.0, 3.15], [0.2, 0.0, 3.2]])
    align_angles(x, np.array([0.0, 0.0, 3.12 - 2 * np.pi]), (2,))
    np.testing.assert_allclose(x[:, 2], np.array([3.1, 3.15, 3.2]) - 2 * np.pi)
    np.testing.assert_allclose(x[:, :2], [[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]])
    y = x.copy()
    align_angles(y, np.array([0.0, 0.0, x[0, 2] + 0.5]), (2,))  # same branch: unchanged
    np.testing.assert_array_equal(y, x)


def test_the_euler_nmpc_declares_its_heading_an_angle_and_the_lag_model_keeps_it():
    import problems
    from gmpc import Spec

    spec = Spec(formulation="nmpc_euler").resolved()
    assert problems.get("nmpc_euler").model(spec).angle_states == (2,)
    assert problems.get("nmpc_lie").model(spec.__class__(formulation="nmpc_lie").resolved()
                                          ).angle_states == ()
    lagged = problems.get("nmpc_euler").ocp(Spec(formulation="nmpc_euler",
                                                 input_lag=0.05).resolved()).model
    assert lagged.angle_states == (2,)
