from __future__ import annotations

import numpy as np
import pytest

from gmpc import MPC, KinematicPlant, Spec, closed_loop
from gmpc.batch import batch_closed_loop
from gmpc.errors import ValidationError
from gmpc.references import circle


@pytest.mark.parametrize("spec", [Spec(), Spec(solver="hpipm"),
                                  Spec(solver="piqp", transcription="multiple")],
                         ids=["daqp-condensed", "hpipm-multiple", "piqp-multiple"])
def test_batch_equals_one_by_one_closed_loops(spec):
    ref = circle(0.15, 0.2, 0.02, 200)
    rng = np.random.default_rng(6)
    starts = np.stack([rng.uniform(-0.2, 0, 4), rng.uniform(-0.2, 0, 4),
                       rng.uniform(-np.pi / 6, 0, 4)], 1)
    res = batch_closed_loop(spec, ref, starts)
    ctrl = MPC(spec, ref)
    for i, s in enumerate(starts):
        rec = closed_loop(ctrl, KinematicPlant("turtlebot3"), ref, start=s)
        np.testing.assert_allclose(res.u[i], rec.u, atol=1e-6)
        np.testing.assert_allclose(res.pose[i], rec.pose, atol=1e-6)
        np.testing.assert_allclose(res.e_p[i], rec.e_p, atol=1e-6)
    summ = res.summary()
    assert summ["e_p_rmse"].shape == (4,) and np.all(summ["failures"] == 0)
    assert summ["runs_per_s"] > 0


def test_batch_rejects_nonconvex_and_unfused_solvers():
    ref = circle(steps=10)
    with pytest.raises(ValidationError, match="convex"):
        batch_closed_loop(Spec(formulation="nmpc_lie"), ref, [(0, 0, 0)])
    with pytest.raises(ValidationError, match="fused QP step"):
        batch_closed_loop(Spec(solver="ipopt"), ref, [(0, 0, 0)])


def test_workers_share_the_batch_with_the_same_arrays():
    """Forked workers return each run's arrays exactly as one process computes them."""
    ref = circle(0.15, 0.2, 0.02, 120)
    rng = np.random.default_rng(7)
    starts = np.stack([rng.uniform(-0.2, 0, 5), rng.uniform(-0.2, 0, 5),
                       rng.uniform(-np.pi / 6, 0, 5)], 1)
    one = batch_closed_loop(Spec(), ref, starts, workers=1)
    for n in (2, 3):
        many = batch_closed_loop(Spec(), ref, starts, workers=n)
        for name in ("pose", "u", "e_p", "e_R", "failed"):
            np.testing.assert_array_equal(getattr(many, name), getattr(one, name), name)
        assert many.wall_s > 0


def test_a_failing_worker_is_raised_not_dropped(monkeypatch):
    import gmpc.batch as gb

    real = gb._batch_fused

    def flaky(P, fs, form, r, reference, poses, T, threads):
        if poses[0, 0, 2] > 0.5:  # the second share's first start: x = 1 m
            raise FloatingPointError("boom")
        return real(P, fs, form, r, reference, poses, T, threads)

    monkeypatch.setattr(gb, "_batch_fused", flaky)
    with pytest.raises(RuntimeError, match="batch worker failed: FloatingPointError: boom"):
        batch_closed_loop(Spec(), circle(steps=20), [(0, 0, 0), (1.0, 0, 0)], workers=2)


@pytest.mark.parametrize(("kwargs", "field"), [({"workers": 0}, "workers"),
                                               ({"threads": 0}, "threads")])
def test_workers_and_threads_are_checked(kwargs, field):
    with pytest.raises(ValidationError, match=f"^{field}:"):
        batch_closed_loop(Spec(), circle(steps=10), [(0, 0, 0)], **kwargs)


def test_a_pool_worker_runs_the_batch_in_its_own_process():
    """Daemonic processes may not fork children: the batch then runs in-process."""
    import multiprocessing as mp

    with mp.get_context("fork").Pool(1) as pool:  # its workers are daemonic
        res = pool.apply_async(_batch_in_worker).get(timeout=120)
    one = batch_closed_loop(Spec(), circle(steps=30), [(0, 0, 0), (0.05, 0, 0)], workers=1)
    np.testing.assert_array_equal(res, one.u)


def _batch_in_worker():
    return batch_closed_loop(Spec(), circle(steps=30), [(0, 0, 0), (0.05, 0, 0)],
                             workers=2).u


def test_the_batch_plant_update_is_se2_exp_to_the_last_bit():
    # the batch's unicycle update writes se2.exp out for a twist without lateral velocity;
    # the same operations, so the same numbers as poses @ se2.exp(zeta), bit for bit (both
    # Taylor branches: turn rates below and above the series' threshold)
    from gmpc.batch import _unicycle_step
    from gmpc.lie import se2

    rng = np.random.default_rng(0)
    poses = se2.from_xytheta(rng.normal(size=(400, 3)))
    u = np.column_stack([rng.normal(size=400),
                         np.r_[rng.normal(size=200), 1e-3 * rng.normal(size=200)]])
    u[:3] = [[0.0, 0.0], [-0.1, 0.0], [0.2, -1e-9]]
    dt = 0.02
    zeta = np.stack([u[:, 0], np.zeros(len(u)), u[:, 1]], -1) * dt
    np.testing.assert_array_equal(_unicycle_step(poses, u, dt), poses @ se2.exp(zeta))
