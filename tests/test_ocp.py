"""The OCP object: every cost term and constraint on every backend that accepts it."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import problems
from gmpc import MPC, Spec
from gmpc.backends import compile_ocp
from gmpc.backends.casadi_backend import STRUCTURED
from gmpc.backends.registry import CASADI_QP_SOLVERS, CVXPY_SOLVERS
from gmpc.compile import ocp_of
from gmpc.errors import NotConvexError, ValidationError
from gmpc.lie import se2
from gmpc.ocp import (
    OCP,
    InputRateConstraint,
    InputRateCost,
    PathConstraint,
    Soft,
    StageCost,
    StageModel,
    TerminalConstraint,
)
from gmpc.references import circle
from gmpc.status import Status

REF = circle(0.15, 0.2, 0.02, 200)
SPEC = Spec().resolved()
FORM = problems.get("gmpc")
BASE = ocp_of(SPEC)
M = BASE.model
N = SPEC.horizon
OFFSET = (-0.04, -0.03, 0.1)
U_PREV = np.array([0.05, 0.0])

TERMS = {
    "rate_cost": InputRateCost(weight=[50.0, 5.0]),
    "cross_cost": StageCost("cross", M.x[2] + 0.05 * M.u[1], 5000.0),
    "state_path_hard": PathConstraint("heading", M.x[2], lb=-0.05, ub=0.05,
                                      stages=tuple(range(3, N + 1))),
    "state_path_soft": PathConstraint("lateral", M.x[1], lb=-0.01, ub=0.01,
                                      soft=Soft(l1=1e3, l2=10.0)),
    "input_path_hard": PathConstraint("speed_sum", M.u[0] + 0.05 * M.u[1], lb=-np.inf,
                                      ub=0.17),
    "terminal_hard": TerminalConstraint("terminal_lateral", M.x[1], lb=-0.024, ub=0.024),
    "rate_limit_hard": InputRateConstraint(max_rate=[1.0, 5.0]),
    "rate_limit_soft": InputRateConstraint(max_rate=[0.5, 2.0], soft=Soft(l1=1e4)),
}


def data(ocp: OCP):
    X = REF.poses[0] @ se2.from_xytheta(np.array(OFFSET))
    x_init = FORM.initial_state(X, REF.poses[0])
    params = FORM.reference_params(REF)[:N + 1]
    return x_init, params


CASADI = ([(s, "condensed") for s in CASADI_QP_SOLVERS if s not in STRUCTURED]
          + [(s, "multiple") for s in ("piqp", "qpoases", "osqp", "daqp")]
          + [(s, "multiple") for s in ("ipopt", "sqpmethod")])
COMBOS = [("casadi", s, t) for s, t in CASADI] + [("cvxpy", s, None)
                                                   for s in CVXPY_SOLVERS if s != "scs"]


#: Options that make a solver meet 1e-6 here: IPOPT relaxes bounds by 1e-8 (relative) by
#: default, which moves this ill-conditioned solution by 2e-5; OSQP's ADMM needs more
#: iterations on the multiple-shooting rate limits.
OPTIONS = {("casadi", "ipopt"): {"ipopt": {"bound_relax_factor": 0.0}},
           ("casadi", "osqp"): {"osqp": {"max_iter": 200000}}}


def solve(ocp: OCP, backend: str, solver: str, transcription: str | None):
    x_init, params = data(ocp)
    P = compile_ocp(ocp, backend, solver, OPTIONS.get((backend, solver), {}), transcription)
    return P.solve(x_init, params, None, U_PREV)


@pytest.fixture(scope="module")
def reference_solutions():
    out = {name: solve(BASE.add(t), "casadi", "daqp", "condensed")
           for name, t in TERMS.items()}
    for name, res in out.items():
        assert res.status.ok, (name, res.native_status)
    return out


def test_each_term_changes_the_solution(reference_solutions):
    plain = solve(BASE, "casadi", "daqp", "condensed")
    for name, res in reference_solutions.items():
        assert res.status.ok, name
        assert np.max(np.abs(res.u - plain.u)) > 1e-4, f"{name} is not active in the test"


@pytest.mark.parametrize("term", list(TERMS))
@pytest.mark.parametrize("backend, solver, transcription", COMBOS,
                         ids=[f"{b}-{s}-{t}" for b, s, t in COMBOS])
def test_every_term_on_every_backend_agrees(term, backend, solver, transcription,
                                            reference_solutions):
    ref = reference_solutions[term]
    res = solve(BASE.add(TERMS[term]), backend, solver, transcription)
    assert res.status.ok, (res.status, res.native_status)
    np.testing.assert_allclose(res.u, ref.u, atol=1e-6)
    np.testing.assert_allclose(res.x, ref.x, atol=1e-6)
    if isinstance(TERMS[term], (PathConstraint, InputRateConstraint)) and TERMS[term].soft:
        np.testing.assert_allclose(res.slack[TERMS[term].name], ref.slack[TERMS[term].name],
                                   atol=1e-6)


def test_constraints_hold_and_soft_ones_report_their_violation(reference_solutions):
    res = reference_solutions["state_path_hard"]
    assert np.all(np.abs(res.x[3:, 2]) <= 0.05 + 1e-9)
    res = reference_solutions["terminal_hard"]
    assert abs(res.x[-1, 1]) <= 0.024 + 1e-9
    res = reference_solutions["rate_limit_hard"]
    du = np.diff(np.vstack([U_PREV, res.u]), axis=0)
    assert np.all(np.abs(du) <= np.array([1.0, 5.0]) * SPEC.dt + 1e-9)
    res = reference_solutions["input_path_hard"]
    assert np.all(res.u[:, 0] + 0.05 * res.u[:, 1] <= 0.17 + 1e-9)
    # the lateral band is infeasible from a 3 cm offset (psi_y is not driven by u at
    # stage 1): the soft constraint solves and its slack is the violation
    res = reference_solutions["state_path_soft"]
    s = res.slack["lateral"]
    assert s.shape == (N,) and s.max() > 1e-3
    np.testing.assert_allclose(s, np.maximum(np.abs(res.x[1:, 1]) - 0.01, 0.0), atol=1e-7)


def test_hard_infeasible_is_reported_and_soft_never_fails():
    hard = BASE.add(PathConstraint("lateral", M.x[1], lb=-0.01, ub=0.01))
    res = solve(hard, "casadi", "daqp", "condensed")
    assert not res.status.ok
    assert res.status in (Status.INFEASIBLE, Status.ERROR, Status.NUMERICAL_ERROR)
    soft = BASE.add(PathConstraint("lateral", M.x[1], lb=-0.01, ub=0.01, soft=Soft()))
    for backend, solver, t in COMBOS:
        assert solve(soft, backend, solver, t).status.ok, (backend, solver)


def test_exact_l1_penalty_leaves_feasible_constraints_untouched():
    # a band the hard problem meets: the soft version has zero slack and the same plan
    hard = BASE.add(PathConstraint("lateral", M.x[1], lb=-0.05, ub=0.05))
    soft = BASE.add(PathConstraint("lateral", M.x[1], lb=-0.05, ub=0.05, soft=Soft()))
    a = solve(hard, "casadi", "daqp", "condensed")
    b = solve(soft, "casadi", "daqp", "condensed")
    np.testing.assert_allclose(a.u, b.u, atol=1e-9)
    assert np.max(b.slack["lateral"]) < 1e-9


def test_the_fused_step_takes_every_term():
    for name, t in TERMS.items():
        ocp = BASE.add(t)
        a, b = MPC(SPEC, REF, ocp=ocp), MPC(SPEC, REF, ocp=ocp, fused=False)
        c = MPC(Spec(backend="cvxpy"), REF, ocp=ocp)
        assert a.fused and not b.fused
        pose = REF.poses[0] @ se2.from_xytheta(np.array(OFFSET))
        for k in range(5):  # u_prev is the last applied input after step 0
            ua, ub, uc = a(k, pose), b(k, pose), c(k, pose)
            np.testing.assert_allclose(ua, ub, atol=1e-9, err_msg=name)
            np.testing.assert_allclose(ua, uc, atol=1e-6, err_msg=name)
            pose = pose @ se2.exp(np.array([ua[0], 0.0, ua[1]]) * SPEC.dt)
        ra = a.last_result
        assert ra is not None and set(ra.slack) == set(b.last_result.slack)


@pytest.mark.parametrize("solver", STRUCTURED)
def test_structure_exploiting_solvers_refuse_coupling_terms_by_name(solver):
    spec = Spec(solver=solver) if solver == "hpipm" else Spec(formulation="nmpc_lie",
                                                              solver=solver)
    base = ocp_of(spec)
    with pytest.raises(NotConvexError, match=f"'rate_limit_hard'.*{solver}|{solver}.*"
                                             "'input_rate_limit'"):
        compile_ocp(base.add(TERMS["rate_limit_hard"]), "casadi", solver)
    ocp = base.add(PathConstraint("band", base.model.x[1], -1.0, 1.0))
    with pytest.raises(NotConvexError, match="'band'.*backend 'cvxpy'"):
        compile_ocp(ocp, "casadi", solver)


def test_a_nonlinear_constraint_makes_an_nlp():
    ocp = BASE.add(PathConstraint("circle", M.x[0] ** 2 + M.x[1] ** 2, lb=0.0, ub=0.01))
    assert ocp.nonlinearity() == "constraint 'circle' is not affine in (x, u)"
    with pytest.raises(NotConvexError, match="'daqp' is a QP solver.*'circle' is not affine"):
        compile_ocp(ocp, "casadi", "daqp")
    with pytest.raises(NotConvexError, match="cvxpy accepts convex QPs only.*'circle'"):
        compile_ocp(ocp, "cvxpy", "clarabel")
    res = solve(ocp, "casadi", "ipopt", "multiple")
    assert res.status.ok and np.all(np.sum(res.x[1:, :2] ** 2, axis=1) <= 0.01 + 1e-8)


def test_bad_terms_name_the_field():
    with pytest.raises(ValidationError, match="cross.*positive semidefinite"):
        StageCost("cross", M.x[0], -1.0)
    with pytest.raises(ValidationError, match="soft.l1"):
        Soft(l1=-1.0)
    with pytest.raises(ValidationError, match="rate.max_rate"):
        BASE.add(InputRateConstraint(max_rate=[0.0, 1.0], name="rate"))
    with pytest.raises(ValidationError, match="band.stages"):
        BASE.add(PathConstraint("band", M.x[1], -1, 1, stages=(0, N + 1)))
    with pytest.raises(ValidationError, match="band.*lower bound"):
        BASE.add(PathConstraint("band", M.x[1], 1, -1))
    stray = ca.SX.sym("z")
    with pytest.raises(ValidationError, match="band.*symbols \\['z'\\]"):
        BASE.add(PathConstraint("band", M.x[1] + stray, -1, 1))
    with pytest.raises(ValidationError, match="duplicate term names \\['state'\\]"):
        BASE.add(StageCost("state", M.x, 1.0))
    with pytest.raises(ValidationError, match="no u at the terminal"):
        BASE.add(TerminalConstraint("t", M.u[0], -1, 1))


# ------------------------------------------------------------------ property test
@st.composite
def random_ocps(draw):
    rng = np.random.default_rng(draw(st.integers(0, 2**31)))
    nx, nu = draw(st.integers(1, 3)), draw(st.integers(1, 2))
    horizon = draw(st.integers(1, 7))
    x, u, p = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", 1)
    A = np.eye(nx) + 0.2 * rng.standard_normal((nx, nx))
    B = rng.standard_normal((nx, nu))
    f = ca.mtimes(A, x) + ca.mtimes(B, u) + p[0] * 0.1 * rng.standard_normal(nx)
    model = StageModel(x=x, u=u, p=p, f=f, r_x=x - p[0], r_u=u,
                       state_names=tuple(f"x{i}" for i in range(nx)), param_names=("p",))
    Q = np.diag(rng.uniform(0.1, 10, nx))
    R = np.diag(rng.uniform(0.1, 10, nu))
    box = rng.uniform(0.5, 3.0, nu)
    ocp = OCP.tracking(model, horizon, 0.1, Q, R, 5 * Q, -box, box)
    x0 = rng.uniform(-1, 1, nx)
    params = rng.uniform(-1, 1, (horizon + 1, 1))
    # constraints met by the zero-input trajectory with a margin: feasible by design
    F = ca.Function("f", [x, u, p], [f])
    xs = [x0]
    for k in range(horizon):
        xs.append(np.asarray(F(xs[k], np.zeros(nu), params[k])).ravel())
    terms = []
    for i in range(draw(st.integers(0, 3))):
        G = rng.standard_normal((2, nx))
        H = rng.standard_normal((2, nu)) * draw(st.sampled_from([0.0, 1.0]))
        expr = ca.mtimes(G, x) + ca.mtimes(H, u)
        soft = Soft(l1=100.0, l2=1.0) if rng.random() < 0.3 else None
        if H.any():  # on every input stage: bounds around the zero-input trajectory
            stages = tuple(range(horizon))
            vals = np.array([G @ xs[k] for k in stages])
            lo, hi = vals.min(0), vals.max(0)
        else:  # one state stage
            k = int(rng.integers(1, horizon + 1))
            stages = (k,)
            lo = hi = G @ xs[k]
        lo, hi = lo - rng.uniform(0.05, 0.5, 2), hi + rng.uniform(0.05, 0.5, 2)
        terms.append(PathConstraint(f"g{i}", expr, lo, hi, stages=stages, soft=soft))
    if draw(st.booleans()):
        terms.append(InputRateCost(weight=rng.uniform(0.1, 5, nu)))
    return ocp.add(*terms), x0, params


@settings(max_examples=40, deadline=None)
@given(random_ocps())
def test_condensed_and_multiple_shooting_agree_on_random_ocps(case):
    ocp, x0, params = case
    u_prev = np.linspace(-0.3, 0.3, ocp.model.nu)
    a = compile_ocp(ocp, "casadi", "daqp", transcription="condensed").solve(
        x0, params, None, u_prev)
    b = compile_ocp(ocp, "casadi", "piqp", transcription="multiple").solve(
        x0, params, None, u_prev)
    assert a.status.ok and b.status.ok, (a.native_status, b.native_status)
    np.testing.assert_allclose(a.u, b.u, atol=1e-6)
    np.testing.assert_allclose(a.x, b.x, atol=1e-6)
    assert abs(a.cost - b.cost) <= 1e-6 * max(1.0, abs(a.cost))


def test_soft_constraints_in_closed_loop_agree_across_transcriptions():
    # 300 steps from outside a soft heading band, Δω cost: DAQP on the condensed QP (its
    # slacks regularized for a well-conditioned dual) against PIQP on multiple shooting
    from gmpc import KinematicPlant, closed_loop

    ref = circle(0.15, 0.2, 0.02, 300)
    ocp = BASE.add(InputRateCost(weight=[0.0, 20.0]),
                   PathConstraint("heading_band", M.x[2], lb=-0.1, ub=0.1, soft=Soft()))
    start = (-0.05, -0.05, -0.4)
    a = closed_loop(MPC(SPEC, ref, ocp=ocp), KinematicPlant("turtlebot3"), ref, start=start)
    b = closed_loop(MPC(Spec(solver="piqp", transcription="multiple"), ref, ocp=ocp),
                    KinematicPlant("turtlebot3"), ref, start=start)
    assert a.failures == 0 and b.failures == 0
    np.testing.assert_allclose(a.u, b.u, atol=1e-6)
