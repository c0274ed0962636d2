"""The fused real-time iteration (solver ``rti``, issue 14) against its definitions."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

import problems
from gmpc import MPC, KinematicPlant, Spec, closed_loop
from gmpc.backends import codegen
from gmpc.backends.rti import RICCATI_ITERATIONS, RTIProblem
from gmpc.bench import _scenario
from gmpc.compile import compile_problem, ocp_of
from gmpc.errors import ValidationError
from gmpc.lie import se2
from gmpc.ocp import PathConstraint
from gmpc.references import butterfly, circle

REF = butterfly(0.2, 0.02, 400)
NONLINEAR = ["nmpc_lie", "nmpc_euler"]


def reference_rti_step(ocp, x_init, params, x_bar, u_bar):
    """One Gauss-Newton SQP step written out with CasADi: linearize, build the QP, solve.

    Multiple shooting over ``w = [x_0..x_N, u_0..u_{N-1}]`` with ``x_0 = x_init``, the
    dynamics linearized at ``(x̄_k, ū_k)`` (``x̄_0 = x_init``), the Gauss-Newton cost of
    every residual term and the input box; solved by qpOASES.
    """
    m, N = ocp.model, ocp.horizon
    x_bar = np.array(x_bar, dtype=float)
    x_bar[0] = x_init
    fns = m.functions()
    z = ca.vertcat(m.x, m.u)
    f_jac = ca.Function("fj", [m.x, m.u, m.p], [m.f, ca.jacobian(m.f, z)])
    xs = [ca.SX.sym(f"x{k}", m.nx) for k in range(N + 1)]
    us = [ca.SX.sym(f"u{k}", m.nu) for k in range(N)]
    J, g = 0, [xs[0] - x_init]
    for k in range(N):
        fb, Fz = f_jac(x_bar[k], u_bar[k], params[k])
        dz = ca.vertcat(xs[k] - x_bar[k], us[k] - u_bar[k])
        g.append(xs[k + 1] - (fb + ca.mtimes(Fz, dz)))
    for t in ocp.costs:
        r = ca.Function("r", [m.x, m.u, m.p], [t.residual, ca.jacobian(t.residual, z)])
        if type(t).__name__ == "StageCost":
            W = ocp.stage_weight(t)
            for k in range(N):
                rb, Rz = r(x_bar[k], u_bar[k], params[k])
                lin = rb + ca.mtimes(Rz, ca.vertcat(xs[k] - x_bar[k], us[k] - u_bar[k]))
                J += ca.bilin(ca.DM(W), lin, lin)
        else:  # terminal
            rb, Rz = r(x_bar[N], np.zeros(m.nu), params[N])
            lin = rb + ca.mtimes(Rz[:, :m.nx], xs[N] - x_bar[N])
            J += ca.bilin(ca.DM(t.weight), lin, lin)
    w = ca.vertcat(*xs, *us)
    lo, hi = ocp.input_box
    lbx = np.concatenate([np.full((N + 1) * m.nx, -np.inf), np.tile(lo, N)])
    ubx = np.concatenate([np.full((N + 1) * m.nx, np.inf), np.tile(hi, N)])
    S = ca.qpsol("ref", "qpoases", {"x": w, "f": J, "g": ca.vertcat(*g)},
                 {"printLevel": "none", "print_time": False})
    sol = np.asarray(S(lbx=lbx, ubx=ubx, lbg=0, ubg=0)["x"]).ravel()
    del fns
    return (sol[(N + 1) * m.nx:].reshape(N, m.nu), sol[:(N + 1) * m.nx].reshape(N + 1, m.nx))


def _controller(form: str, **opts):
    spec = Spec(formulation=form, solver="rti",
                solver_options={"cold_iterations": 1, "iterations": 1, **opts})
    return MPC(spec, REF)


def _pose(k: int, off) -> np.ndarray:
    return REF.poses[k] @ se2.from_xytheta(np.asarray(off, dtype=float))


# pinned cases: (step, pose offset from the reference) — the last one saturates the inputs
CASES = [(0, (0.03, -0.04, 0.5)), (120, (0.0, 0.01, -0.05)), (250, (-0.3, 0.2, 1.2))]


@pytest.mark.parametrize("qpsol", ["daqp", "riccati"])
@pytest.mark.parametrize("form", NONLINEAR)
@pytest.mark.parametrize("k, off", CASES, ids=["start", "near", "far"])
def test_fused_rti_step_equals_the_written_out_gauss_newton_step(form, k, off, qpsol):
    # the condensed DAQP QP and the Riccati active-set step (the "far" case saturates
    # inputs, so the active set changes inside the step)
    ctrl = _controller(form, qpsol=qpsol)
    P = ctrl.problem
    assert isinstance(P, RTIProblem) and ctrl.fused
    assert P.transcription == ("riccati" if qpsol == "riccati" else "condensed")
    f = problems.get(form)
    N = P.horizon
    params = f.reference_params(REF)[k:k + N + 1]
    pose = _pose(k, off)
    x0 = f.initial_state(pose, REF.poses[k])
    rng = np.random.default_rng(k)
    u_bar = REF.u_d[k:k + N] + rng.normal(0, 0.05, (N, 2))
    x_bar = f.initial_guess(x0, params) + rng.normal(0, 0.02, (N + 1, 3))
    # cold step from the given trajectory
    st = P.step(pose, se2.inverse(REF.poses[k]), params, extra=np.zeros(0), u_prev=None,
                warm=False, cold_guess=lambda _x: (u_bar, x_bar))
    assert st.ok
    u_ref, x_ref = reference_rti_step(P.ocp, x0, params, x_bar, u_bar)
    np.testing.assert_allclose(P.plan, u_ref, atol=1e-9)
    np.testing.assert_allclose(P.last_result().x, x_ref, atol=1e-9)
    # warm step: linearized along the plan just computed, shifted by one stage
    u1, x1 = P.plan.copy(), P.last_result().x.copy()
    pose2 = pose @ se2.exp(np.array([u1[0, 0], 0.0, u1[0, 1]]) * REF.dt)
    params2 = f.reference_params(REF)[k + 1:k + N + 2]
    P.step(pose2, se2.inverse(REF.poses[k + 1]), params2, extra=np.zeros(0), u_prev=None,
           warm=True, cold_guess=lambda _x: (u_bar, x_bar))
    xs = np.vstack([x1[1:], x1[-1:]])
    us = np.vstack([u1[1:], u1[-1:]])
    u_ref2, x_ref2 = reference_rti_step(P.ocp, f.initial_state(pose2, REF.poses[k + 1]),
                                        params2, xs, us)
    np.testing.assert_allclose(P.plan, u_ref2, atol=1e-9)
    np.testing.assert_allclose(P.last_result().x, x_ref2, atol=1e-9)
    if qpsol == "riccati" and form == "nmpc_euler":
        assert P.fused_step.fallbacks == 0  # the numbers are the Riccati step's own
    # (on the Lie NMPC the active set cycles in the "start" and "near" cases: the step
    # hands them to PIQP, to the same numbers)


@pytest.mark.parametrize("form", NONLINEAR)
def test_fused_rti_closed_loop_equals_the_step_by_step_rti(form):
    spec = Spec(formulation=form, solver="rti", solver_options={"iterations": 2})
    runs = []
    for fused in (True, False):
        ctrl = MPC(spec, REF, fused=fused)
        assert ctrl.fused is fused
        runs.append(closed_loop(ctrl, KinematicPlant("turtlebot3"), REF, steps=150,
                                start=(0.03, -0.04, 0.5)))
    a, b = runs
    np.testing.assert_allclose(a.u, b.u, atol=1e-9)
    np.testing.assert_allclose(a.pose, b.pose, atol=1e-9)
    assert list(a.status) == list(b.status) == ["optimal_inaccurate"] * 150


def test_rti_converges_to_the_nlp_solution_with_enough_iterations():
    f = problems.get("nmpc_lie")
    P = compile_problem(Spec(formulation="nmpc_lie", solver="rti",
                             solver_options={"cold_iterations": 30}))
    Q = compile_problem(Spec(formulation="nmpc_lie", solver="ipopt"))
    params = f.reference_params(REF)[100:111]
    x0 = f.initial_state(_pose(100, (0.03, -0.02, 0.3)), REF.poses[100])
    a, b = P.solve(x0, params), Q.solve(x0, params)
    np.testing.assert_allclose(a.u, b.u, atol=1e-6)
    np.testing.assert_allclose(a.x, b.x, atol=1e-7)


@pytest.mark.parametrize("form", NONLINEAR)
def test_c_compiled_step_equals_the_interpreted_one(form):
    # compiled once per machine (cache in ~/.cache/gmpc), loaded afterwards
    spec = Spec(formulation=form, solver="rti")
    runs, ctrls = [], []
    for cg in (True, False):
        ctrl = MPC(dataclasses.replace(spec, solver_options={"codegen": cg}), REF)
        ctrls.append(ctrl)
        runs.append(closed_loop(ctrl, KinematicPlant("turtlebot3"), REF, steps=200,
                                start=(0.03, -0.04, 0.5)))
    assert ctrls[0].problem.fused_step.compiled and not ctrls[1].problem.fused_step.compiled
    np.testing.assert_allclose(runs[0].u, runs[1].u, atol=1e-12, rtol=0)
    np.testing.assert_allclose(runs[0].pose, runs[1].pose, atol=1e-12, rtol=0)
    np.testing.assert_allclose(ctrls[0].last_result.x, ctrls[1].last_result.x, atol=1e-12)


def test_without_a_compiler_the_interpreted_step_runs_with_a_notice(monkeypatch, capsys):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    codegen._NOTICED.clear()
    ctrl = MPC(Spec(formulation="nmpc_euler", solver="rti", solver_options={"codegen": True}),
               REF)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no C compiler" in err
    assert not ctrl.problem.fused_step.compiled
    ref = MPC(Spec(formulation="nmpc_euler", solver="rti"), REF)
    pose = _pose(10, (0.02, 0.0, 0.1))
    np.testing.assert_array_equal(ctrl(10, pose), ref(10, pose))


def _lateral_limited(form: str):
    """An OCP whose hard lateral-error bound at stage 1 is infeasible for the first steps."""
    spec = Spec(formulation=form, solver="rti").resolved()
    ocp = ocp_of(spec)
    m = ocp.model
    lateral = m.x[1] if form == "nmpc_lie" else m.x[1] - m.p[1]
    return spec, ocp.add(PathConstraint("lateral", lateral, lb=-0.03, ub=0.03,
                                        stages=(1,)))


@pytest.mark.parametrize("form", NONLINEAR)
def test_a_failed_qp_in_the_fused_step_is_reported_and_falls_back(form):
    spec, ocp = _lateral_limited(form)
    ref = circle(0.15, 0.2, 0.02, 80)
    recs = []
    for fused in (True, False):
        ctrl = MPC(spec, ref, ocp=ocp, fused=fused)
        recs.append(closed_loop(ctrl, KinematicPlant("turtlebot3"), ref,
                                start=(0.0, -0.035, 0.5)))
    fast, slow = recs
    assert fast.status[0] == "infeasible"  # DAQP's own verdict, through the shared Status
    assert list(fast.status) == list(slow.status)
    assert list(fast.fallback) == list(slow.fallback)
    assert fast.fallback[0] == "reference"
    np.testing.assert_allclose(fast.u[0], ref.u_d[0])
    assert (fast.status == "optimal_inaccurate").any()  # and it recovers once feasible
    np.testing.assert_allclose(fast.u, slow.u, atol=1e-9)


@pytest.mark.parametrize("n, codegen_on, qpsol", [(20, False, "condensed"),
                                                   (50, False, "riccati"),
                                                   (20, True, "riccati")])
def test_auto_qp_of_the_rti_by_horizon_and_compilation(n, codegen_on, qpsol):
    # (the problem alone: the step, and with it any C, is built when a controller binds it)
    spec = Spec(formulation="nmpc_euler", solver="rti", horizon=n,
                solver_options={"codegen": codegen_on})
    assert compile_problem(spec).transcription == qpsol
    # an OCP the Riccati step cannot take keeps the condensed QP; asked for, one error
    _, ocp = _lateral_limited("nmpc_euler")
    long = dataclasses.replace(ocp, horizon=n)
    assert RTIProblem(long, "rti", {"codegen": codegen_on}).transcription == "condensed"
    with pytest.raises(ValidationError, match="^solver_options.qpsol"):
        RTIProblem(long, "rti", {"qpsol": "riccati"})


@pytest.mark.parametrize("options, field", [
    ({"iterations": 0}, "solver_options.iterations"),
    ({"qpsol": "ipopt"}, "solver_options.qpsol"),
    ({"warp": 9}, "solver_options"),
    ({"tol": -1e-3}, "solver_options.tol"),
    ({"tol": "small"}, "solver_options.tol"),
    ({"warm_active_set": 1}, "solver_options.warm_active_set"),
    ({"active_set_sweeps": 0}, "solver_options.active_set_sweeps"),
    ({"active_set_sweeps": 2.5}, "solver_options.active_set_sweeps"),
    ({"unsettled": "drop"}, "solver_options.unsettled"),
])
def test_bad_rti_options_are_one_validation_error(options, field):
    with pytest.raises(ValidationError, match=f"^{field}"):
        compile_problem(Spec(formulation="nmpc_lie", solver="rti", solver_options=options))


@pytest.mark.parametrize("codegen_on", [False, True], ids=["interpreted", "C"])
def test_batch_rti_equals_one_by_one_closed_loops(codegen_on):
    from gmpc.batch import batch_closed_loop

    spec = Spec(formulation="nmpc_lie", solver="rti", solver_options={"codegen": codegen_on})
    ref = circle(0.15, 0.2, 0.02, 150)
    rng = np.random.default_rng(3)
    starts = np.stack([rng.uniform(-0.2, 0, 4), rng.uniform(-0.2, 0, 4),
                       rng.uniform(-np.pi / 6, 0, 4)], 1)
    res = batch_closed_loop(spec, ref, starts)
    ctrl = MPC(spec, ref)
    for i, s in enumerate(starts):
        rec = closed_loop(ctrl, KinematicPlant("turtlebot3"), ref, start=s)
        np.testing.assert_allclose(res.u[i], rec.u, atol=1e-12, rtol=0)
        np.testing.assert_allclose(res.pose[i], rec.pose, atol=1e-12, rtol=0)
    assert not res.failed.any()



def test_injected_failures_of_the_rti_problem_use_the_controller_fallback():
    from gmpc.testing import FailingProblem

    ref = circle(0.15, 0.2, 0.02, 60)
    spec = Spec(formulation="nmpc_lie", solver="rti")
    mpc = MPC(spec, ref, problem=FailingProblem(compile_problem(spec), fail_on=range(20, 40)))
    rec = closed_loop(mpc, KinematicPlant("turtlebot3"), ref, start=(-0.06, -0.06, 0.0))
    assert list(rec.fallback[20:29]) == ["shifted"] * 9
    assert list(rec.fallback[29:40]) == ["reference"] * 11
    assert set(rec.status[20:40]) == {"max_iter"}
    assert set(rec.status[:20]) | set(rec.status[40:]) == {"optimal_inaccurate"}
    np.testing.assert_allclose(rec.u[29:40], ref.u_d[29:40])


def test_rti_closed_loop_tracks_like_the_converged_nlp_on_fig5():
    ref = circle(0.15, 0.15, 0.02, 1650)  # the paper's Fig. 5 case
    kw = dict(start=(-0.06, -0.06, 0.0))
    full = closed_loop(MPC(Spec(formulation="nmpc_lie", solver="ipopt"), ref),
                       KinematicPlant("turtlebot3"), ref, **kw).summary()
    gaps = {}
    for it in (1, 2):
        spec = Spec(formulation="nmpc_lie", solver="rti", solver_options={"iterations": it})
        s = closed_loop(MPC(spec, ref), KinematicPlant("turtlebot3"), ref, **kw).summary()
        assert s["failures"] == 0
        gaps[it] = abs(s["e_p_rmse"] - full["e_p_rmse"])
    # measured 1.4e-4 m with one Gauss-Newton iteration per step, 2.2e-5 m with two
    assert gaps[1] < 2e-4 and gaps[2] < 1e-4


@pytest.mark.parametrize("solver", ["daqp", "rti"])
def test_daqp_infeasible_exit_is_the_shared_infeasible_status(solver):
    # a state bound 1 m away at stage 1 (0.02 s ahead): DAQP exits with -1 (infeasible),
    # which CasADi reports as an unknown failure; the fused GMPC step and the RTI step
    # (its QP by DAQP) both report INFEASIBLE, as the step-by-step path does
    spec = Spec(solver=solver).resolved()
    ocp = ocp_of(spec)
    far = ocp.add(PathConstraint("far", ocp.model.x[0], lb=1.0, ub=2.0, stages=(1,)))
    ref = circle(0.15, 0.2, 0.02, 20)
    statuses = []
    for fused in (True, False):
        ctrl = MPC(spec, ref, ocp=far, fused=fused)
        assert ctrl.fused is fused
        rec = closed_loop(ctrl, KinematicPlant("turtlebot3"), ref, start=(0.0, -0.035, 0.5))
        statuses.append(list(rec.status))
        assert ctrl.problem.step_stats[0] == "-1"  # DAQP's own exit flag
    assert statuses[0] == statuses[1] == ["infeasible"] * 20


@pytest.mark.parametrize("warm_sets, unsettled", [(True, "sparse_qp"), (False, "sparse_qp"),
                                                   (True, "clip")],
                         ids=["carried-sets", "plan-sets", "clipped"])
@pytest.mark.parametrize("form", ["nmpc_lie", "gmpc"])
def test_batch_of_the_riccati_step_equals_one_by_one_closed_loops(form, warm_sets, unsettled):
    # N = 20, the Riccati step; the Lie NMPC's starts saturate the inputs so that some
    # steps hand over to the QP (or, unsettled="clip", end in the clipped point), in the
    # batch as one by one; the batch carries each run's active sets from step to step as
    # one by one (warm_active_set, the default)
    from gmpc.batch import batch_closed_loop

    spec = Spec(formulation=form, solver="rti", horizon=20,
                solver_options={"qpsol": "riccati", "warm_active_set": warm_sets,
                                "unsettled": unsettled})
    ref = circle(0.15, 0.2, 0.02, 100)
    starts = np.array([[-0.2, -0.15, -0.5], [-0.05, -0.1, 0.0], [-0.18, 0.0, -0.3]])
    res = batch_closed_loop(spec, ref, starts)
    ctrl = MPC(spec, ref)
    assert ctrl.problem.transcription == "riccati"
    for i, s in enumerate(starts):
        rec = closed_loop(ctrl, KinematicPlant("turtlebot3"), ref, start=s)
        np.testing.assert_allclose(res.u[i], rec.u, atol=1e-12, rtol=0)
        np.testing.assert_allclose(res.pose[i], rec.pose, atol=1e-12, rtol=0)
    assert not res.failed.any()
    fs = ctrl.problem.fused_step
    if form == "nmpc_lie" and unsettled == "clip":
        assert fs.fallbacks == 0 and fs.capped > 0  # the clipped point was exercised
    elif form == "nmpc_lie":
        assert fs.fallbacks > 0 and fs.capped == 0  # the hand-over was exercised


def test_a_convex_qp_takes_one_iteration_by_default_and_a_second_changes_nothing():
    """GMPC's OCP is a QP: its linearization is exact, so one SQP iteration is the default
    and a second one reproduces it (closed loop, 150 steps of the butterfly)."""
    ref = butterfly(0.2, 0.02, 150)
    base = Spec(formulation="gmpc", solver="rti")
    P = compile_problem(base.resolved())
    assert (P.iterations, P.cold_iterations) == (1, 3)
    Pn = compile_problem(dataclasses.replace(base, formulation="nmpc_lie").resolved())
    assert (Pn.iterations, Pn.cold_iterations) == (2, 3)
    runs = [closed_loop(MPC(dataclasses.replace(base, solver_options=o), ref),
                        KinematicPlant("turtlebot3"), ref, start=(0.05, -0.04, 0.3))
            for o in ({}, {"iterations": 2, "cold_iterations": 3})]
    np.testing.assert_allclose(runs[0].u, runs[1].u, atol=1e-9)
    np.testing.assert_allclose(runs[0].pose, runs[1].pose, atol=1e-9)


def _fused_and_step_by_step(spec, ref, steps, start):
    """Closed loops of the fused and the step-by-step RTI, with each step's SQP count."""
    runs, counts = [], []
    for fused in (True, False):
        ctrl = MPC(spec, ref, fused=fused)
        src = ctrl.problem.fused_step if fused else ctrl.problem
        n: list[int] = []
        orig = src.solve

        def solve(*a, _orig=orig, _src=src, _n=n, **k):
            out = _orig(*a, **k)
            _n.append(_src.sqp_iterations)
            return out

        src.solve = solve
        runs.append(closed_loop(ctrl, KinematicPlant("turtlebot3"), ref, steps=steps,
                                start=start))
        counts.append(n)
    return runs, counts


def test_adaptive_sqp_iterations_stop_at_the_step_tolerance_and_match_step_by_step():
    # tol > 0: an SQP iteration after the first runs only while the last step moved the
    # trajectory by >= tol; the fused step and the step-by-step RTI take the same counts
    spec = Spec(formulation="nmpc_euler", solver="rti",
                solver_options={"iterations": 8, "cold_iterations": 8, "tol": 5e-3})
    runs, counts = _fused_and_step_by_step(spec, REF, 150, (0.03, -0.04, 0.5))
    np.testing.assert_allclose(runs[0].u, runs[1].u, atol=1e-9)
    assert counts[0] == counts[1]
    assert 1 <= min(counts[0]) and max(counts[0]) <= 8 and len(set(counts[0])) > 1


def test_rti_with_a_step_tolerance_tracks_like_the_converged_nlp_on_the_euler_butterfly():
    """The Euler NMPC's default rti options (adaptive iterations) on the butterfly."""
    # the Euler NMPC's Gauss-Newton iterations contract slowly on the butterfly (2 fixed
    # iterations: 1.0e-2 m off IPOPT's e_p RMSE); iterating to a step of 5e-3, at most 8,
    # measured 6.0e-5 m
    # measured 6.0e-5 m. The cause: with no heading weight (the official preset) driving
    # backwards tracks the positions as well, and the two-iteration RTI ends up there
    ref = butterfly(0.2, 0.02, 1060)
    nlp = closed_loop(MPC(Spec(formulation="nmpc_euler", solver="ipopt"), ref),
                      KinematicPlant("turtlebot3"), ref, steps=1000)  # from the identity
    two = closed_loop(MPC(Spec(formulation="nmpc_euler", solver="rti",
                               solver_options={"iterations": 2, "tol": 0.0}), ref),
                      KinematicPlant("turtlebot3"), ref, steps=1000)
    # the Euler NMPC's default for the rti solver (problems.nmpc_euler)
    spec = Spec(formulation="nmpc_euler", solver="rti")
    assert spec.resolved().solver_options == {"tol": 5e-3, "iterations": 8}
    rec = closed_loop(MPC(spec, ref), KinematicPlant("turtlebot3"), ref, steps=1000)
    s, full = rec.summary(), nlp.summary()
    assert s["failures"] == 0
    assert abs(s["e_p_rmse"] - full["e_p_rmse"]) < 1e-4
    assert abs(two.summary()["e_p_rmse"] - full["e_p_rmse"]) > 5e-3  # measured 1.0e-2
    backwards = [int((r.u[:, 0] < 0).sum()) for r in (nlp, two, rec)]
    assert backwards[0] == backwards[2] == 0 and backwards[1] > 300  # measured 378


def test_the_riccati_step_warm_starts_each_active_set_from_the_previous_step():
    # The Lie NMPC at N = 50 on the bench's Fig. 5 start (inputs saturated over much of
    # the horizon): the two Gauss-Newton iterations of a step alternate between two plans,
    # so the first QP's active set is far from the shifted final plan's bounds. Started
    # from the previous step's first-QP set instead, that QP settles (to the written-out
    # Gauss-Newton step's numbers) where the primal-dual active set cycled before.
    ref, poses = _scenario(120)
    ctrl = MPC(Spec(formulation="nmpc_lie", solver="rti", horizon=50,
                    solver_options={"qpsol": "riccati"}), ref)
    P, st = ctrl.problem, ctrl.problem.fused_step
    R, N, nx, nu = P.riccati, P.horizon, P.nx, P.nu
    xi, X, U = ca.MX.sym("x", nx), ca.MX.sym("X", nx, N + 1), ca.MX.sym("U", nu, N)
    Pm, valid = ca.MX.sym("Pm", P.np, N + 1), ca.MX.sym("valid")
    lo_s, hi_s = ca.MX.sym("lo", nu, N), ca.MX.sym("hi", nu, N)
    qp1 = ca.Function("qp1", [xi, X, U, Pm, valid, lo_s, hi_s],
                      list(R.step(xi, X, U, Pm, RICCATI_ITERATIONS[False],
                                  (valid, lo_s, hi_s))[:4]))
    settled = {"plan": 0, "previous": 0}
    checked = 0
    orig = st.solve

    def solve(pose, ref_inv, params, u_prev=None):
        nonlocal checked
        if st.shift[0] == 1.0 and st._sets_in[-1] == 1.0:
            x0 = P.x_init(pose, ref_inv)
            Xs = st._x0.copy()
            Us = st._u0.copy()
            Xs[:-1], Us[:-1] = Xs[1:].copy(), Us[1:].copy()
            sets = st._sets_in[:2 * nu * N].reshape(2 * N, nu).T
            at_lo, at_hi = sets[:, :N], sets[:, N:]
            prev = (np.hstack([at_lo[:, 1:], at_lo[:, -1:]]),
                    np.hstack([at_hi[:, 1:], at_hi[:, -1:]]))
            own = np.asarray(params).reshape(N + 1, P.np_data)  # + the lifted weights:
            pm = P.full_params(own).T
            res = {}
            for name, v, s in (("plan", 0.0, (np.zeros((nu, N)),) * 2),
                               ("previous", 1.0, prev)):
                _, Un, _, conv = qp1(x0, Xs.T, Us.T, pm, v, s[0], s[1])
                res[name] = (np.asarray(Un).T, float(conv))
                settled[name] += int(res[name][1] == 1.0)
            if res["plan"][1] == 0.0 and res["previous"][1] == 1.0:
                u_ref, _ = reference_rti_step(P.ocp, x0, own, Xs, Us)
                np.testing.assert_allclose(res["previous"][0], u_ref, atol=1e-9)
                checked += 1
        return orig(pose, ref_inv, params, u_prev)

    st.solve = solve
    for k in range(len(poses)):
        ctrl(k, poses[k])
    # measured over the 119 warm steps: 97 first QPs settle from the plan's bounds, 107
    # from the previous step's set; 15 that cycled from the plan's bounds settle
    assert settled["previous"] - settled["plan"] >= 8
    assert checked >= 10


def test_c_compiled_riccati_step_with_warm_active_sets_equals_the_interpreted_one():
    # N = 20, the Riccati step carrying each SQP iteration's active set across steps; the
    # Lie NMPC's start saturates the inputs (active sets change, some steps hand over)
    spec = Spec(formulation="nmpc_lie", solver="rti", horizon=20,
                solver_options={"qpsol": "riccati"})
    ref = circle(0.15, 0.2, 0.02, 100)
    runs, ctrls = [], []
    for cg in (True, False):
        ctrl = MPC(dataclasses.replace(spec, solver_options={"qpsol": "riccati",
                                                             "codegen": cg}), ref)
        ctrls.append(ctrl)
        runs.append(closed_loop(ctrl, KinematicPlant("turtlebot3"), ref,
                                start=(-0.2, -0.15, -0.5)))
    assert ctrls[0].problem.fused_step.compiled and not ctrls[1].problem.fused_step.compiled
    np.testing.assert_allclose(runs[0].u, runs[1].u, atol=1e-12, rtol=0)
    np.testing.assert_allclose(runs[0].pose, runs[1].pose, atol=1e-12, rtol=0)
    fb = [c.problem.fused_step.fallbacks for c in ctrls]
    assert fb[0] == fb[1]
    assert ctrls[1].problem.fused_step._sets_in[-1] == 1.0  # the sets were carried


def test_adaptive_sqp_iterations_of_the_riccati_step():
    # tol with the Riccati step (N = 20): the same counts and plans as the step-by-step
    # RTI through PIQP (to its accuracy)
    spec = Spec(formulation="nmpc_euler", solver="rti", horizon=20,
                solver_options={"qpsol": "riccati", "iterations": 6, "cold_iterations": 6,
                                "tol": 5e-3})
    ref = circle(0.15, 0.2, 0.02, 100)
    runs, counts = _fused_and_step_by_step(spec, ref, 80, (-0.05, -0.1, 0.0))
    assert set(runs[0].status) == {"optimal_inaccurate"}
    np.testing.assert_allclose(runs[0].u, runs[1].u, atol=1e-6)
    assert counts[0] == counts[1] and len(set(counts[0])) > 1


def test_a_cold_gmpc_riccati_step_at_n50_settles_without_the_sparse_qp():
    # the cold step's three SQP iterations restart the Riccati active set from each
    # iterate; with one, the bench's first GMPC step at N = 50 did not settle and was
    # handed to the sparse QP (its build, ~20 ms, in the first call)
    ref, poses = _scenario(30)
    ctrl = MPC(Spec(formulation="gmpc", solver="rti", horizon=50,
                    solver_options={"qpsol": "riccati"}), ref)
    assert (ctrl.problem.iterations, ctrl.problem.cold_iterations) == (1, 3)
    for k, X in enumerate(poses):
        ctrl(k, X)
        assert ctrl.info.status.ok
    assert ctrl.problem.fused_step.fallbacks == 0


@pytest.mark.parametrize("form", NONLINEAR)
@pytest.mark.parametrize("k, off", CASES, ids=["start", "near", "far"])
def test_the_sparse_qp_of_the_riccati_step_equals_the_written_out_gauss_newton_step(form, k,
                                                                                   off):
    # the QP the Riccati step hands unsettled steps to: the stage data placed into a
    # multiple-shooting QP (built with the controller), solved by PIQP; the same numbers as
    # the Gauss-Newton step written out independently (qpOASES on the whole QP)
    ctrl = _controller(form, qpsol="riccati")
    P, f, N = ctrl.problem, problems.get(form), ctrl.problem.horizon
    params = f.reference_params(REF)[k:k + N + 1]
    x0 = f.initial_state(_pose(k, off), REF.poses[k])
    rng = np.random.default_rng(k)
    u_bar = REF.u_d[k:k + N] + rng.normal(0, 0.05, (N, 2))
    x_bar = f.initial_guess(x0, params) + rng.normal(0, 0.02, (N + 1, 3))
    res = P._sparse_solve(x0, params, x_bar, u_bar)
    assert res.status.ok
    u_ref, x_ref = reference_rti_step(P.ocp, x0, params, x_bar, u_bar)
    np.testing.assert_allclose(res.u, u_ref, atol=1e-7)
    np.testing.assert_allclose(res.x, x_ref, atol=1e-7)


def test_handed_over_steps_use_the_sparse_qp_built_with_the_controller():
    # The Lie NMPC at N = 50 on the bench's saturated Fig. 5 start: some steps' active sets
    # do not settle and are handed over; the QP they go to was built with the controller
    # (the whole-OCP qpsol is never built), and each step reports its active-set sweeps
    ref, poses = _scenario(40)
    ctrl = MPC(Spec(formulation="nmpc_lie", solver="rti", horizon=50), ref)
    P, st = ctrl.problem, ctrl.problem.fused_step
    assert P.transcription == "riccati" and P._sparse is not None
    sweeps = []
    for k, X in enumerate(poses):
        ctrl(k, X)
        assert ctrl.info.status.ok
        sweeps.append(st.qp_iterations)
    assert st.fallbacks > 0 and P._qp is None
    settled = [s for s in sweeps if s > 0]
    # one sweep per SQP iteration at least; measured 2-26 on the settled steps
    assert min(settled) >= P.iterations and max(settled) > 2 * P.iterations
    assert sweeps.count(-1) == st.fallbacks  # a handed-over step: -1 (PIQP reports no count)


def test_a_capped_riccati_qp_ends_in_a_feasible_point_of_the_qp():
    # unsettled="clip": after the sweep cap, one more solve whose forward sweep keeps the
    # feedback law in the box. Its inputs are within the box, its states follow the
    # linearized dynamics, and the reported objective is that point's. One sweep on the
    # saturated "far" case (the set changes), so the clipped point is what comes out.
    ctrl = _controller("nmpc_lie", qpsol="riccati", unsettled="clip")
    P, f = ctrl.problem, problems.get("nmpc_lie")
    R, N, nx, nu = P.riccati, P.horizon, P.nx, P.nu
    k, off = CASES[2]
    params = f.reference_params(REF)[k:k + N + 1]
    x0 = f.initial_state(_pose(k, off), REF.poses[k])
    u_bar = np.clip(REF.u_d[k:k + N] + np.random.default_rng(1).normal(0, 0.5, (N, 2)),
                    *P.ocp.input_box)
    x_bar = f.initial_guess(x0, params)
    lin = [np.asarray(v) for v in R.linearization()(x0, x_bar.T, u_bar.T,
                                                     P.full_params(params).T)]
    A, B, d, Hxx, Hxu, Huu, hx, hu, QN, qN, lo, hi, c = lin
    start = (lo >= -1e-6).astype(float), (hi <= 1e-6).astype(float)
    outs = {}
    for clip in (False, True):
        du, dx, cost, conv, *_ = R.qp_function(1, clip)(*lin[:12], *start)
        outs[clip] = (np.asarray(du), np.asarray(dx), float(cost), float(conv))
    du, dx, cost, conv = outs[True]
    assert conv == 0.0 == outs[False][3]  # one sweep does not settle here
    assert np.any(outs[False][0] < lo - 1e-6) or np.any(outs[False][0] > hi + 1e-6)
    assert np.all(du >= lo - 1e-12) and np.all(du <= hi + 1e-12)
    assert np.allclose(dx[:, 0], 0.0)
    for j in range(N):
        nxt = A[:, j * nx:(j + 1) * nx] @ dx[:, j] + B[:, j * nu:(j + 1) * nu] @ du[:, j] + d[:, j]
        np.testing.assert_allclose(dx[:, j + 1], nxt, atol=1e-12)
    obj = dx[:, N] @ QN @ dx[:, N] + 2 * qN.ravel() @ dx[:, N]
    for j in range(N):
        xj, uj = dx[:, j], du[:, j]
        obj += (xj @ Hxx[:, j * nx:(j + 1) * nx] @ xj + 2 * xj @ Hxu[:, j * nu:(j + 1) * nu] @ uj
                + uj @ Huu[:, j * nu:(j + 1) * nu] @ uj + 2 * (hx[:, j] @ xj + hu[:, j] @ uj))
    assert cost == pytest.approx(obj, rel=1e-10, abs=1e-12)
