"""Obstacles on the plants (MuJoCo cylinders and contacts), the experiment and its figures."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis.experiment import evaluate_claims, load_experiment
from analysis.plots import figure_clearance, figure_obstacles
from dm_tasks.plant import MujocoPlant
from dm_tasks.tracking import load
from gmpc import MPC, KinematicPlant, Spec, closed_loop, metrics
from gmpc.errors import ValidationError
from gmpc.references import butterfly, circle, from_inputs
from gmpc.testing import CHAOS_OFFSETS, perturbed_starts

REF = circle(0.15, 0.2, 0.02, 350)


def _left_of_path(k: int, d: float) -> list[float]:
    th = REF.xytheta[k, 2]
    return (REF.xytheta[k, :2] + d * np.array([-np.sin(th), np.cos(th)])).tolist()


# a 3 cm post 11 cm left of the path at t = 5 s: the Turtlebot's left tyre (9 cm out)
# hits it when tracking the path; the MPCs keep the base 13 cm away (radius + 10 cm margin)
POST = {"kind": "obstacle", "centre": _left_of_path(250, 0.11), "radius": 0.03}
KEEP_OUT = {**POST, "margin": 0.1, "normal": "reference"}


def test_mujoco_obstacles_are_cylinders_with_counted_contacts():
    env = load("turtlebot3", REF, obstacles=[POST])
    names = [env.physics.model.id2name(g, "geom") for g in range(env.physics.model.ngeom)]
    assert "obstacle_0" in names
    ts = env.reset()
    assert ts.observation["obstacle_contacts"].tolist() == [0.0]
    free = closed_loop(MPC(Spec(), REF), MujocoPlant("turtlebot3", REF, obstacles=[POST]), REF,
                       start=(0.0, 0.0, 0.0))
    assert free.summary()["contact_steps"] > 10  # unconstrained, the tyre hits the post
    with pytest.raises(ValidationError) as exc:
        load("turtlebot3", REF, obstacles=[{**POST, "radius": -0.1}])
    assert exc.value.field == "constraints.obstacle.radius"


# the post moving at 2 cm/s along x, where it is at t = 5 s
V = np.array([0.02, 0.0])
MOVING = {**POST, "centre": (np.asarray(POST["centre"]) - 5.0 * V).tolist(), "velocity": V.tolist()}


def test_a_moving_obstacle_moves_in_mujoco_with_the_kinematic_centre():
    plant = MujocoPlant("turtlebot3", REF, obstacles=[MOVING, POST])
    ob = plant.obstacles[0]
    phys = plant.physics
    g = [phys.model.id2name(i, "geom") for i in range(phys.model.ngeom)].index("obstacle_0")
    still = [phys.model.id2name(i, "geom") for i in range(phys.model.ngeom)].index("obstacle_1")
    for k in range(60):
        plant.step(np.array([0.1, 0.3]))
        phys.forward()
        t = (k + 1) * REF.dt
        assert plant.time == pytest.approx(t)
        assert np.allclose(phys.data.geom_xpos[g, :2], ob.centre_at(t), atol=1e-12)
        assert np.allclose(phys.data.geom_xpos[still, :2], POST["centre"], atol=1e-12)
    assert np.linalg.norm(phys.data.geom_xpos[g, :2] - MOVING["centre"]) == pytest.approx(
        60 * REF.dt * 0.02)


def test_no_contact_with_a_moving_obstacle_on_mujoco():
    free = closed_loop(MPC(Spec(), REF), MujocoPlant("turtlebot3", REF, obstacles=[MOVING]),
                       REF, start=(0.0, 0.0, 0.0))
    assert free.summary()["contact_steps"] > 5  # unconstrained, the tyre hits the moving post
    spec = Spec(horizon=30, constraints=({**MOVING, "margin": 0.1},))
    plant = MujocoPlant("turtlebot3", REF, obstacles=[MOVING])
    rec = closed_loop(MPC(spec, REF), plant, REF, start=(0.0, 0.0, 0.0))
    s = rec.summary()
    assert s["contact_steps"] == 0 and plant.contact_steps == 0
    assert s["clearance_min"] > 0.09


@pytest.mark.parametrize("formulation, extra", [
    ("gmpc", {}), ("nmpc_euler", {"integrator": "zoh", "Q": (200.0, 200.0, 20.0)})])
def test_no_contact_on_mujoco_with_the_obstacle_constraint(formulation, extra):
    # the half-plane option "normal" is GMPC's; the NMPC's keep-out is exact (it refuses it)
    keep_out = KEEP_OUT if formulation == "gmpc" else {k: v for k, v in KEEP_OUT.items()
                                                       if k != "normal"}
    spec = Spec(formulation=formulation, horizon=30, constraints=(keep_out,), **extra)
    plant = MujocoPlant("turtlebot3", REF, obstacles=[POST])
    rec = closed_loop(MPC(spec, REF), plant, REF, start=(0.0, 0.0, 0.0))
    s = rec.summary()
    assert s["contact_steps"] == 0 and plant.contact_steps == 0
    assert s["clearance_min"] > 0.09  # the base stays a tyre's distance from the post
    assert np.allclose(plant.clearance, rec.to_frame()["clearance_0"].iloc[-1], atol=0.01)


@pytest.mark.parametrize("name", ["obstacles", "obstacles_butterfly"])
def test_the_obstacles_experiments_load_and_claims_take_numbers(name):
    exp = load_experiment(name)
    assert exp.labels == ["GMPC", "GMPC CBF", "GMPC N=10", "NMPC Euler", "NMPC Lie", "FBC"]
    table = pd.DataFrame({"label": ["A", "B"], "clearance_min_mean": [0.01, -0.02]})
    out = evaluate_claims([{"metric": "clearance_min", "lhs": "A", "op": ">=", "rhs": 0.0},
                           {"metric": "clearance_min", "lhs": "B", "op": ">=", "rhs": 0.0}],
                          table)
    assert [c["holds"] for c in out] == [True, False]
    assert out[1]["rhs_value"] == 0.0


def test_obstacle_figures_draw_the_obstacles_and_the_clearance():
    t = np.arange(50) * 0.02
    steps = pd.DataFrame({"run_id": "r", "label": "GMPC", "reference": "circle",
                          "k": np.arange(50), "t": t, "x": 0.1 * t, "y": 0 * t,
                          "x_ref": 0.1 * t, "y_ref": 0 * t, "clearance": 0.2 - 0.1 * t})
    fig = figure_obstacles(steps, [POST, KEEP_OUT], "test")
    ax = fig.axes[0]
    assert len(fig.axes) == 3 and len(ax.patches) == 3  # two discs, one margin ring
    fig2 = figure_clearance(steps, "test")
    assert np.allclose(fig2.axes[0].lines[0].get_ydata(), steps["clearance"])


# ---------------------------------------------------------------------------- regressions
# the butterfly experiment's scenario (experiments/obstacles_butterfly.toml), kinematic plant
BF_OBSTACLES = ({"kind": "obstacle", "centre": [0.129, 0.0863], "radius": 0.04, "margin": 0.005},
                {"kind": "obstacle", "centre": [0.1451, -0.0605], "radius": 0.04,
                 "margin": 0.005})
BF_CONS = ({"kind": "rate_limit", "max_rate": [5.0, 30.0]},
           {"kind": "corridor", "half_width": 0.15}, *BF_OBSTACLES)


def _bf_run(horizon: int, k0: int = 0, steps: int = 2500, offset: float = 0.0):
    full = butterfly(0.2, 0.02, 2500, 50.0)
    ref = from_inputs(full.u_d[k0:k0 + steps], full.dt, tuple(full.xytheta[k0]), name="bf")
    mpc = MPC(Spec(horizon=horizon, constraints=BF_CONS), ref)
    rec = closed_loop(mpc, KinematicPlant("turtlebot3", obstacles=BF_CONS), ref,
                      start=perturbed_starts(ref.xytheta[0], (offset,))[0])
    return ref, rec


def test_an_infeasible_step_brakes_instead_of_running_a_colliding_plan_open_loop():
    """Butterfly, 26-36 s, N = 30: the second obstacle (it grazed by 20 mm before)."""
    _, rec = _bf_run(30, k0=1300, steps=500)
    s = rec.summary()
    assert s["clearance_min"] >= 0.0 and s["collision_steps"] == 0
    failed = rec.fallback != ""
    assert 0 < failed.sum() <= 60  # measured 39: infeasible steps remain, all braking
    assert set(rec.fallback[failed]) <= {"brake", "shifted"} and "brake" in set(rec.fallback)
    # braking keeps the rate limit from the last applied input
    du = np.abs(np.diff(np.vstack([np.zeros(2), rec.u]), axis=0)) / rec.dt
    assert np.all(du[failed] <= np.array([5.0, 30.0]) + 1e-6)


def test_the_brake_profile_goes_to_rest_within_the_rate_limit():
    mpc = MPC(Spec(horizon=10, constraints=BF_CONS), butterfly(0.2, 0.02, 200, 50.0))
    mpc._u_last = np.array([0.2, -2.0])
    prof = mpc._brake_profile()
    steps = np.abs(np.diff(np.vstack([mpc._u_last, prof]), axis=0)) / 0.02
    assert np.all(steps <= np.array([5.0, 30.0]) + 1e-9)
    assert np.allclose(prof[-1], 0.0) and np.all(prof[:, 0] >= 0) and np.all(prof[:, 1] <= 0)
    assert prof[0] == pytest.approx([0.1, -1.4])


@pytest.mark.parametrize("offset", CHAOS_OFFSETS)
@pytest.mark.parametrize("horizon, max_failures", [(30, 25), (10, 25)])
def test_the_butterfly_run_keeps_clear_and_returns_to_the_reference(horizon, max_failures,
                                                                    offset):
    """The whole butterfly experiment's GMPC rows (N = 30 and 10, default normals)."""
    ref, rec = _bf_run(horizon, offset=offset)
    s = rec.summary()
    assert s["clearance_min"] >= 0.0  # measured +4.1 mm (N = 30), +5.0 mm (N = 10)
    assert rec.failures <= max_failures  # measured 12 and 3 (before: 263 and 16)
    e_p = np.linalg.norm(rec.pose[:, :2] - ref.xytheta[:len(rec.pose), :2], axis=1)
    assert metrics.time_to_converge(e_p, ref.dt, 0.01) <= 48.0  # measured 44.4 s, 44.6 s


# the circle experiment's scenario (experiments/obstacles.toml) up to t = 10 s: the first
# obstacle sits on the path at t = 5 s
CIRCLE = circle(0.15, 0.2, 0.02, 1000)
CIRCLE_OBSTACLE = {"kind": "obstacle", "centre": [0.6185, 0.3529], "radius": 0.04,
                   "margin": 0.005}


def _circle_n10(obstacle, offset: float = 0.0):
    cons = ({"kind": "rate_limit", "max_rate": [5.0, 30.0]},
            {"kind": "corridor", "half_width": 0.15}, obstacle)
    rec = closed_loop(MPC(Spec(horizon=10, constraints=cons), CIRCLE),
                      KinematicPlant("turtlebot3", obstacles=cons), CIRCLE, steps=500,
                      start=perturbed_starts((-0.06, -0.06, 0.0), (offset,))[0])
    e_p = np.linalg.norm(rec.pose[:, :2] - CIRCLE.xytheta[:500, :2], axis=1)
    return rec, e_p


@pytest.mark.parametrize("offset", CHAOS_OFFSETS)
@pytest.mark.parametrize("extra", [{}, {"kind": "cbf", "gamma": 0.3}])
def test_a_planned_detour_gets_gmpc_round_an_obstacle_at_n_10(extra, offset):
    stalled, e_stalled = _circle_n10({**CIRCLE_OBSTACLE, **extra}, offset)
    assert stalled.summary()["clearance_min"] >= 0.0
    assert e_stalled[-1] > 0.3  # without it: the deadlock, stopped in front of the obstacle
    rec, e_p = _circle_n10({**CIRCLE_OBSTACLE, **extra, "detour": 0.2}, offset)
    s = rec.summary()
    assert s["clearance_min"] >= 0.0 and rec.failures == 0  # measured +9.6 mm, 0
    assert e_p[250:].max() > 0.03  # it leaves the path to go round
    assert metrics.time_to_converge(e_p, CIRCLE.dt, 0.01) <= 8.0  # back after the obstacle


@pytest.mark.parametrize("offset", CHAOS_OFFSETS)
def test_the_butterfly_at_n_10_with_a_detour_does_not_wait_in_front_of_the_obstacles(offset):
    full = butterfly(0.2, 0.02, 2500, 50.0)
    cons = tuple({**c, "detour": 0.2} if c["kind"] == "obstacle" else c for c in BF_CONS)
    rec = closed_loop(MPC(Spec(horizon=10, constraints=cons), full),
                      KinematicPlant("turtlebot3", obstacles=cons), full,
                      start=perturbed_starts(full.xytheta[0], (offset,))[0])
    assert rec.summary()["clearance_min"] >= 0.0 and rec.failures == 0  # +6.2 mm, 0
    e_p = np.linalg.norm(rec.pose[:, :2] - full.xytheta[:len(rec.pose), :2], axis=1)
    assert e_p.max() < 0.08  # without the detour 0.16 m (waiting in front of them)
    assert metrics.time_to_converge(e_p, full.dt, 0.01) <= 40.0  # measured 37.4 s
