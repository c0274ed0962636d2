"""The NMPCs' exact obstacle constraint under a real-time iteration (Gauss–Newton steps).

The Euler NMPC (its state the world pose) by RTI and SQP-RTI on the same experiment: with
the shell alone its plan stalled in front of the first obstacle (the experiment's weights,
heading 20: RTI 629 infeasible steps and −33 mm clearance, SQP-RTI −33 mm); the
line-of-travel band (:data:`problems.constraints.LINE_OF_TRAVEL_BAND`) passes.

Regression for the Lie NMPC by the fused RTI (and SQP-RTI) on the obstacles experiment
(Fig. 6 circle, two obstacles on the path, rate limits and a corridor, N = 30): with the
tangent half-plane of the smooth distance constraint the plan stopped in front of the
first obstacle and the robot fell 0.50 m behind the reference (0.43 m by SQP-RTI) before
it got round; IPOPT stays within 5 cm after the start.
:func:`problems.constraints._exact_obstacle` gives a real-time iteration the same feasible
set written so that its step from a guess inside the keep-out steers round the obstacle.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import problems
from gmpc import MPC, Spec, closed_loop
from gmpc.lie import se2
from gmpc.plants.kinematic import KinematicPlant
from gmpc.references import butterfly, circle
from gmpc.testing import CHAOS_OFFSETS, perturbed_starts
from problems import constraints as pc

REF = circle(0.15, 0.2, 0.02, 1000)
START = (-0.06, -0.06, 0.0)
# the obstacles experiment (experiments/obstacles.toml)
OBSTACLES = ({"kind": "obstacle", "centre": [0.6185, 0.3529], "radius": 0.04, "margin": 0.005},
             {"kind": "obstacle", "centre": [0.4965, 1.292], "radius": 0.04, "margin": 0.005})
CONSTRAINTS = ({"kind": "rate_limit", "max_rate": [5.0, 30.0]},
               {"kind": "corridor", "half_width": 0.15}, *OBSTACLES)


def _back(rec) -> float:
    """The time (s) from which ``e_p`` stays below 1 cm (inf: not by the end)."""
    off = np.where(rec.e_p >= 0.01)[0]
    if off.size == 0:
        return float(rec.t[0])
    return float(rec.t[off.max() + 1]) if off.max() + 1 < rec.t.size else float("inf")


def _run(solver: str, start=START):
    spec = Spec(formulation="nmpc_lie", solver=solver, horizon=30, constraints=CONSTRAINTS,
                robot="turtlebot3")
    plant = KinematicPlant("turtlebot3", obstacles=spec.constraints)
    return closed_loop(MPC(spec, REF), plant, REF, start=start)


# solver: (largest e_p after the first second (m), e_p below 1 cm for good from (s), RMSE (m))
# over every start of CHAOS_OFFSETS. Measured: RTI 3.55 cm, 14.36 s, 0.0182 and SQP-RTI
# (eigen-clipped Hessian, the formulation's default) 3.67 cm, 14.12 s, 0.0179 from every
# start; IPOPT 4.8 cm, 14.06 s, 0.019. SQP-RTI with the unmodified (indefinite) Hessian
# gave 0.254 / 0.259 / 0.180 / 0.308 / 0.570 m from the five starts: PIQP is a convex
# solver. With the smooth ‖p - c‖² ≥ (r + m)² 0.50 m and 0.43 m, RMSE 0.19 and 0.16.
BOUNDS = {"rti": (0.04, 14.5, 0.02), "sqp_rti": (0.045, 14.5, 0.02)}


@pytest.mark.parametrize("offset", CHAOS_OFFSETS)
@pytest.mark.parametrize("solver", ["rti", "sqp_rti"])
def test_the_lie_nmpc_by_a_real_time_iteration_passes_the_obstacles_and_returns(solver,
                                                                               offset):
    rec = _run(solver, perturbed_starts(START, (offset,))[0])
    s = rec.summary()
    assert s["failures"] == 0
    # no collision in the plant, the keep-out (radius + margin) held to 1e-6
    assert s["clearance_min"] >= 0.005 - 1e-6
    assert s["constraint_violation_max"] <= 1e-6
    # back on the reference after the initial error (8.5 cm)
    e_max, back, rmse = BOUNDS[solver]
    assert rec.e_p[rec.t >= 1.0].max() < e_max
    assert _back(rec) <= back
    assert s["e_p_rmse"] < rmse


def test_the_lie_sqp_rti_with_the_exact_hessian_is_chaotic_and_the_default_is_not():
    # the cause of the spread: the unmodified Hessian of the Lagrangian is indefinite on
    # this problem, and a convex QP solver's answer to it follows the rounding
    spec = Spec(formulation="nmpc_lie", solver="sqp_rti", horizon=30,
                constraints=CONSTRAINTS).resolved()
    assert spec.solver_options["convexify_strategy"] == "eigen-clip"
    exact = Spec(formulation="nmpc_lie", solver="sqp_rti", horizon=30, constraints=CONSTRAINTS,
                 solver_options={"convexify_strategy": "none"})
    plant = KinematicPlant("turtlebot3", obstacles=exact.constraints)
    worst = max(closed_loop(MPC(exact, REF), plant, REF, start=st, steps=400).e_p[50:].max()
                for st in perturbed_starts(START))
    assert worst > 0.1  # measured 0.57 m (the robot stalls behind the first obstacle)


def test_the_rti_on_the_butterfly_obstacles_has_no_failed_step():
    ref = butterfly(0.2, 0.02, 2500, 50.0)
    obstacles = tuple({"kind": "obstacle", "centre": c, "radius": 0.04, "margin": 0.005}
                      for c in ([0.129, 0.0863], [0.1451, -0.0605]))
    spec = Spec(formulation="nmpc_lie", solver="rti", horizon=30,
                constraints=(*CONSTRAINTS[:2], *obstacles))
    rec = closed_loop(MPC(spec, ref), KinematicPlant("turtlebot3", obstacles=obstacles), ref,
                      start=ref.xytheta[0])
    s = rec.summary()
    assert s["failures"] == 0
    assert s["clearance_min"] >= 0.005 - 1e-6  # measured +5.0 mm
    assert s["e_p_rmse"] < 0.045  # 0.039 (0.044 with the smooth squared form)


def _obstacle_function(solver: str):
    spec = Spec(formulation="nmpc_lie", solver=solver, horizon=5,
                constraints=(OBSTACLES[0],)).resolved()
    form = problems.get("nmpc_lie")
    ocp = form.ocp(spec)
    term = next(c for c in ocp.constraints if getattr(c, "name", "") == "obstacle_0")
    m = ocp.model
    h = ca.Function("h", [m.x, m.p], [term.expr])
    return form, spec, h


def test_a_real_time_iteration_gets_the_same_feasible_set_and_the_distance_outside():
    form, spec, h = _obstacle_function("rti")
    params = form.stage_params(spec, REF)
    c, keep_out = np.array(OBSTACLES[0]["centre"]), 0.045
    rng = np.random.default_rng(3)
    k = 250
    for _ in range(400):
        xy = c + rng.uniform(-0.09, 0.09, 2)
        pose = se2.from_xytheta(np.array([*xy, rng.uniform(-np.pi, np.pi)]))
        x = form.initial_state(pose, REF.poses[k])
        d = float(np.linalg.norm(xy - c))
        value = float(h(x, params[k]))
        assert (value >= 0.0) == (d >= keep_out)  # the same feasible set
        if d >= keep_out:
            assert value == pytest.approx(d - keep_out, abs=1e-9)  # the exact distance
    # deep inside: the distance from the centre to the line of travel, minus the keep-out
    heading = 0.3
    xy = c + 0.01 * np.array([np.cos(heading + np.pi / 2), np.sin(heading + np.pi / 2)])
    x = form.initial_state(se2.from_xytheta(np.array([*xy, heading])), REF.poses[k])
    assert float(h(x, params[k])) == pytest.approx(0.01 - keep_out, abs=1e-9)


def test_a_converged_nlp_solver_keeps_the_smooth_squared_distance():
    form, spec, h = _obstacle_function("ipopt")
    params = form.stage_params(spec, REF)
    c = np.array(OBSTACLES[0]["centre"])
    xy = c + np.array([0.01, -0.02])
    x = form.initial_state(se2.from_xytheta(np.array([*xy, 0.2])), REF.poses[0])
    assert float(h(x, params[0])) == pytest.approx(0.01 ** 2 + 0.02 ** 2 - 0.045 ** 2,
                                                   abs=1e-12)
    assert pc.REAL_TIME_SOLVERS == ("rti", "sqp_rti")


# the obstacles experiment's Euler NMPC (exact arcs, heading weight 20), and the
# formulation's defaults (Euler integrator, no heading weight)
EULER_EXPERIMENT = {"integrator": "zoh", "Q": (200.0, 200.0, 20.0)}
ADAPTIVE = {"tol": 5e-3, "iterations": 8}
REAL_TIME = [("rti", {}), ("rti", ADAPTIVE), ("sqp_rti", {})]
BUTTERFLY_OBSTACLES = tuple({"kind": "obstacle", "centre": c, "radius": 0.04, "margin": 0.005}
                            for c in ([0.129, 0.0863], [0.1451, -0.0605]))


def _run_euler(solver: str, options: dict, butterfly_ref=None, offset: float = 0.0, **kw):
    ref, cons, start = REF, CONSTRAINTS, START
    if butterfly_ref is not None:
        ref, cons = butterfly_ref, (*CONSTRAINTS[:2], *BUTTERFLY_OBSTACLES)
        start = ref.xytheta[0]
    start = perturbed_starts(start, (offset,))[0]
    spec = Spec(formulation="nmpc_euler", solver=solver, solver_options=options, horizon=30,
                constraints=cons, robot="turtlebot3", **kw)
    plant = KinematicPlant("turtlebot3", obstacles=spec.constraints)
    return closed_loop(MPC(spec, ref), plant, ref, start=start)




@pytest.mark.parametrize("offset", CHAOS_OFFSETS)
@pytest.mark.parametrize(("solver", "options"), REAL_TIME)
def test_the_euler_nmpc_by_a_real_time_iteration_passes_the_obstacles_experiment(solver,
                                                                                 options,
                                                                                 offset):
    # measured (RTI, adaptive RTI, SQP-RTI): no failed step, clearance +5.0 mm, largest
    # e_p after 1 s 6.9-7.0 cm, back below 1 cm for good at 18.54 s (SQP-RTI 18.70 s),
    # RMSE 0.024 m; IPOPT 6.9 cm, 18.56 s, 0.025 (the raw heading error's jump at the
    # wrap, t = 15.7 s, delays the return of all four). Before the band: RTI (either)
    # 629 infeasible steps, clearance -33 mm, RMSE 0.39; SQP-RTI -33 mm, RMSE 0.22
    rec = _run_euler(solver, options, offset=offset, **EULER_EXPERIMENT)
    s = rec.summary()
    assert s["failures"] == 0
    assert s["clearance_min"] >= 0.005 - 1e-6  # the keep-out held in the plant
    assert s["constraint_violation_max"] <= 1e-6
    assert rec.e_p[rec.t >= 1.0].max() < 0.075
    assert _back(rec) <= 19.0
    assert s["e_p_rmse"] < 0.026


@pytest.mark.parametrize("offset", CHAOS_OFFSETS)
@pytest.mark.parametrize(("solver", "options"), REAL_TIME)
def test_the_euler_nmpc_with_its_default_weights_passes_the_obstacles(solver, options, offset):
    # measured: failed steps 3 / 3 / 0 (RTI, adaptive RTI, SQP-RTI; before the band
    # 33 / 35 / 0): the Euler integrator's mismatch with the exact-arc plant puts the
    # robot 0.1 mm into the margin at the first contact with each obstacle, where the
    # rate limits leave no feasible first input (IPOPT fails 3 steps too), and the heading
    # wrap at t = 15.7 s (the measured heading jumps by 2π against the shifted guess);
    # clearance +4.9 mm; back below 1 cm at 12.9 s; RMSE 0.0157 m (IPOPT 0.0169).
    # At the wrap the warm start's heading is put on the measured branch
    # (StageModel.angle_states): before, SQP-RTI's guess was a full turn away from the
    # measured heading there, and its return time moved with the rounding of the start
    # (15.9-16.9 s over the five starts; now 12.90 s from each)
    rec = _run_euler(solver, options, offset=offset)
    s = rec.summary()
    assert s["failures"] <= 3
    assert s["clearance_min"] >= 0.0049
    assert rec.e_p[rec.t >= 1.0].max() < 0.045
    assert _back(rec) <= 13.0
    assert s["e_p_rmse"] < 0.017


@pytest.mark.parametrize("offset", (0.0, 1e-12, -1e-9))
@pytest.mark.parametrize(("solver", "options"), REAL_TIME)
def test_the_euler_nmpc_by_a_real_time_iteration_passes_the_butterfly_obstacles(solver,
                                                                                options,
                                                                                offset):
    # heading weight 20, exact arcs; measured: no failed step, clearance +5.0 mm, RMSE
    # 0.0143 / 0.0144 / 0.0151 m (IPOPT 0.0248: it drives backwards more). With the band at
    # stage N too (whose guess repeats the last planned pose): RTI 290 failed steps and
    # -4.7 mm (5 mm band); with a 3 mm band 137 and -25 mm
    # SQP-RTI (exact Hessian) is not robust here: RMSE 0.0150-0.0208 m and e_p after 1 s
    # 8.1-9.4 cm over the five starts of CHAOS_OFFSETS and 1e-6 (the keep-out held in
    # every one); with the Hessian regularized it is the same from every start but tracks
    # at 0.0477 m, eigen-clipped it collides (-12.9 mm). Its bound is the measured worst
    # case; the experiments run the Euler NMPC by IPOPT or the fused RTI (robust)
    rec = _run_euler(solver, options, butterfly(0.2, 0.02, 2500, 50.0), offset=offset,
                     **EULER_EXPERIMENT)
    s = rec.summary()
    assert s["failures"] == 0
    assert s["clearance_min"] >= 0.005 - 1e-6
    assert s["e_p_rmse"] < (0.022 if solver == "sqp_rti" else 0.017)


def test_the_euler_nmpc_band_asks_the_line_of_travel_to_clear_near_the_keep_out():
    spec = Spec(formulation="nmpc_euler", solver="rti", horizon=5,
                constraints=(OBSTACLES[0],)).resolved()
    form = problems.get("nmpc_euler")
    ocp = form.ocp(spec)
    terms = {c.name: c for c in ocp.constraints if getattr(c, "name", "").startswith("obst")}
    assert terms["obstacle_0"].stages == (1, 2, 3, 4)
    assert terms["obstacle_0_tail"].stages == (5,)
    m = ocp.model
    h = ca.Function("h", [m.x, m.p], [terms["obstacle_0"].expr])
    tail = ca.Function("h", [m.x, m.p], [terms["obstacle_0_tail"].expr])
    params = form.stage_params(spec, REF)[250]
    c, keep_out, band = np.array(OBSTACLES[0]["centre"]), 0.045, pc.LINE_OF_TRAVEL_BAND
    assert band == 0.01 and form.line_of_travel_band == band
    rng = np.random.default_rng(5)
    for _ in range(400):
        xy = c + rng.uniform(-0.08, 0.08, 2)
        th = rng.uniform(-np.pi, np.pi) + 2 * np.pi * rng.integers(-2, 3)  # unwrapped
        d = float(np.linalg.norm(xy - c))
        line = abs(float(np.dot([-np.sin(th), np.cos(th)], xy - c)))
        x = np.array([*xy, th])
        value = float(h(x, params))
        if value >= 0.0:
            assert d >= keep_out  # inside the free space
        if d >= keep_out + band:
            assert value == pytest.approx(d - keep_out, abs=1e-9)  # the exact distance
        elif d >= keep_out:  # the band: the line of travel must clear the keep-out
            assert value == pytest.approx(line - keep_out, abs=1e-9)
        # stage N: the shell form, the same feasible set as the distance
        assert (float(tail(x, params)) >= 0.0) == (d >= keep_out)
    # on the boundary, heading at the centre: infeasible; along the tangent: feasible
    xy = c + keep_out * np.array([0.0, -1.0])
    assert float(h(np.array([*xy, np.pi / 2]), params)) == pytest.approx(-keep_out, abs=1e-9)
    assert float(h(np.array([*xy, 0.0]), params)) == pytest.approx(0.0, abs=1e-9)
