"""The CVXPY fast path equals CVXPY's generic path and CasADi/DAQP (inputs to 1e-6)."""

from __future__ import annotations

import numpy as np
import pytest

import problems
from gmpc import MPC, KinematicPlant, Spec, closed_loop
from gmpc.backends.base import SolveResult
from gmpc.compile import compile_problem
from gmpc.lie import se2
from gmpc.references import butterfly, circle
from gmpc.status import Status

FIG5 = circle(0.15, 0.15, 0.02, 1650)  # the paper's Fig. 5 case
FIG5_START = (-0.06, -0.06, 0.0)
CASES = {  # reference, step, pose offset (x, y, θ) from the reference pose
    "circle-k0": (circle(0.15, 0.2, 0.02, 200), 0, (-0.06, -0.06, 0.1)),
    "fig5-k40": (FIG5, 40, (0.01, -0.02, 0.05)),
    "butterfly-k300": (butterfly(0.2, 0.02, 1000), 300, (0.02, -0.03, -0.2)),
    "butterfly-k610-bounds": (butterfly(0.2, 0.02, 1000), 610, (0.3, -0.25, 1.2)),
    "on-reference": (FIG5, 500, (0.0, 0.0, 0.0)),
}
SOLVERS = ["clarabel", "osqp", "scs"]
# Inputs/states agree to 1e-6 for every solver, SCS (first order, eps 1e-9) included.
TOL = 1e-6


def data(case: str):
    ref, k, offset = CASES[case]
    form = problems.get("gmpc")
    params = form.reference_params(ref)[k:k + 11]
    x_init = form.initial_state(ref.poses[k] @ se2.from_xytheta(np.array(offset)), ref.poses[k])
    return x_init, params


def guess_for(x_init: np.ndarray) -> SolveResult:
    """Any non-None guess: it switches warm starting on (its values are not used)."""
    return SolveResult(Status.NOT_SOLVED, np.zeros((10, 2)), np.tile(x_init, (11, 1)), 0.0, 0.0)


@pytest.fixture(scope="module")
def problems_by_solver():
    out = {}
    for s in SOLVERS:
        fast = compile_problem(Spec(backend="cvxpy", solver=s))
        generic = compile_problem(Spec(backend="cvxpy", solver=s, solver_options={"fast": False}))
        assert fast.fast and fast.fast_reason == "", fast.fast_reason
        assert not generic.fast and "fast=False" in generic.fast_reason
        out[s] = (fast, generic)
    return out


@pytest.fixture(scope="module")
def daqp_solutions():
    P = compile_problem(Spec(backend="casadi", solver="daqp"))
    return {case: P.solve(*data(case)) for case in CASES}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("solver", SOLVERS)
def test_fast_equals_generic_and_daqp(solver, case, problems_by_solver, daqp_solutions):
    fast_p, generic_p = problems_by_solver[solver]
    x_init, params = data(case)
    fast = fast_p.solve(x_init, params)
    generic = generic_p.solve(x_init, params)
    ref = daqp_solutions[case]
    assert fast.status == generic.status == Status.OPTIMAL
    assert ref.status.ok
    np.testing.assert_allclose(fast.u, generic.u, atol=TOL)
    np.testing.assert_allclose(fast.x, generic.x, atol=TOL)
    assert fast.cost == pytest.approx(generic.cost, rel=1e-6, abs=1e-9)
    np.testing.assert_allclose(fast.u, ref.u, atol=TOL)
    np.testing.assert_allclose(fast.x, ref.x, atol=TOL)
    assert fast.iterations == generic.iterations > 0  # same cold-start data, same run
    assert np.isfinite(fast.solver_time_s) and fast.solver_time_s > 0
    assert fast.wall_time_s > 0
    assert fast.u.shape == (10, 2) and fast.x.shape == (11, 3)


def test_bounds_are_active_in_the_pinned_bounds_case(daqp_solutions):
    u = daqp_solutions["butterfly-k610-bounds"].u
    r = Spec().resolved()
    lo, hi = np.array(r.u_min), np.array(r.u_max)
    assert np.any(np.isclose(u, lo, atol=1e-8) | np.isclose(u, hi, atol=1e-8))


@pytest.mark.parametrize("solver", SOLVERS)
def test_warm_started_sequence_equals_generic(solver, problems_by_solver):
    """Successive warm-started solves along the Fig. 5 circle (the MPC call pattern)."""
    fast_p, generic_p = problems_by_solver[solver]
    fast_p.reset()
    generic_p.reset()
    form = problems.get("gmpc")
    params_all = form.reference_params(FIG5)
    for k in range(40, 60):
        offset = np.array([0.02, -0.03, 0.2]) * (1.0 - (k - 40) / 40)
        X = FIG5.poses[k] @ se2.from_xytheta(offset)
        x_init = form.initial_state(X, FIG5.poses[k])
        params = params_all[k:k + 11]
        a = fast_p.solve(x_init, params, guess_for(x_init))
        b = generic_p.solve(x_init, params, guess_for(x_init))
        assert a.status == b.status, k
        assert a.status.ok, k
        np.testing.assert_allclose(a.u, b.u, atol=TOL, err_msg=str(k))
        np.testing.assert_allclose(a.x, b.x, atol=TOL, err_msg=str(k))


def run(spec: Spec, steps: int = 100):
    return closed_loop(MPC(spec, FIG5), KinematicPlant("turtlebot3"), FIG5, steps=steps,
                       start=FIG5_START)


@pytest.fixture(scope="module")
def daqp_loop():
    return run(Spec(backend="casadi", solver="daqp"))


@pytest.mark.parametrize("solver", SOLVERS)
def test_fast_closed_loop_equals_generic_and_daqp(solver, daqp_loop):
    fast = run(Spec(backend="cvxpy", solver=solver))
    generic = run(Spec(backend="cvxpy", solver=solver, solver_options={"fast": False}))
    assert fast.summary()["failures"] == 0 and generic.summary()["failures"] == 0
    np.testing.assert_allclose(fast.u, generic.u, atol=TOL)
    np.testing.assert_allclose(fast.pose, generic.pose, atol=TOL)
    np.testing.assert_allclose(fast.u, daqp_loop.u, atol=TOL)
    np.testing.assert_allclose(fast.pose, daqp_loop.pose, atol=TOL)


@pytest.mark.parametrize("solver", SOLVERS)
def test_reset_makes_the_next_solve_equal_a_fresh_problems(solver):
    spec = Spec(backend="cvxpy", solver=solver)
    used = compile_problem(spec)
    for case in ("circle-k0", "butterfly-k300", "butterfly-k610-bounds"):  # build up state
        x_init, params = data(case)
        used.solve(x_init, params, guess_for(x_init))
    used.reset()
    x_init, params = data("fig5-k40")
    after = used.solve(x_init, params, guess_for(x_init))  # a guess, but nothing to warm from
    fresh = compile_problem(spec).solve(x_init, params, guess_for(x_init))
    np.testing.assert_allclose(after.u, fresh.u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(after.x, fresh.x, rtol=0, atol=1e-12)
    assert after.iterations == fresh.iterations
    assert after.cost == pytest.approx(fresh.cost, rel=1e-12)


def test_mpc_reset_replays_the_same_closed_loop():
    ctrl = MPC(Spec(backend="cvxpy", solver="osqp"), FIG5)  # OSQP keeps warm starts
    plant = KinematicPlant("turtlebot3")
    first = closed_loop(ctrl, plant, FIG5, steps=30, start=FIG5_START)  # resets ctrl first
    second = closed_loop(ctrl, plant, FIG5, steps=30, start=FIG5_START)
    np.testing.assert_allclose(first.u, second.u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(first.pose, second.pose, rtol=0, atol=1e-12)


def test_fast_path_keeps_the_cvxpy_parameter_in_sync():
    P = compile_problem(Spec(backend="cvxpy", solver="osqp"))
    x_init, params = data("butterfly-k300")
    fast = P.solve(x_init, params)
    P.prob.solve(solver="OSQP", eps_abs=1e-9, eps_rel=1e-9, max_iter=20000, polishing=True)
    np.testing.assert_allclose(fast.u, P.U.value, atol=1e-6)
    assert fast.cost == pytest.approx(P.prob.value, rel=1e-6)


@pytest.mark.parametrize("solver, opts, expected", [
    ("osqp", {"max_iter": 5}, Status.MAX_ITER),
    ("clarabel", {"max_iter": 2}, Status.MAX_ITER),
    # SCS reports "solved (inaccurate - reached max_iters)": capped, so never a success
    ("scs", {"max_iters": 5}, Status.MAX_ITER),
])
def test_statuses_map_like_the_generic_path(solver, opts, expected):
    x_init, params = data("butterfly-k300")
    fast = compile_problem(Spec(backend="cvxpy", solver=solver, solver_options=opts))
    generic = compile_problem(Spec(backend="cvxpy", solver=solver,
                                   solver_options={**opts, "fast": False}))
    a, b = fast.solve(x_init, params), generic.solve(x_init, params)
    assert a.status == b.status == expected
    assert a.native_status and a.iterations == opts.popitem()[1]
    # CVXPY hands out the last iterate on a user limit; so does the fast path (same run)
    np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-12)
