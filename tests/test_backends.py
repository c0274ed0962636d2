"""Conformance across backends and solvers on pinned cases."""

from __future__ import annotations

import numpy as np
import pytest

import problems
from gmpc.backends.registry import CASADI_NLP_SOLVERS, CASADI_QP_SOLVERS, CVXPY_SOLVERS
from gmpc.compile import compile_problem
from gmpc.errors import NotConvexError
from gmpc.lie import se2
from gmpc.references import butterfly, circle
from gmpc.spec import Spec
from gmpc.status import Status, from_casadi

CASES = {
    "circle-k0": (circle(0.15, 0.2, 0.02, 200), 0, (-0.06, -0.06, 0.1)),
    "butterfly-k300": (butterfly(0.2, 0.02, 1000), 300, (0.02, -0.03, -0.2)),
}


def first_input(spec: Spec, case: str, problem=None):
    ref, k, offset = CASES[case]
    form = problems.get(spec.formulation)
    X = ref.poses[k] @ se2.from_xytheta(np.array(offset))
    params = form.reference_params(ref)[k:k + spec.horizon + 1]
    x_init = form.initial_state(X, ref.poses[k])
    P = problem or compile_problem(spec)
    guess = None
    if not spec.is_convex:
        from gmpc.backends.base import SolveResult
        guess = SolveResult(Status.NOT_SOLVED, ref.u_d[k:k + spec.horizon].copy(),
                            form.initial_guess(x_init, params), 0.0, 0.0)
    res = P.solve(x_init, params, guess)
    assert res.status.ok, (spec, res.native_status)
    assert res.u.shape == (spec.horizon, 2) and res.x.shape == (spec.horizon + 1, 3)
    assert np.all(np.isfinite(res.u)) and np.all(np.isfinite(res.x))
    assert res.wall_time_s > 0
    return res


QP_COMBOS = [("casadi", s) for s in CASADI_QP_SOLVERS + CASADI_NLP_SOLVERS] + [
    ("cvxpy", s) for s in CVXPY_SOLVERS]


@pytest.fixture(scope="module")
def reference_solutions():
    return {case: first_input(Spec(solver="daqp"), case) for case in CASES}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("backend, solver", QP_COMBOS, ids=[f"{b}-{s}" for b, s in QP_COMBOS])
def test_every_qp_solver_and_backend_agree_on_gmpc(backend, solver, case, reference_solutions):
    ref = reference_solutions[case]
    res = first_input(Spec(backend=backend, solver=solver), case)
    np.testing.assert_allclose(res.u[0], ref.u[0], atol=1e-5)
    np.testing.assert_allclose(res.x[1], ref.x[1], atol=1e-6)


@pytest.mark.parametrize("formulation", [n for n in problems.names()
                                         if not problems.get(n).convex])
@pytest.mark.parametrize("case", list(CASES))
def test_nlp_solvers_agree(formulation, case):
    # the real-time iterations stop after one QP (rti: a few on a cold start) by design;
    # they are checked in closed loop (test_fast_paths, test_rti)
    sols = {s: first_input(Spec(formulation=formulation, solver=s), case).u[0]
            for s in CASADI_NLP_SOLVERS if s not in ("sqp_rti", "rti")}
    for s, u in sols.items():
        np.testing.assert_allclose(u, sols["ipopt"], atol=1e-5, err_msg=s)


@pytest.mark.parametrize("transcription", ["multiple", "condensed"])
def test_transcriptions_agree(transcription, reference_solutions):
    res = first_input(Spec(solver="qpoases", transcription=transcription), "butterfly-k300")
    np.testing.assert_allclose(res.u, reference_solutions["butterfly-k300"].u, atol=1e-8)


def test_predicted_states_follow_the_model():
    res = first_input(Spec(formulation="nmpc_lie"), "butterfly-k300")
    ref, k, offset = CASES["butterfly-k300"]
    X = ref.poses[k] @ se2.from_xytheta(np.array(offset))
    for i in range(10):
        X = X @ se2.exp(np.array([res.u[i, 0], 0.0, res.u[i, 1]]) * ref.dt)
        np.testing.assert_allclose(res.x[i + 1], se2.log(se2.inverse(ref.poses[k + i + 1]) @ X),
                                   atol=1e-7)


@pytest.mark.parametrize("solver", ["daqp", "qpoases", "osqp"])
def test_built_once_equals_rebuilt(solver):
    ref = butterfly(0.2, 0.02, 200)
    form = problems.get("gmpc")
    spec = Spec(solver=solver)
    once = compile_problem(spec)
    params_all = form.reference_params(ref)
    rng = np.random.default_rng(0)
    for k in range(0, 150, 30):
        x_init = rng.normal(size=3) * 0.05
        params = params_all[k:k + 11]
        a = once.solve(x_init, params)
        b = compile_problem(spec).solve(x_init, params)
        np.testing.assert_allclose(a.u, b.u, atol=1e-9)


def test_cvxpy_refuses_nonconvex_model_from_its_expressions():
    from gmpc.backends.cvxpy_backend import CvxpyProblem
    from gmpc.ocp import OCP

    r = Spec(formulation="nmpc_lie").resolved()
    model = problems.get("nmpc_lie").model(r)
    Q, R, Qf = r.weights()
    # declared convex, but its expressions say otherwise: the symbolic check catches it
    ocp = OCP.tracking(model, 10, r.dt, Q, R, Qf, r.u_min, r.u_max, name="nmpc_lie")
    with pytest.raises(NotConvexError, match="nmpc_lie.*not affine"):
        CvxpyProblem(ocp, "clarabel", {})


def test_status_mapping():
    assert from_casadi({"return_status": "Solve_Succeeded", "success": True}) is Status.OPTIMAL
    assert from_casadi({"return_status": "Maximum_Iterations_Exceeded", "success": False}) \
        is Status.MAX_ITER
    assert from_casadi({"return_status": "Infeasible_Problem_Detected", "success": False}) \
        is Status.INFEASIBLE
    assert from_casadi({"return_status": "Solved_To_Acceptable_Level", "success": True}) \
        is Status.OPTIMAL_INACCURATE
    assert from_casadi({"return_status": "weird", "success": False}) is Status.ERROR
    spec = Spec(formulation="nmpc_lie", solver="ipopt", solver_options={"ipopt": {"max_iter": 1}})
    ref, k, offset = CASES["circle-k0"]
    form = problems.get("nmpc_lie")
    x_init = form.initial_state(se2.from_xytheta(np.array(offset)), ref.poses[0])
    res = compile_problem(spec).solve(x_init, form.reference_params(ref)[:11])
    assert res.status is Status.MAX_ITER and not res.status.ok
