"""The NMPCs' exact obstacle constraint under a real-time iteration (Gauss–Newton steps).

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
from problems import constraints as pc

REF = circle(0.15, 0.2, 0.02, 1000)
START = (-0.06, -0.06, 0.0)
# the obstacles experiment (experiments/obstacles.toml)
OBSTACLES = ({"kind": "obstacle", "centre": [0.6185, 0.3529], "radius": 0.04, "margin": 0.005},
             {"kind": "obstacle", "centre": [0.4965, 1.292], "radius": 0.04, "margin": 0.005})
CONSTRAINTS = ({"kind": "rate_limit", "max_rate": [5.0, 30.0]},
               {"kind": "corridor", "half_width": 0.15}, *OBSTACLES)


def _run(solver: str):
    spec = Spec(formulation="nmpc_lie", solver=solver, horizon=30, constraints=CONSTRAINTS,
                robot="turtlebot3")
    plant = KinematicPlant("turtlebot3", obstacles=spec.constraints)
    return closed_loop(MPC(spec, REF), plant, REF, start=START)


# solver: (largest e_p after the first second (m), e_p below 1 cm for good from (s), RMSE (m))
# measured 3.55 cm, 14.36 s, 0.0182 (RTI) and 8.3 cm, 13.94 s, 0.0261 (SQP-RTI); IPOPT
# 4.8 cm, 14.06 s, 0.019; with the smooth ‖p - c‖² ≥ (r + m)² 0.50 m and 0.43 m, RMSE 0.19
# and 0.16
BOUNDS = {"rti": (0.04, 14.5, 0.02), "sqp_rti": (0.09, 14.5, 0.03)}


@pytest.mark.parametrize("solver", ["rti", "sqp_rti"])
def test_the_lie_nmpc_by_a_real_time_iteration_passes_the_obstacles_and_returns(solver):
    rec = _run(solver)
    s = rec.summary()
    assert s["failures"] == 0
    # no collision in the plant, the keep-out (radius + margin) held to 1e-6
    assert s["clearance_min"] >= 0.005 - 1e-6
    assert s["constraint_violation_max"] <= 1e-6
    # back on the reference after the initial error (8.5 cm)
    e_max, back, rmse = BOUNDS[solver]
    assert rec.e_p[rec.t >= 1.0].max() < e_max
    off = np.where(rec.e_p >= 0.01)[0]
    assert rec.t[off.max() + 1] <= back
    assert s["e_p_rmse"] < rmse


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
