"""Each fast path equals its reference path (issue 6): inputs to 1e-6, same trajectories."""

from __future__ import annotations

import numpy as np
import pytest

import problems
from gmpc import MPC, KinematicPlant, Spec, closed_loop
from gmpc.backends import compile_problem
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
