"""Hard cases, randomized stress, bad input at the edges (issue 8)."""

from __future__ import annotations

import numpy as np
import pytest

from gmpc import MPC, KinematicPlant, Spec, closed_loop, make_controller
from gmpc.errors import ValidationError
from gmpc.references import butterfly, circle, from_inputs, pose_regulation
from gmpc.status import Status


def gmpc_run(ref, start, **kw):
    return closed_loop(MPC(Spec(), ref, **kw), KinematicPlant("turtlebot3"), ref, start=start)


def test_heading_error_of_pi_minus_a_hundredth_converges():
    rec = gmpc_run(circle(0.15, 0.2, 0.02, 1000), (0.0, 0.0, np.pi - 0.01))
    assert rec.e_R[0] == pytest.approx(np.pi - 0.01)
    s = rec.summary()
    assert s["e_p_ss"] < 1e-4 and s["e_R_ss"] < 1e-3 and s["failures"] == 0


def test_start_five_metres_off_saturates_then_converges():
    rec = gmpc_run(circle(0.15, 0.2, 0.02, 5000), (5.0, 0.0, 0.0))
    assert rec.e_p[0] == pytest.approx(5.0)
    t_conv = rec.t[np.argmax(rec.e_p < 0.01)]
    assert 20.0 < t_conv < 80.0  # it must drive at the limit: at least |Δ| / (0.22+0.15) s
    assert rec.saturated[:500].mean() > 0.9
    assert rec.summary()["e_p_ss"] < 1e-6


def test_cusps_forward_and_backward_are_tracked():
    t = np.arange(1500) * 0.02
    ref = from_inputs(np.stack([0.1 * np.cos(2 * np.pi * t / 10), np.full_like(t, 0.3)], 1),
                      0.02)
    assert np.any(ref.u_d[:, 0] < 0) and np.any(ref.u_d[:, 0] > 0)
    s = gmpc_run(ref, (-0.03, 0.02, 0.1)).summary()
    assert s["e_p_ss"] < 1e-4 and s["e_R_ss"] < 1e-4


def test_stop_pose_regulation_keeps_the_lateral_error():
    # Brockett: no smooth time-invariant law stabilises a unicycle at a pose. With ζ_d = 0
    # the linearization has A = 0, B = C: the lateral error is uncontrollable, so GMPC
    # removes the longitudinal and heading errors and keeps the lateral offset.
    ref = pose_regulation((0.0, 0.0, 0.0), 0.02, 1000)
    rec = gmpc_run(ref, (0.1, 0.1, 0.3))
    final = rec.pose[-1]
    assert abs(final[2]) < 1e-3  # heading regulated
    assert 0.05 < abs(final[1]) < 0.15  # lateral offset remains
    assert np.all(np.isfinite(rec.pose)) and rec.summary()["failures"] == 0


def test_very_high_curvature_circle():
    ref = circle(0.05, 2.5, 0.02, 1000)  # 2 cm radius, ω near the 2.84 rad/s limit
    s = gmpc_run(ref, (-0.01, -0.01, 0.0)).summary()
    assert s["e_p_ss"] < 1e-4 and s["e_p_max"] < 0.03


def test_reference_outside_the_bounds_is_an_error():
    ref = circle(0.5, 0.2, 0.02, 10)  # μ = 0.5 > 0.22 m/s
    with pytest.raises(ValidationError, match=r"^reference.u_d: step 0.*outside the bounds"):
        MPC(Spec(), ref)
    MPC(Spec(), ref, allow_reference_outside_bounds=True)  # explicit opt-in works


def test_time_budget_turns_late_solves_into_fallbacks():
    ref = circle(0.15, 0.2, 0.02, 50)
    rec = gmpc_run(ref, (-0.06, -0.06, 0.0), time_budget_s=1e-9)
    assert set(rec.status) == {Status.TIME_LIMIT.value}
    assert rec.summary()["failures"] == 50
    np.testing.assert_allclose(rec.u, ref.u_d)  # no plan ever arrived: reference input


STRESS_SOLVERS = [
    ("gmpc", "casadi", "daqp"), ("gmpc", "casadi", "qpoases"), ("gmpc", "casadi", "osqp"),
    ("gmpc", "casadi", "hpipm"), ("gmpc", "cvxpy", "clarabel"), ("nmpc_lie", "casadi", "sqpmethod"),
    ("nmpc_euler", "casadi", "fatrop"), ("fbc", None, None), ("dfl", None, None),
]


def _random_reference(rng, steps):
    kind = rng.choice(["circle", "butterfly", "cusp", "stop"])
    if kind == "circle":
        return circle(rng.uniform(-0.2, 0.2), rng.uniform(-2.5, 2.5), 0.02, steps,
                      start=rng.uniform(-1, 1, 3))
    if kind == "butterfly":
        return butterfly(rng.uniform(0.05, 0.3), 0.02, steps)
    if kind == "cusp":
        t = np.arange(steps) * 0.02
        u = np.stack([0.15 * np.cos(t * rng.uniform(0.5, 3)), np.full_like(t, rng.uniform(-1, 1))],
                     1)
        return from_inputs(u, 0.02, start=rng.uniform(-1, 1, 3))
    return pose_regulation(rng.uniform(-1, 1, 3), 0.02, steps)


def _stress(count: int) -> None:
    rng = np.random.default_rng(20261212)
    valid = {s.value for s in Status}
    cache: dict = {}
    n = 0
    for i in range(count):
        ref = _random_reference(rng, int(rng.integers(20, 40)))
        name, backend, solver = STRESS_SOLVERS[i % len(STRESS_SOLVERS)]
        if backend is None:
            ctrl = make_controller(name, ref)
        else:
            horizon = int(rng.integers(1, 16))
            spec = Spec(formulation=name, backend=backend, solver=solver, horizon=horizon,
                        Q=tuple(10 ** rng.uniform(-1, 4, 3)), R=tuple(10 ** rng.uniform(-2, 1, 2)))
            ctrl = MPC(spec, ref, allow_reference_outside_bounds=True)
            cache[i] = ctrl.spec
        offset = rng.normal(0, [0.2, 0.2, 1.0])
        start = ref.xytheta[0] + offset
        rec = closed_loop(ctrl, KinematicPlant("turtlebot3", twist_noise_std=0.01, seed=i), ref,
                          start=start)
        frame = rec.to_frame()
        # NaN by design where unknown: the solver time, the KKT residual (not computed by cvxpy)
        numeric = frame.select_dtypes("number").drop(columns=["solver_time_s", "kkt_residual"])
        assert np.all(np.isfinite(numeric.to_numpy())), (i, name, solver)
        assert set(rec.status) <= valid
        assert np.all(np.abs(rec.u) <= np.array([0.22, 2.84]) + 1e-12)
        n += 1
    assert n == count


def test_randomized_stress_45_closed_loops():
    # the quick form: every solver of STRESS_SOLVERS five times
    _stress(5 * len(STRESS_SOLVERS))


@pytest.mark.slow
def test_randomized_stress_200_closed_loops():
    _stress(200)


@pytest.mark.slow
def test_hundred_thousand_steps_with_flat_memory():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).parents[1] / "benchmarks" / "long_run.py"
    specm = importlib.util.spec_from_file_location("long_run", path)
    mod = importlib.util.module_from_spec(specm)
    specm.loader.exec_module(mod)
    out = mod.main(100_000)
    assert out["failures"] == 0 and out["e_p_ss"] < 1e-6
    # Python allocations: the record's arrays (~16 MB) plus a bounded working set
    assert out["python_peak_mb"] < out["record_mb"] * 2.5 + 20
    assert out["rss_growth_mb"] < 150


def test_sqp_stalling_at_a_feasible_stationary_point_is_not_a_failure_quick():
    # the first 150 steps of the test below: the stalls start at once
    ref = circle(0.15, 0.2, 0.02, 1300)
    sqp = closed_loop(MPC(Spec(formulation="nmpc_lie", solver="sqpmethod"), ref),
                      KinematicPlant("turtlebot3"), ref, start=(1.0, -0.5, 2.5), steps=150)
    assert sqp.summary()["failures"] == 0
    assert "optimal_inaccurate" in set(sqp.status)


@pytest.mark.slow
def test_sqp_stalling_at_a_feasible_stationary_point_is_not_a_failure():
    # From this start CasADi's sqpmethod stops with "Search_Direction_Becomes_Too_Small"
    # (step below min_step_size before tol 1e-10) at every step; the iterate is feasible
    # and stationary, so it is a usable (inaccurate) optimum, not a fallback at every step.
    ref = circle(0.15, 0.2, 0.02, 1300)
    start = (1.0, -0.5, 2.5)
    sqp = closed_loop(MPC(Spec(formulation="nmpc_lie", solver="sqpmethod"), ref),
                      KinematicPlant("turtlebot3"), ref, start=start, steps=1200)
    ipopt = closed_loop(MPC(Spec(formulation="nmpc_lie", solver="ipopt"), ref),
                        KinematicPlant("turtlebot3"), ref, start=start, steps=1200)
    assert sqp.summary()["failures"] == 0
    assert "optimal_inaccurate" in set(sqp.status)
    a, b = sqp.summary(), ipopt.summary()
    assert a["e_p_ss"] < 1e-3 and a["e_R_ss"] < 1e-2  # it converges, as IPOPT does
    assert a["e_p_rmse"] == pytest.approx(b["e_p_rmse"], rel=0.05)


def test_sqp_with_a_qp_solver_that_needs_convexity_is_refused_on_an_nlp():
    from gmpc.errors import NotConvexError

    ref = circle(0.15, 0.2, 0.02, 50)
    with pytest.raises(NotConvexError, match="qpsol"):
        MPC(Spec(formulation="nmpc_euler", solver="sqp_rti", solver_options={"qpsol": "daqp"}),
            ref)
    with pytest.raises(NotConvexError, match="qpsol"):  # the Lie NMPC's default switched off
        MPC(Spec(formulation="nmpc_lie", solver="sqp_rti",
                 solver_options={"qpsol": "daqp", "convexify_strategy": "none"}), ref)
    # allowed with a convexification (the Lie NMPC's SQP-RTI default: eigen-clip), and on
    # a convex formulation
    MPC(Spec(formulation="nmpc_lie", solver="sqp_rti", solver_options={"qpsol": "daqp"}), ref)
    MPC(Spec(formulation="nmpc_lie", solver="sqp_rti",
             solver_options={"qpsol": "daqp", "convexify_strategy": "regularize"}), ref)
    MPC(Spec(solver="sqp_rti", solver_options={"qpsol": "daqp"}), ref)
