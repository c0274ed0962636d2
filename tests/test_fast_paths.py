"""Each fast path equals its reference path (issue 6): inputs to 1e-6, same trajectories."""

from __future__ import annotations

import numpy as np
import pytest

import problems
from gmpc import MPC, KinematicPlant, Spec, closed_loop
from gmpc.compile import compile_problem
from gmpc.lie import se2
from gmpc.references import butterfly, circle

REF = butterfly(0.2, 0.02, 400)


def run(spec: Spec, steps: int = 300):
    return closed_loop(MPC(spec, REF), KinematicPlant("turtlebot3"), REF, steps=steps,
                       start=(0.03, -0.04, 0.5))


@pytest.mark.parametrize("fast, slow", [
    (Spec(solver="qpoases", transcription="condensed"),
     Spec(solver="qpoases", transcription="multiple")),
    (Spec(solver="daqp"), Spec(solver="qpoases", transcription="multiple")),
    (Spec(backend="cvxpy", solver="clarabel"), Spec(solver="qpoases", transcription="multiple")),
], ids=["condensed-vs-multiple", "daqp-vs-qpoases", "cvxpy-vs-casadi"])
def test_fast_path_same_closed_loop(fast, slow):
    a, b = run(fast), run(slow)
    np.testing.assert_allclose(a.u, b.u, atol=1e-6)
    np.testing.assert_allclose(a.pose, b.pose, atol=1e-6)


def test_cvxpy_compiled_pipeline_equals_problem_solve():
    P = compile_problem(Spec(backend="cvxpy", solver="clarabel"))
    form = problems.get("gmpc")
    params = form.reference_params(REF)[100:111]
    x_init = form.initial_state(REF.poses[100] @ se2.from_xytheta(np.array([0.02, 0.01, -0.1])),
                                REF.poses[100])
    fast = P.solve(x_init, params)
    P.prob.solve(solver="CLARABEL")  # the reference path: CVXPY's own Problem.solve
    np.testing.assert_allclose(fast.u, P.U.value, atol=1e-6)
    assert fast.cost == pytest.approx(P.prob.value, rel=1e-6)


def test_buffered_casadi_call_equals_function_call():
    P = compile_problem(Spec(solver="qpoases"))
    form = problems.get("gmpc")
    params = form.reference_params(REF)[50:61]
    x_init = np.array([0.02, -0.01, 0.2])
    fast = P.solve(x_init, params)
    sol = P.S(p=np.concatenate([x_init, params.ravel()]), lbx=P._in["lbx"], ubx=P._in["ubx"])
    np.testing.assert_allclose(fast.u.ravel(), np.array(sol["x"]).ravel(), atol=1e-9)


def test_rti_closed_loop_within_a_millimetre_of_converged_nmpc():
    ref = circle(0.15, 0.15, 0.02, 1650)  # the paper's Fig. 5 case
    kw = dict(start=(-0.06, -0.06, 0.0))
    full = closed_loop(MPC(Spec(formulation="nmpc_lie", solver="ipopt"), ref),
                       KinematicPlant("turtlebot3"), ref, **kw)
    rti = closed_loop(MPC(Spec(formulation="nmpc_lie", solver="sqp_rti"), ref),
                      KinematicPlant("turtlebot3"), ref, **kw)
    assert abs(full.summary()["e_p_rmse"] - rti.summary()["e_p_rmse"]) < 1e-3
    assert rti.summary()["failures"] == 0


# ---------------------------------------------------------------- fused step (issue 6)
FUSED_SPECS = [Spec(solver="daqp"), Spec(solver="qpoases"), Spec(solver="osqp"),
               Spec(solver="piqp", transcription="multiple"), Spec(solver="hpipm"),
               Spec(solver="qpoases", transcription="multiple"),
               Spec(scheme="naive", integrator="zoh", solver="daqp"),
               Spec(input_lag=0.1), Spec(input_lag=0.1, solver="hpipm")]


def _loop(spec: Spec, fused: bool, steps: int = 150):
    ctrl = MPC(spec, REF, fused=fused)
    plant = KinematicPlant("turtlebot3", input_lag=spec.input_lag)
    rec = closed_loop(ctrl, plant, REF, steps=steps, start=(0.03, -0.04, 0.5))
    return ctrl, rec


@pytest.mark.parametrize("spec", FUSED_SPECS,
                         ids=lambda s: f"{s.solver}-{s.transcription or 'default'}-{s.scheme}"
                                       f"-lag{s.input_lag}")
def test_fused_step_equals_the_unfused_path(spec):
    fast_ctrl, fast = _loop(spec, True)
    slow_ctrl, slow = _loop(spec, False)
    assert fast_ctrl.fused and not slow_ctrl.fused
    np.testing.assert_allclose(fast.u, slow.u, atol=1e-9)
    np.testing.assert_allclose(fast.pose, slow.pose, atol=1e-9)
    assert list(fast.status) == list(slow.status)
    a, b = fast_ctrl.last_result, slow_ctrl.last_result
    np.testing.assert_allclose(a.u, b.u, atol=1e-9)
    np.testing.assert_allclose(a.x, b.x, atol=1e-9)
    assert a.cost == pytest.approx(b.cost, rel=1e-9, abs=1e-12)
    if fast_ctrl.compiled:  # generated C reports no solver statistics
        assert np.isnan(fast.solver_time_s).all()
    else:  # solver-reported time kept on the interpreted fused path
        assert np.isfinite(fast.solver_time_s).all()


def test_fused_step_reports_real_solver_failures_like_the_unfused_path():
    spec = Spec(solver="osqp", solver_options={"osqp": {"max_iter": 3}})
    fast_ctrl, fast = _loop(spec, True, steps=30)
    _, slow = _loop(spec, False, steps=30)
    assert (fast.status == "max_iter").all()
    assert list(fast.fallback) == list(slow.fallback)
    np.testing.assert_allclose(fast.u, slow.u, atol=1e-9)
    assert fast_ctrl.last_result.status.value == "max_iter"


def test_fused_reset_equals_a_fresh_controller():
    spec = Spec(solver="osqp")  # keeps warm-start state of its own
    ctrl = MPC(spec, REF)
    pose = REF.poses[40] @ se2.from_xytheta(np.array([0.02, -0.01, 0.1]))
    for k in range(40):
        ctrl(k, REF.poses[k])
    ctrl.reset()
    again = ctrl(40, pose)
    fresh = MPC(spec, REF)(40, pose)
    np.testing.assert_allclose(again, fresh, atol=1e-12)


def test_nlp_solvers_are_not_fused():
    assert not MPC(Spec(formulation="nmpc_lie", solver="sqp_rti"), REF).fused
    assert not MPC(Spec(solver="ipopt"), REF).fused


def test_condensing_recursion_equals_the_hessian_of_the_rolled_out_cost():
    import casadi as ca

    from gmpc.backends.condensing import condensed_qp
    from gmpc.compile import ocp_of

    rng = np.random.default_rng(3)
    for scheme, integrator in [("improved", "euler"), ("naive-code", "zoh"), ("naive", "rk4")]:
        spec = Spec(scheme=scheme, integrator=integrator, horizon=6).resolved()
        model = problems.get("gmpc").model(spec)
        Q, R, Qf = spec.weights()
        N, fns = spec.horizon, model.functions()
        x0, ps = ca.SX.sym("x0", 3), ca.SX.sym("p", 5, N + 1)
        us = ca.SX.sym("u", 2 * N)
        x, J = x0, 0
        for k in range(N):
            u = us[2 * k:2 * k + 2]
            J += ca.bilin(ca.DM(Q), x, x) + ca.bilin(ca.DM(R), fns["r_u"](u, ps[:, k]),
                                                       fns["r_u"](u, ps[:, k]))
            x = fns["f"](x, u, ps[:, k])
        J += ca.bilin(ca.DM(Qf), x, x)
        Hr, gr = ca.hessian(J, us)
        ref = ca.Function("ref", [x0, ps, us], [Hr, gr, J])
        cqp = condensed_qp(ocp_of(spec), x0, ps)
        rec = ca.Function("rec", [x0, ps], [cqp.H, cqp.g, cqp.c])
        xv, pv = rng.normal(size=3) * 0.1, rng.normal(size=(5, N + 1)) * 0.3
        H1, g1, c1 = (np.array(v) for v in ref(xv, pv, np.zeros(2 * N)))
        H2, g2, c2 = (np.array(v) for v in rec(xv, pv))
        np.testing.assert_allclose(H2, H1, rtol=1e-10, atol=1e-8)
        np.testing.assert_allclose(g2, g1, rtol=1e-10, atol=1e-8)
        np.testing.assert_allclose(c2, c1, rtol=1e-10)


def test_cvxpy_solves_the_input_lag_model_like_casadi():
    spec = Spec(input_lag=0.1)
    form = problems.get("gmpc")
    params = form.reference_params(REF)[60:71]
    x_init = np.array([0.02, -0.01, 0.1, 0.12, 0.3])  # psi, then the applied (mu, omega)
    a = compile_problem(spec).solve(x_init, params)
    b = compile_problem(Spec(input_lag=0.1, backend="cvxpy")).solve(x_init, params)
    np.testing.assert_allclose(b.u, a.u, atol=1e-6)
    assert a.x.shape == (11, 5)


@pytest.mark.parametrize("spec", [Spec(), Spec(formulation="nmpc_lie", solver="rti")],
                         ids=["fused-qp", "rti"])
def test_only_an_untraceable_pose_map_leaves_the_step_unfused(spec, monkeypatch):
    from gmpc.backends import casadi_backend, rti

    form = problems.get(spec.formulation)

    def numpy_only(X, Ri):  # a map written for numpy arrays only: cannot be traced
        if not isinstance(X, np.ndarray):
            raise TypeError("expected a numpy array")
        return form.initial_state(X, None, Ri)

    P = compile_problem(spec.resolved())
    P.bind_initial_state(numpy_only)
    assert P.fused_step is None  # the step-by-step path, as before
    # an error while building the fused step itself is a bug: raised, never a silently
    # slower controller
    cls = rti.RTIStep if spec.solver == "rti" else casadi_backend.FusedStep

    def broken(*a, **k):
        raise ValueError("a bug in the fused step")

    monkeypatch.setattr(cls, "__init__", broken)
    with pytest.raises(ValueError, match="a bug in the fused step"):
        P.bind_initial_state(lambda X, Ri: form.initial_state(X, None, Ri))
