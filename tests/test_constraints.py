"""Spec-declared constraints (problems.constraints): validation, backends, closed loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import problems
from gmpc import MPC, KinematicPlant, Spec, closed_loop, metrics
from gmpc.backends import compile_ocp
from gmpc.compile import ocp_of
from gmpc.errors import ValidationError
from gmpc.lie import se2
from gmpc.references import C, circle
from gmpc.status import Status
from problems import constraints as pc

REF = circle(0.15, 0.2, 0.02, 400)
Q = REF.xytheta


def on_path(k: int, left: float) -> list[float]:
    """A point ``left`` metres left of the reference position at step k."""
    th = Q[k, 2]
    return (Q[k, :2] + left * np.array([-np.sin(th), np.cos(th)])).tolist()


# an obstacle 1.2 s ahead on the path (the reference passes 1.5 cm right of its centre)
OBST = {"kind": "obstacle", "centre": on_path(60, 0.015), "radius": 0.05, "margin": 0.005}
# one the pinned problem's horizon reaches
NEAR = {"kind": "obstacle", "centre": on_path(20, 0.035), "radius": 0.04, "margin": 0.005}
ALL = ({"kind": "rate_limit", "max_rate": [3.0, 20.0]}, {"kind": "rate_cost", "weight": [2, 1]},
       {"kind": "corridor", "half_width": 0.05, "heading": 0.6}, NEAR,
       {"kind": "cbf", "centre": on_path(10, 0.1), "radius": 0.06, "gamma": 0.4,
        "soft": {"l1": 1e4, "l2": 10.0}})


# ---------------------------------------------------------------------------- validation
@pytest.mark.parametrize("entry, field", [
    ({"kind": "obstacle", "centre": [1, 0], "radius": -0.1}, "constraints.obstacle.radius"),
    ({"kind": "obstacle", "centre": [1, 0], "radius": 0.1, "margin": -1},
     "constraints.obstacle.margin"),
    ({"kind": "rate_limit", "max_rate": [0.0, 1.0]}, "constraints.rate_limit.max_rate"),
    ({"kind": "rate_limit", "max_rate": [1.0, -2.0]}, "constraints.rate_limit.max_rate"),
    ({"kind": "corridor", "half_width": -0.01}, "constraints.corridor.half_width"),
    ({"kind": "corridor", "half_width": 0.1, "heading": -1}, "constraints.corridor.heading"),
    ({"kind": "cbf", "centre": [1, 0], "radius": 0.1, "gamma": 1.5}, "constraints.cbf.gamma"),
    ({"kind": "cbf", "centre": [1, 0], "radius": 0.1}, "constraints[0].gamma"),
    ({"kind": "wall", "x": 1}, "constraints[0].kind"),
    ({"kind": "obstacle", "centre": [1, 0], "radius": 0.1, "colour": "red"}, "constraints[0]"),
    ({"kind": "obstacle", "radius": 0.1}, "constraints[0].centre"),  # the missing key
    ({"kind": "obstacle", "centre": [1, np.nan], "radius": 0.1},
     "constraints.obstacle.centre"),
    ({"kind": "corridor", "half_width": 0.1, "soft": "yes"}, "constraints[0].soft"),
    ({"kind": "obstacle", "centre": [1, 0], "radius": 0.1, "normal": "up"},
     "constraints.obstacle.normal"),
])
def test_bad_entries_name_the_field(entry, field):
    with pytest.raises(ValidationError) as exc:
        Spec(constraints=(entry,))
    assert exc.value.field == field


def test_duplicates_and_non_lists_are_refused():
    with pytest.raises(ValidationError, match="at most one 'corridor'"):
        Spec(constraints=({"kind": "corridor", "half_width": 0.1},) * 2)
    with pytest.raises(ValidationError) as exc:
        Spec(constraints={"kind": "corridor"})  # type: ignore[arg-type]
    assert exc.value.field == "constraints"


def test_a_formulation_without_geometry_refuses_obstacles(monkeypatch):
    class Plain(problems.get("gmpc").__class__):
        name = "plain_test"
        capabilities = frozenset()

    monkeypatch.setitem(problems.base.FORMULATIONS, "plain_test", Plain())
    Spec(formulation="plain_test", constraints=({"kind": "rate_limit", "max_rate": 1.0},))
    with pytest.raises(ValidationError) as exc:
        Spec(formulation="plain_test", constraints=(OBST,))
    assert exc.value.field == "constraints[0].kind" and "plain_test" in str(exc.value)


def test_an_obstacle_over_the_start_is_refused_at_the_first_step():
    spec = Spec(constraints=({"kind": "obstacle", "centre": [0.0, 0.0], "radius": 0.05},))
    mpc = MPC(spec, REF)
    with pytest.raises(ValidationError) as exc:
        mpc(0, se2.from_xytheta(np.array([0.02, 0.0, 0.0])))
    assert exc.value.field == "constraints[0].centre"


def test_toml_and_dict_round_trip():
    spec = Spec(constraints=ALL)
    assert Spec.from_toml(spec.to_toml()) == spec
    assert Spec.from_dict(spec.to_dict()) == spec
    assert [d.kind for d in spec.constraints] == ["rate_limit", "corridor", "obstacle", "cbf"]
    assert [d.kind for d in spec.costs] == ["input_rate"]  # the old spelling, moved
    assert "constraints" not in Spec().to_dict()  # the default writes nothing new


# ---------------------------------------------------------------------------- the OCP
def test_gmpc_stays_a_qp_and_the_nmpcs_get_the_exact_constraint():
    for form, qp in (("gmpc", True), ("nmpc_euler", False), ("nmpc_lie", False)):
        ocp = ocp_of(Spec(formulation=form, constraints=ALL))
        names = ocp.term_names()
        assert {"rate_limit", "rate_cost", "corridor", "corridor_heading", "obstacle_0",
                "cbf_1"} <= set(names)
        assert (ocp.nonlinearity() is None) == qp, form


def window(spec: Spec, k: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``(x_init, params)`` of step k from 3 cm behind and 1 cm right of the path."""
    r = spec.resolved()
    form = problems.get(r.formulation)
    X = REF.poses[k] @ se2.from_xytheta(np.array([-0.03, -0.01, 0.05]))
    params = form.stage_params(r, REF)[k:k + r.horizon + 1]
    return form.initial_state(X, REF.poses[k]), params


PINNED = Spec(horizon=15, constraints=ALL)
U_PREV = np.array([0.15, 0.2])


@pytest.fixture(scope="module")
def pinned_solutions():
    x0, params = window(PINNED)
    ocp = ocp_of(PINNED)
    out = {}
    for key, (be, solver, tr) in {"condensed": ("casadi", "daqp", "condensed"),
                                  "multiple": ("casadi", "piqp", "multiple"),
                                  "cvxpy": ("cvxpy", "clarabel", None),
                                  "rti": ("casadi", "rti", None)}.items():
        res = compile_ocp(ocp, be, solver, {}, tr).solve(x0, params, None, U_PREV)
        assert res.status.ok, (key, res.status, res.native_status)
        out[key] = res
    return out


@pytest.mark.parametrize("key", ["multiple", "cvxpy", "rti"])
def test_backends_agree_on_a_pinned_problem(pinned_solutions, key):
    ref = pinned_solutions["condensed"].u
    assert np.max(np.abs(pinned_solutions[key].u - ref)) < 1e-6
    # the constraints are active: without them the plan differs by much more
    x0, params = window(PINNED)
    free = compile_ocp(ocp_of(dataclasses.replace(PINNED, constraints=())), "casadi", "daqp",
                       {}, "condensed").solve(x0, params[:, :5], None, U_PREV)
    assert np.max(np.abs(free.u - ref)) > 1e-3


def test_the_pinned_solution_satisfies_its_constraints(pinned_solutions):
    res = pinned_solutions["condensed"]
    du = np.diff(np.vstack([U_PREV, res.u]), axis=0) / 0.02
    assert np.all(np.abs(du) <= np.array([3.0, 20.0]) + 1e-6)
    assert np.all(np.abs(res.x[1:, 2]) <= 0.6 + 1e-6)  # corridor heading (ψ_θ, exact)
    assert np.all(res.slack["cbf_1"] >= -1e-9)


def test_the_fused_step_equals_the_step_by_step_path():
    poses = [REF.poses[k] @ se2.from_xytheta(np.array([-0.02, -0.01, 0.05])) for k in range(4)]
    plans = []
    for fused in (True, False):
        mpc = MPC(PINNED, REF, fused=fused)
        assert mpc.fused == fused
        plans.append(np.array([mpc(k, X) for k, X in enumerate(poses)]))
    assert np.max(np.abs(plans[0] - plans[1])) < 1e-6


def test_linearization_points_follow_the_previous_plan():
    r = PINNED.resolved()
    upd = problems.get("gmpc").param_update(r)
    assert upd is not None
    _, params = window(PINNED)
    x_pred = np.arange(3.0 * (r.horizon + 1)).reshape(-1, 3)
    out = upd(params, x_pred)
    assert np.array_equal(out[:-1, upd.cols], x_pred[1:])
    assert np.array_equal(out[-1, upd.cols], x_pred[-1])
    assert upd.next_cols is not None
    assert np.array_equal(out[:-1, upd.next_cols], out[1:, upd.cols])
    assert np.array_equal(upd(params, None)[:, upd.cols], np.zeros((r.horizon + 1, 3)))
    assert problems.get("nmpc_euler").param_update(
        Spec(formulation="nmpc_euler", constraints=ALL).resolved()) is None


def test_the_position_linearization_bound_holds():
    rng = np.random.default_rng(3)
    for _ in range(300):
        bar = rng.uniform([-0.2, -0.2, -1.0], [0.2, 0.2, 1.0])
        psi = bar + rng.normal(0, [0.05, 0.05, 0.3])
        t = se2.exp(psi)[:2, 2]
        h, J = 1e-6, np.zeros((2, 3))
        for i in range(3):
            e = np.zeros(3)
            e[i] = h
            J[:, i] = (se2.exp(bar + e)[:2, 2] - se2.exp(bar - e)[:2, 2]) / (2 * h)
        err = np.linalg.norm(t - se2.exp(bar)[:2, 2] - J @ (psi - bar))
        assert err <= pc.position_linearization_bound(psi, bar) + 1e-9


# ---------------------------------------------------------------------------- closed loop
def run(spec: Spec, steps: int = 150, start=(-0.02, -0.02, 0.0)):
    mpc = MPC(spec, REF)
    return closed_loop(mpc, KinematicPlant("turtlebot3"), REF, steps=steps, start=start)


@pytest.mark.parametrize("backend, solver, transcription, fused", [
    ("casadi", "daqp", "condensed", True), ("casadi", "daqp", "condensed", False),
    ("casadi", "piqp", "multiple", False), ("cvxpy", "clarabel", None, False)])
def test_rate_limit_and_heading_corridor_hold_in_closed_loop(backend, solver, transcription,
                                                            fused):
    cons = ({"kind": "rate_limit", "max_rate": [0.8, 6.0]},
            {"kind": "corridor", "half_width": 0.1, "heading": 0.15})
    spec = Spec(backend=backend, solver=solver, transcription=transcription, constraints=cons)
    mpc = MPC(spec, REF, fused=fused)
    rec = closed_loop(mpc, KinematicPlant("turtlebot3"), REF, start=(-0.02, -0.02, 0.1))
    assert rec.failures == 0
    du = np.abs(np.diff(np.vstack([np.zeros(2), rec.u]), axis=0)) / REF.dt
    assert np.all(du <= np.array([0.8, 6.0]) + 1e-6)
    assert np.max(du[:, 0]) > 0.8 - 1e-6  # the limit is active (the start is from rest)
    assert np.all(rec.e_R[1:] <= 0.15 + 1e-6)
    assert rec.summary()["e_p_ss"] < 1e-3


@pytest.mark.parametrize("formulation, extra", [
    ("gmpc", {}), ("gmpc", {"horizon": 10}),
    ("nmpc_euler", {"integrator": "zoh", "Q": (200.0, 200.0, 20.0)}),
    ("nmpc_lie", {"solver": "ipopt"})])
def test_an_obstacle_on_the_path_is_avoided(formulation, extra):
    extra = {"horizon": 20, **extra}
    spec = Spec(formulation=formulation, constraints=(OBST,), **extra)
    rec = run(spec, steps=120)
    ob = pc.parse([OBST])[0]
    cl = metrics.clearance(rec.pose[:, :2], rec.t, [ob.centre], [ob.velocity], [ob.radius])
    assert cl.min() >= 0.0  # no collision in the plant
    free = run(dataclasses.replace(spec, constraints=()), steps=120)
    cl_free = metrics.clearance(free.pose[:, :2], free.t, [ob.centre], [ob.velocity],
                                [ob.radius])
    assert cl_free.min() < 0.0  # unconstrained, the robot drives through it


def test_exact_hard_obstacle_holds_to_solver_tolerance():
    """Euler NMPC with exact arcs: the prediction is the plant, so the constraint holds."""
    spec = Spec(formulation="nmpc_euler", integrator="zoh", horizon=20,
                Q=(200.0, 200.0, 20.0), constraints=(OBST,), solver_options={
                    "ipopt": {"bound_relax_factor": 0.0, "tol": 1e-10}})
    rec = run(spec, steps=100)
    ob = pc.parse([OBST])[0]
    cl = metrics.clearance(rec.pose[:, :2], rec.t, [ob.centre], [ob.velocity], [ob.keep_out])
    ok = rec.fallback == ""
    assert ok.all()
    assert cl.min() >= -1e-6
    assert cl.min() < 1e-3  # active


def test_infeasible_hard_is_reported_and_falls_back_and_soft_never_fails():
    # a 0.1 mm, 1 mrad corridor from 3 mm left of the path: within one step's reach (4.4
    # mm; a start farther out, or a zero-width corridor, is refused), but the unicycle
    # cannot move sideways without turning
    hard = Spec(constraints=({"kind": "corridor", "half_width": 1e-4, "heading": 1e-3},))
    rec = run(hard, steps=20, start=(*on_path(0, 0.003), float(Q[0, 2])))
    assert rec.failures == 20
    assert set(rec.status) <= {Status.INFEASIBLE.value, Status.ERROR.value}
    assert set(rec.fallback) <= {"shifted", "reference"}
    soft = Spec(constraints=({"kind": "corridor", "half_width": 0.0, "heading": 0.0,
                              "soft": True},))
    mpc = MPC(soft, REF)
    rec = closed_loop(mpc, KinematicPlant("turtlebot3"), REF, steps=20,
                      start=(-0.02, -0.05, 0.2))
    assert rec.failures == 0
    assert mpc.last_result is not None
    slack = mpc.last_result.slack["corridor"]
    assert slack.max() > 1e-4 and np.all(slack >= -1e-9)


# ---------------------------------------------------------------------------- records
def test_records_and_the_plant_report_clearance_and_constraint_metrics(tmp_path):
    cons = ({"kind": "rate_limit", "max_rate": [5.0, 60.0]}, OBST,
            {"kind": "corridor", "half_width": 0.0, "soft": {"l1": 1e3}})
    spec = Spec(horizon=20, constraints=cons)
    plant = KinematicPlant("turtlebot3", obstacles=spec.constraints)
    mpc = MPC(spec, REF)
    rec = closed_loop(mpc, plant, REF, steps=120, start=(-0.02, -0.02, 0.0))
    ob = pc.parse([OBST])[0]
    # the plant's clearance at the end equals the metric on the final pose
    final = metrics.clearance([rec.meta["final_pose"][:2]], [120 * REF.dt], [ob.centre],
                              [ob.velocity], [ob.radius])[0]
    assert np.allclose(plant.clearance, final, atol=1e-12)
    s = rec.summary()
    cl = rec.to_frame()["clearance_0"].to_numpy()
    assert s["clearance_min"] == pytest.approx(cl.min()) and s["clearance_min"] >= 0
    assert s["collision_steps"] == 0
    assert 0 < s["rate_limit_active_fraction"] < 1
    # a solved step respects the rate limit from the last applied input; only fallbacks
    # (infeasible steps: the rate limit and the obstacle conflict) may exceed it
    rep = rec.constraint_report()
    assert rep is not None
    solved = rec.fallback == ""
    assert rep["rate_violation"][solved].max() <= 1e-6
    assert s["rate_limit_violation_max"] == rep["rate_violation"].max()
    # the zero-width soft corridor is violated: reported, with its slack
    assert s["constraint_violation_count"] > 0 and s["constraint_violation_max"] > 1e-3
    assert s["slack_max"] > 1e-3
    back = type(rec).load(rec.save(tmp_path / "run"))
    assert np.array_equal(back.slack, rec.slack, equal_nan=True)
    assert back.summary()["clearance_min"] == s["clearance_min"]


# ---------------------------------------------------------------------------- pinned NLPs
# the exact distance constraint of both NMPCs, one pinned window, solved by every NLP path
NLP_OBST = {"kind": "obstacle", "centre": on_path(12, 0.03), "radius": 0.04, "margin": 0.005}
NLP_CONS = ({"kind": "rate_limit", "max_rate": [3.0, 20.0]},
            {"kind": "corridor", "half_width": 0.05}, NLP_OBST)


# CasADi's sqpmethod (qpOASES or PIQP) does not converge on the Lie NMPC's pinned window
# (measured: max_iter, or "search direction too small" 8.6e-6 from IPOPT's own solution),
# so it is pinned on the Euler NMPC only; IPOPT and the iterated RTI agree on both.
@pytest.mark.parametrize("formulation, extra, solvers", [
    ("nmpc_lie", {}, ("ipopt", "rti")),
    ("nmpc_euler", {"integrator": "zoh", "Q": (200.0, 200.0, 20.0)},
     ("ipopt", "sqpmethod", "rti"))])
def test_nlp_paths_agree_on_a_pinned_exact_obstacle_problem(formulation, extra, solvers):
    spec = Spec(formulation=formulation, horizon=15, constraints=NLP_CONS, **extra)
    x0, params = window(spec)
    ocp = ocp_of(spec)
    tight = {"ipopt": {"tol": 1e-12, "acceptable_tol": 1e-12, "bound_relax_factor": 0.0,
                       "constr_viol_tol": 1e-12}}
    options = {"ipopt": tight, "sqpmethod": {"max_iter": 200, "tol_pr": 1e-12,
                                             "tol_du": 1e-12},
               "rti": {"iterations": 60, "cold_iterations": 60}}  # RTI iterated to the end
    runs = {key: compile_ocp(ocp, "casadi", key, options[key],
                             None if key == "rti" else "multiple") for key in solvers}
    # every solver starts from the unconstrained plan (which crosses the keep-out)
    free = compile_ocp(ocp_of(dataclasses.replace(spec, constraints=())), "casadi", "ipopt",
                       tight, "multiple").solve(x0, params[:, :5], None, U_PREV)
    guess = dataclasses.replace(free, warm={})  # primal only
    sols = {}
    for key, prob in runs.items():
        res = prob.solve(x0, params, guess, U_PREV)
        assert res.status.ok, (key, res.status, res.native_status)
        sols[key] = res
    ref = sols["ipopt"]
    for key in solvers[1:]:
        assert np.max(np.abs(sols[key].u - ref.u)) < 1e-6, key
        assert np.max(np.abs(sols[key].x - ref.x)) < 1e-6, key
    # the exact constraint holds at every stage 1..N and is active (distance = keep-out)
    ob = pc.parse([NLP_OBST])[0]
    if formulation == "nmpc_lie":  # ψ: p = p_d + R_d t(ψ)
        pos = np.array([(REF.poses[k] @ se2.exp(x))[:2, 2] for k, x in enumerate(ref.x)])
    else:  # world (x, y, θ)
        pos = ref.x[:, :2]
    dist = np.linalg.norm(pos[1:] - np.asarray(ob.centre), axis=1)
    assert dist.min() >= ob.keep_out - 1e-7
    assert dist.min() <= ob.keep_out + 1e-6
    assert np.max(np.abs(free.u - ref.u)) > 1e-3


def test_the_linearization_points_are_the_exact_and_the_model_rollouts_of_the_guess():
    r = PINNED.resolved()
    upd = problems.get("gmpc").param_update(r)
    assert upd is not None and upd.rollout is not None
    x0, params = window(PINNED)
    rng = np.random.default_rng(1)
    guess = REF.u_d[:r.horizon] + rng.normal(0, [0.05, 0.8], (r.horizon, 2))
    X = REF.poses[0] @ se2.exp(x0)
    out = upd(params, None, (X, np.linalg.inv(REF.poses[0]), np.zeros(0)), guess)
    exact, lin = [x0], [x0]
    model = problems.get("gmpc").model(r).functions()["f"]
    for k in range(r.horizon):
        zeta = params[k, :3]
        step = se2.exp(-zeta * r.dt) @ se2.exp(exact[-1]) @ se2.exp(C @ guess[k] * r.dt)
        exact.append(se2.log(step))
        lin.append(np.asarray(model(lin[-1], guess[k], params[k, :5])).ravel())
    assert np.allclose(out[:, upd.cols], exact, atol=1e-12)
    assert np.allclose(out[:, upd.lin_cols], lin, atol=1e-12)
    # the model drifts from the exact rollout: the correction is not zero
    assert np.max(np.abs(np.array(exact) - np.array(lin))) > 1e-4


# ---------------------------------------------------------------------------- detours
def test_detour_targets_pass_on_the_side_away_from_the_centre():
    q = np.column_stack([np.linspace(0, 1, 101), np.zeros(101), np.zeros(101)])
    for offset, side in ((0.015, 1.0), (-0.02, -1.0)):
        sb = pc.detour_targets(q, np.tile([0.5, offset], (101, 1)), 0.045, 0.005, 0.2)
        assert sb[50, 0] == side
        # at the closest approach the target is radius + 2 margin from the centre
        assert sb[50, 1] == pytest.approx(offset - side * 0.05)
        assert np.allclose(sb[46:55, 1], sb[50, 1])  # flat within keep-out (4.5 cm) of it
        ramp = sb[54:75, 1]  # then ramped out over 0.2 m of path
        assert np.all(side * np.diff(ramp) > 0)
        assert np.all(sb[:26] == 0) and np.all(sb[75:] == 0)  # void from 0.245 m on
    far = pc.detour_targets(q, np.tile([0.5, 0.2], (101, 1)), 0.045, 0.005, 0.2)
    assert np.all(far == 0)  # the reference does not pass near it: no detour


def test_a_detour_is_a_soft_term_of_gmpc_only_and_validated():
    ob = {**OBST, "detour": 0.2}
    names = ocp_of(Spec(horizon=10, constraints=(ob,))).term_names()
    assert "detour_0" in names and ocp_of(Spec(horizon=10, constraints=(ob,))).is_qp
    # an NMPC's obstacles are exact: a half-plane option is refused, not ignored (#25)
    for form in ("nmpc_euler", "nmpc_lie"):
        for key, value in (("detour", 0.2), ("normal", "reference")):
            with pytest.raises(ValidationError) as exc:
                Spec(formulation=form, horizon=10, constraints=({**OBST, key: value},))
            assert exc.value.field == f"constraints[0].{key}"
            assert form in str(exc.value) and "centre, radius" in str(exc.value)
    # the default values are what every formulation takes
    Spec(formulation="nmpc_euler", constraints=({**OBST, "normal": "prediction"},))
    spec = Spec(constraints=(ob, OBST))
    assert Spec.from_toml(spec.to_toml()) == spec
    assert "detour" not in pc.to_dicts(pc.parse([OBST]))[0]
    with pytest.raises(ValidationError) as exc:
        Spec(constraints=({**OBST, "detour": 0.0},))
    assert exc.value.field == "constraints.obstacle.detour"
