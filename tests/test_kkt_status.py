"""Honest statuses: every solve's KKT residual is checked, whatever the solver said."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from gmpc import KinematicPlant, RunRecord, Spec, closed_loop
from gmpc.backends.kkt import KKT_TOL, checked, kkt_residual
from gmpc.backends.registry import CASADI_QP_SOLVERS
from gmpc.backends.rti import rti_native
from gmpc.controllers import MPC
from gmpc.errors import ValidationError
from gmpc.lie import se2
from gmpc.references import from_inputs
from gmpc.status import Status

INF = np.inf


def _lemniscate(steps: int = 200, dt: float = 0.02):
    """Speed and turn rate varying along the path (the issue's own-reference case)."""
    t = np.arange(steps) * dt
    u = np.column_stack([0.15 + 0.03 * np.sin(2 * t), 0.3 * np.cos(3 * t)])
    return from_inputs(u, dt, (0.0, 0.0, 0.0))


REF = _lemniscate()
START = (-0.05, 0.02, 0.0)
STEPS = 120


def _r(grad, lam_x, w, lbx, ubx, jt=None, lam_g=(), gw=(), lbg=(), ubg=()):
    nw = len(w)
    val = kkt_residual([ca.DM(list(g)) for g in grad],
                       ca.DM(list(jt) if jt is not None else [0.0] * nw), ca.DM(list(lam_x)),
                       ca.DM(list(lam_g)), ca.DM(list(w)), ca.DM(list(gw)), ca.DM(list(lbx)),
                       ca.DM(list(ubx)), ca.DM(list(lbg)), ca.DM(list(ubg)))
    return float(val)


def test_the_residual_is_zero_at_a_kkt_point_and_measures_each_violation():
    # min ½(w0² + w1²) - 2 w0 over w0 ≤ 1, w1 ≥ -1: w = (1, 0), λ_x = (1, 0)
    w, lbx, ubx = [1.0, 0.0], [-INF, -1.0], [1.0, INF]
    assert _r([[1.0, 0.0], [-2.0, 0.0]], [1.0, 0.0], w, lbx, ubx) == 0.0
    # stationarity: a multiplier 0.1 short, scaled by max(1, |Hw|, |g|, |λ|) = 2
    assert _r([[1.0, 0.0], [-2.0, 0.0]], [0.9, 0.0], w, lbx, ubx) == pytest.approx(0.05)
    # complementarity: a multiplier on the infinite upper bound of w1
    assert _r([[1.0, 0.5], [-2.0, 0.0]], [1.0, -0.5], w, lbx, ubx) > 0.1
    # a multiplier on an inactive bound (w1 = 0 is 1 from its lower bound -1)
    assert _r([[1.0, -0.2], [-2.0, 0.0]], [1.0, 0.2], w, [-INF, -1.0], ubx) > 0.09
    # primal: w0 = 1.3 beyond its bound 1, scaled by max(1, |w|) = 1.3
    assert _r([[1.3, 0.0], [-2.0, 0.0]], [0.7, 0.0], [1.3, 0.0], lbx, ubx) == \
        pytest.approx(0.3 / 1.3)
    # a constraint row g = w0 + w1 ≤ 0.5 violated by 0.5
    assert _r([[1.0, 0.0], [-2.0, 0.0]], [1.0, 0.0], w, lbx, ubx, jt=[0.0, 0.0],
              lam_g=[0.0], gw=[1.0], lbg=[-INF], ubg=[0.5]) == pytest.approx(0.5)


def test_an_optimal_outside_the_tolerance_is_inaccurate_other_statuses_stay():
    assert checked(Status.OPTIMAL, 1e-9, 1e-6) is Status.OPTIMAL
    assert checked(Status.OPTIMAL, 2e-6, 1e-6) is Status.OPTIMAL_INACCURATE
    assert checked(Status.OPTIMAL, float("nan"), 1e-6) is Status.OPTIMAL_INACCURATE
    for st in (Status.INFEASIBLE, Status.MAX_ITER, Status.OPTIMAL_INACCURATE):
        assert checked(st, 1.0, 1e-6) is st


@pytest.mark.parametrize("value", [-1e-6, 0.0, float("inf"), "tight", True])
def test_a_bad_kkt_tolerance_is_one_error_naming_the_option(value):
    with pytest.raises(ValidationError, match="solver_options.kkt_tol: .* not a positive finite"):
        MPC(Spec(solver="daqp", solver_options={"kkt_tol": value}), REF)


def _per_step(solver: str, poses: np.ndarray, **options):
    """Each step of ``solver``'s controller at the given poses: inputs, statuses, residuals."""
    ctrl = MPC(Spec(solver=solver, solver_options=options), REF)
    u, status, res = [], [], []
    for k, pose in enumerate(poses):
        u.append(ctrl(k, se2.from_xytheta(pose)))
        status.append(ctrl.info.status.value)
        last = ctrl.last_result
        assert last is not None
        res.append(last.kkt_residual)
    return np.array(u), np.array(status), np.array(res)


@pytest.fixture(scope="module")
def daqp_run() -> RunRecord:
    return closed_loop(MPC(Spec(solver="daqp"), REF), KinematicPlant("turtlebot3"), REF,
                       start=START, steps=STEPS)


#: Largest input difference to DAQP of each QP solver's defaults, on the same poses. Every
#: solver is within 1e-4 but HiGHS: its QP solver stops up to 1.1e-2 away (measured here)
#: and calls it optimal; the stationarity residual (up to 5e-4) catches every such step.
#: Its own tolerances (dual/primal feasibility, optimality 1e-10) and a fresh solver at
#: every step change nothing (measured).
AGREES_WITH_DAQP = {s: 1e-4 for s in CASADI_QP_SOLVERS} | {"highs": 2e-2}


@pytest.mark.parametrize("solver", CASADI_QP_SOLVERS)
def test_each_qp_solver_agrees_with_daqp_or_its_steps_say_inaccurate(solver, daqp_run):
    u, status, res = _per_step(solver, daqp_run.pose)
    du = np.abs(u - daqp_run.u_cmd).max(axis=1)
    assert du.max() <= AGREES_WITH_DAQP[solver]
    optimal = status == "optimal"
    # honest: a step said optimal is within 1e-6 of DAQP's and within the tolerance
    assert du[optimal].max(initial=0.0) <= 1e-6
    assert res[optimal].max(initial=0.0) <= KKT_TOL
    assert np.all(res[~optimal] > KKT_TOL)
    assert set(status) <= {"optimal", "optimal_inaccurate"}
    if AGREES_WITH_DAQP[solver] > 1e-4:
        assert (du > 1e-4).sum() > 10  # the documented disagreement is still there ...
        assert not optimal[du > 1e-4].any()  # ... and every such step is flagged


def test_the_tolerance_is_the_option(daqp_run):
    _, status, res = _per_step("highs", daqp_run.pose, kkt_tol=1e-2)
    assert set(status) == {"optimal"} and res.max() > 1e-5


def test_the_fused_and_compiled_steps_record_the_same_residual_and_status():
    runs = []
    for fused in (True, False):
        ctrl = MPC(Spec(solver="daqp"), REF, fused=fused)
        runs.append(closed_loop(ctrl, KinematicPlant("turtlebot3"), REF, start=START,
                                steps=40))
    a, b = runs
    assert a.kkt_residual is not None and b.kkt_residual is not None
    assert np.all(a.kkt_residual < 1e-10)
    np.testing.assert_allclose(a.kkt_residual, b.kkt_residual, atol=1e-12)
    assert list(a.status) == list(b.status) == ["optimal"] * 40


def test_the_residual_is_a_step_column_that_survives_a_reload(tmp_path, daqp_run):
    df = daqp_run.to_frame()
    assert "kkt_residual" in df and np.all(df["kkt_residual"] < 1e-10)
    back = RunRecord.load(daqp_run.save(tmp_path / "run"))
    assert back.kkt_residual is not None
    np.testing.assert_array_equal(back.kkt_residual, daqp_run.kkt_residual)


def test_an_nlp_solve_reports_its_kkt_residual():
    rec = closed_loop(MPC(Spec(formulation="nmpc_lie", solver="ipopt"), REF),
                      KinematicPlant("turtlebot3"), REF, start=START, steps=10)
    assert rec.kkt_residual is not None
    assert np.all(rec.kkt_residual <= KKT_TOL) and set(rec.status) == {"optimal"}


@pytest.mark.parametrize("fused", [True, False])
def test_an_rti_step_says_it_is_gauss_newton_qps_with_the_last_qps_residual(fused):
    ctrl = MPC(Spec(formulation="nmpc_lie", solver="rti"), REF, fused=fused)
    rec = closed_loop(ctrl, KinematicPlant("turtlebot3"), REF, start=START, steps=10)
    assert set(rec.status) == {"optimal_inaccurate"}  # an iterate, not a converged NLP
    assert rec.kkt_residual is not None and np.all(rec.kkt_residual < 1e-9)
    native = ctrl.problem.step_stats[0]
    assert native.startswith("RTI: 2 Gauss-Newton QPs, last QP's KKT residual within 1e-06")
    assert rti_native(1, 3e-3, 1e-6) == "RTI: 1 Gauss-Newton QP, last QP's KKT residual " \
                                        "ABOVE 1e-06"


def test_the_documented_local_minima_have_both_kkt_residuals_at_rounding_level():
    """docs/theory/statuses.rst: IPOPT and SQP find different minima, both optimal."""
    from pathlib import Path

    import problems
    from gmpc.backends.base import SolveResult
    from gmpc.compile import compile_problem
    from gmpc.references import circle

    ref = circle(0.15, 0.2, 0.02, 400)
    form = problems.get("nmpc_euler")
    page = (Path(__file__).parents[1] / "docs" / "theory" / "statuses.rst").read_text()
    rows = {}
    for solver in ("ipopt", "sqpmethod"):
        spec = Spec(formulation="nmpc_euler", solver=solver).resolved()
        pose = ref.poses[0] @ se2.from_xytheta(np.array([0.0, -0.2, 3.1]))
        params = form.reference_params(ref)[:spec.horizon + 1]
        x0 = form.initial_state(pose, ref.poses[0])
        guess = SolveResult(Status.NOT_SOLVED, ref.u_d[:spec.horizon].copy(),
                            form.initial_guess(x0, params), 0.0, 0.0)
        rows[solver] = res = compile_problem(spec).solve(x0, params, guess)
        assert res.status is Status.OPTIMAL and res.kkt_residual < 1e-8
        mu, om = res.u[0]
        for text in (f"{mu:+.3f} m/s", f"{om:+.3f} rad/s", f"{res.cost:.3f}"):
            assert text.lstrip("+") in page or text in page, (solver, text)
    ip, sq = rows["ipopt"], rows["sqpmethod"]
    assert ip.u[0, 0] < 0 < sq.u[0, 0]  # reverse vs forward: two minimizers
    assert sq.cost < ip.cost
