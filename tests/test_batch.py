from __future__ import annotations

import numpy as np
import pytest

from gmpc import MPC, KinematicPlant, Spec, closed_loop
from gmpc.batch import batch_closed_loop
from gmpc.errors import ValidationError
from gmpc.references import circle


def test_batch_equals_one_by_one_closed_loops():
    ref = circle(0.15, 0.2, 0.02, 200)
    rng = np.random.default_rng(6)
    starts = np.stack([rng.uniform(-0.2, 0, 4), rng.uniform(-0.2, 0, 4),
                       rng.uniform(-np.pi / 6, 0, 4)], 1)
    res = batch_closed_loop(Spec(), ref, starts)
    ctrl = MPC(Spec(), ref)
    for i, s in enumerate(starts):
        rec = closed_loop(ctrl, KinematicPlant("turtlebot3"), ref, start=s)
        np.testing.assert_allclose(res.u[i], rec.u, atol=1e-6)
        np.testing.assert_allclose(res.pose[i], rec.pose, atol=1e-6)
        np.testing.assert_allclose(res.e_p[i], rec.e_p, atol=1e-6)
    summ = res.summary()
    assert summ["e_p_rmse"].shape == (4,) and np.all(summ["failures"] == 0)
    assert summ["runs_per_s"] > 0


def test_batch_rejects_nonconvex_and_multiple_shooting():
    ref = circle(steps=10)
    with pytest.raises(ValidationError, match="convex"):
        batch_closed_loop(Spec(formulation="nmpc_lie"), ref, [(0, 0, 0)])
    with pytest.raises(ValidationError, match="condensed"):
        batch_closed_loop(Spec(solver="hpipm"), ref, [(0, 0, 0)])
