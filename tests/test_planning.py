"""Planning (gmpc.planning, `gmpc plan`): OMPL paths through keep-outs, timed, tracked."""

from __future__ import annotations

import importlib
import sys

import numpy as np
import pandas as pd
import pytest

from gmpc.cli import main as gmpc_main
from gmpc.errors import MissingExtraError, ValidationError
from gmpc.reference_files import read_reference
from gmpc.robots import TURTLEBOT3, get_robot

ompl = pytest.importorskip("ompl", reason="needs the 'planning' extra: "
                                          "pip install 'gmpc[planning]'")

from gmpc.planning import Field, NoPathError, footprint_radius, plan, write_plan  # noqa: E402
from gmpc.planning.sampling import plan_path  # noqa: E402
from gmpc.planning.timing import time_parameterize  # noqa: E402

# a small field of every keep-out form: circle, polygon, ellipse (margins 2 cm)
FIELD = [
    {"kind": "obstacle", "centre": [0.6, 0.12], "radius": 0.12, "margin": 0.02},
    {"kind": "polygon", "vertices": [[1.1, -0.6], [1.35, -0.6], [1.35, 0.0], [1.1, 0.0]],
     "margin": 0.02},
    {"kind": "ellipse", "centre": [1.25, 0.55], "axes": [0.25, 0.1], "angle": 0.4,
     "margin": 0.02},
]
BOUNDS = (-0.4, 2.2, -0.9, 0.9)
START, GOAL = (0.0, 0.0, 0.0), (1.9, 0.0, 0.0)
FIELD_TOML = """
[[obstacles]]
kind = "obstacle"
centre = [0.6, 0.12]
radius = 0.12
margin = 0.02

[[obstacles]]
kind = "polygon"
vertices = [[1.1, -0.6], [1.35, -0.6], [1.35, 0.0], [1.1, 0.0]]
margin = 0.02

[[obstacles]]
kind = "ellipse"
centre = [1.25, 0.55]
axes = [0.25, 0.1]
angle = 0.4
margin = 0.02
"""


def _field(radius: float | None = None) -> Field:
    r = footprint_radius(TURTLEBOT3) if radius is None else radius
    return Field.from_tables(FIELD, BOUNDS, r)


@pytest.fixture(scope="module")
def turtle_plan():
    return plan(_field(), START, GOAL, TURTLEBOT3, seed=3, iterations=300, time_limit=20)


def test_ompl_2x_api_used_is_there():
    """The 2.x bindings (not the 1.x docs): the names and signatures the planner uses."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    space = ob.ReedsSheppStateSpace(0.2)
    assert space.hasSymmetricDistance() and space.hasSymmetricInterpolate()
    assert not ob.DubinsStateSpace(0.2).hasSymmetricDistance()  # why Reeds-Shepp (docs)
    s = space.allocState()
    s.setX(1.0)
    s.setY(2.0)
    s.setYaw(0.5)
    assert (s.getX(), s.getY(), s.getYaw()) == (1.0, 2.0, 0.5)
    for name in ("RRTstar", "InformedRRTstar", "BITstar", "SimpleSetup", "PathSimplifier"):
        assert hasattr(og, name)
    assert hasattr(og.PathSimplifier, "simplifyMax") and hasattr(og.RRTstar, "numIterations")
    assert callable(ou.RNG.setSeed) and hasattr(ob, "plannerOrTerminationCondition")
    ob.PlannerTerminationCondition(lambda: True)  # a Python callable is a condition


def test_plan_clears_every_keep_out_and_keeps_turtlebot_limits(turtle_plan):
    ref = turtle_plan.reference
    xy = ref.xytheta[:, :2]
    r = footprint_radius(TURTLEBOT3)
    for k in _field().keep_outs:  # the keep-outs' own clearance: beyond margin + radius
        assert np.min(k.clearance(xy, ref.t)) >= k.margin + r
    assert turtle_plan.min_clearance >= 0
    assert np.max(np.abs(ref.u_d[:, 0])) <= 0.22 and np.max(np.abs(ref.u_d[:, 1])) <= 2.84
    # the headroom: about 90 % of each bound at most (the integrator's corrections of a
    # dropped lateral step add less than 0.1 %)
    assert np.max(np.abs(ref.u_d[:, 0])) <= 0.9 * 0.22 * 1.001
    assert np.hypot(*(ref.xytheta[-1, :2] - GOAL[:2])) < 1e-4
    assert abs(ref.xytheta[-1, 2] - GOAL[2]) < 1e-3
    np.testing.assert_allclose(ref.xytheta[0], START, atol=1e-15)
    s = turtle_plan.summary()
    # a detour round the circle: longer than the straight line, shorter than 1.5 times it
    assert 1.9 < s["path_length"] < 1.5 * 1.9 and s["raw_length"] >= s["path_length"]
    assert s["duration"] == pytest.approx(ref.steps * TURTLEBOT3.dt)
    assert s["planning_time"] > 0 and s["iterations"] == 300


def test_same_seed_same_plan_other_seed_other_plan(turtle_plan):
    again = plan(_field(), START, GOAL, TURTLEBOT3, seed=3, iterations=300, time_limit=20)
    np.testing.assert_array_equal(again.reference.u_d, turtle_plan.reference.u_d)
    np.testing.assert_array_equal(again.path.xytheta, turtle_plan.path.xytheta)
    other = plan_path(_field(), START, GOAL, turtle_plan.path.turning_radius, seed=4,
                      iterations=300, time_limit=20)
    assert other.length != turtle_plan.path.length


def test_plan_file_reads_back_as_the_same_reference(turtle_plan, tmp_path):
    path = write_plan(turtle_plan, tmp_path / "plan.csv")
    df = pd.read_csv(path)
    assert list(df.columns) == ["t", "x", "y", "theta", "mu", "omega"]
    assert len(df) == turtle_plan.reference.steps
    back = read_reference(path)
    ref = turtle_plan.reference
    assert back.steps == ref.steps and back.dt == pytest.approx(ref.dt, rel=1e-12)
    np.testing.assert_array_equal(back.u_d, ref.u_d)
    np.testing.assert_allclose(back.poses, ref.poses, rtol=0, atol=1e-12)


def test_rate_limits_are_kept_when_given():
    xyt = plan_path(_field(), START, GOAL, 0.17, seed=3, iterations=200, time_limit=20).xytheta
    rate = (1.0, 6.0)
    ref = time_parameterize(xyt, TURTLEBOT3, max_rate=rate)
    du = np.abs(np.diff(np.vstack([[0.0, 0.0], ref.u_d, [0.0, 0.0]]), axis=0)) / ref.dt
    assert np.max(du[:, 0]) <= rate[0] * (1 + 1e-6) and np.max(du[:, 1]) <= rate[1] * (1 + 1e-6)
    free = time_parameterize(xyt, TURTLEBOT3)
    assert ref.duration > free.duration  # ramps take time


def test_reversing_needs_a_robot_that_reverses():
    # a path straight backwards: Turtlebot 3 drives it, the official Turtlebot (mu >= 0) not
    xyt = np.column_stack([np.linspace(0.0, -0.3, 301), np.zeros(301), np.zeros(301)])
    ref = time_parameterize(xyt, TURTLEBOT3)
    assert np.all(ref.u_d[:, 0] <= 0) and ref.xytheta[-1, 0] == pytest.approx(-0.3, abs=1e-9)
    with pytest.raises(ValidationError, match="^robot: .*reverses"):
        time_parameterize(xyt, get_robot("official_turtlebot"))


def test_start_or_goal_in_a_keep_out_and_bounds_are_one_error_each():
    f = _field()
    with pytest.raises(ValidationError, match=r"^start: .*inside obstacles\[0\]"):
        plan(f, (0.6, 0.12, 0.0), GOAL, TURTLEBOT3, iterations=10)
    with pytest.raises(ValidationError, match=r"^goal: .*inside obstacles\[2\]"):
        plan(f, START, (1.25, 0.55, 0.0), TURTLEBOT3, iterations=10)
    with pytest.raises(ValidationError, match=r"^bounds: .*exclude the goal"):
        plan(f, START, (3.0, 0.0, 0.0), TURTLEBOT3, iterations=10)
    with pytest.raises(ValidationError, match=r"^obstacles\[0\]\.velocity: .*static"):
        Field.from_tables([{**FIELD[0], "velocity": [0.1, 0.0]}], BOUNDS)


def test_no_path_is_one_error():
    # a wall across the whole field between start and goal
    wall = [{"kind": "polygon", "vertices": [[0.9, -1.0], [1.0, -1.0], [1.0, 1.0], [0.9, 1.0]]}]
    f = Field.from_tables(wall, (-0.3, 2.0, -0.8, 0.8), 0.05)
    with pytest.raises(NoPathError, match="^goal: no path found"):
        plan(f, START, GOAL, TURTLEBOT3, iterations=50, time_limit=1.0)


def test_cli_plan_then_run_tracks_to_the_goal_clear_of_keep_outs(tmp_path, capsys):
    field = tmp_path / "field.toml"
    field.write_text(FIELD_TOML)
    out = tmp_path / "plan.csv"
    code = gmpc_main(["plan", "--start", "0,0,0", "--goal", "1.9,0,0", "--obstacles",
                      str(field), "--robot", "turtlebot3", "--out", str(out), "--seed", "3",
                      "--iterations", "300", "--time-limit", "20", "--bounds",
                      "-0.4,2.2,-0.9,0.9"])
    assert code == 0 and "plan: " in capsys.readouterr().out
    ref = read_reference(out)
    assert np.max(np.abs(ref.u_d[:, 0])) <= 0.22 and np.max(np.abs(ref.u_d[:, 1])) <= 2.84
    # GMPC with a model mismatch (an input lag of 0.1 s in its model, none in the plant),
    # so its feedback works: it still ends within 2 cm of the goal (measured: 4.6 mm)
    code = gmpc_main(["run", "--formulation", "gmpc", "--reference", f"file:{out}",
                      "--robot", "turtlebot3", "--input-lag", "0.1", "--out",
                      str(tmp_path / "run"), "--no-progress"])
    assert code == 0
    steps = pd.read_csv(tmp_path / "run" / "steps.csv")
    xy = steps[["x", "y"]].to_numpy()
    assert steps["e_p"].max() > 1e-4  # not a trivially exact replay
    assert np.hypot(*(xy[-1] - np.array(GOAL[:2]))) < 0.02
    f = _field(radius=0.0)
    for k in f.keep_outs:  # never touches a keep-out (with its margin)
        assert np.min(k.distance(xy, steps["t"].to_numpy())) > 0


def test_cli_plan_errors_are_one_line_naming_the_field(tmp_path, capsys):
    field = tmp_path / "field.toml"
    field.write_text(FIELD_TOML)
    base = ["plan", "--goal", "1.9,0,0", "--obstacles", str(field), "--out",
            str(tmp_path / "p.csv"), "--iterations", "10"]
    cases = [(["--start", "0.6,0.12,0"], "start: "),
             (["--start", "0,0,0", "--bounds", "0.5,1,0,1"], "bounds: "),
             (["--start", "0,0"], "start: expected 3")]
    for extra, msg in cases:
        assert gmpc_main(base + extra) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and err.startswith(f"gmpc: error: {msg}"), err
    bad = tmp_path / "bad.toml"
    bad.write_text('[[obstacles]]\nkind = "obstacle"\ncentre = [1, 0]\n')
    assert gmpc_main(["plan", "--start", "0,0,0", "--goal", "1.9,0,0", "--obstacles",
                      str(bad), "--out", str(tmp_path / "p.csv")]) == 2
    assert "obstacles[0].radius" in capsys.readouterr().err
    assert not (tmp_path / "p.csv").exists()


def test_without_ompl_one_error_names_the_planning_extra(monkeypatch, tmp_path, capsys):
    for name in list(sys.modules):
        if name.split(".")[0] == "ompl":
            monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "ompl", None)
    assert importlib.util.find_spec("ompl") is None
    with pytest.raises(MissingExtraError, match=r"'planning' extra .*gmpc\[planning\]"):
        plan(_field(), START, GOAL, TURTLEBOT3)
    code = gmpc_main(["plan", "--start", "0,0,0", "--goal", "1,0,0", "--out",
                      str(tmp_path / "p.csv")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "gmpc[planning]" in err


# ------------------------------------------------------------------ the experiment
def _plan_experiment(**reference) -> dict:
    return {
        "name": "tiny_plan", "robot": "turtlebot3",
        "reference": {"kind": "plan", "start": [0.0, 0.0, 0.0], "goal": [1.9, 0.0, 0.0],
                      "bounds": list(BOUNDS), "seed": 3, "iterations": 200,
                      "obstacles": FIELD, **reference},
        "start": {"pose": [-0.03, 0.02, 0.1]},
        # not compiled to C: a fresh cache would spend seconds on the compiler
        "controllers": [{"label": "GMPC", "controller": "gmpc", "horizon": 10,
                         "constraints": FIELD, "solver_options": {"codegen": False}}],
    }


def test_plan_reference_experiment_tabulates_the_plan_and_its_tracking(tmp_path):
    from analysis.experiment import Experiment, run_experiment
    from analysis.plan_reference import PLAN_TABLE_COLUMNS

    exp = Experiment.from_dict(_plan_experiment())
    task = exp.tasks()[0]
    assert task.reference["kind"] == "plan" and len(task.reference["sha256"]) == 64
    res = run_experiment(exp, tmp_path / "out", progress=False, figures=False)
    table = pd.read_csv(tmp_path / "out" / "plan.csv")
    assert tuple(table.columns) == PLAN_TABLE_COLUMNS and list(table["label"]) == ["GMPC"]
    row = table.iloc[0]
    assert row.planning_time_s > 0 and 1.9 < row.path_length_m < 2.9
    assert row.clearance_min_m > 0 and row.goal_error_m < 0.02
    assert row.e_p_rmse == pytest.approx(float(res.runs["e_p_rmse"].iloc[0]))
    assert "## The plan and its tracking" in (tmp_path / "out" / "summary.md").read_text()
    # the plan as a reference file: what `gmpc run --reference file:PATH` reads
    back = read_reference(tmp_path / "out" / "plan_reference.csv")
    assert back.steps == task.reference["steps"]


def test_plan_reference_errors_name_the_key():
    from analysis.experiment import Experiment

    with pytest.raises(ValidationError, match=r"^reference\.start: .*inside obstacles\[0\]"):
        Experiment.from_dict(_plan_experiment(start=[0.6, 0.12, 0.0]))
    no_goal = _plan_experiment()
    del no_goal["reference"]["goal"]
    with pytest.raises(ValidationError, match=r"^reference\.goal: required"):
        Experiment.from_dict(no_goal)
    with pytest.raises(ValidationError, match=r"^reference\.iterations: expected an integer"):
        Experiment.from_dict(_plan_experiment(iterations=0))
    with pytest.raises(ValidationError, match=r"^reference\.seeds: unknown key.*'seed'"):
        Experiment.from_dict(_plan_experiment(seeds=2))
    with pytest.raises(ValidationError, match=r"^reference\.obstacles\[1\]\.vertices"):
        Experiment.from_dict(_plan_experiment(obstacles=[FIELD[0], {"kind": "polygon"}]))


def test_bundled_plan_and_track_field_and_controllers():
    import tomllib
    from pathlib import Path

    data = tomllib.loads((Path(__file__).parents[1] / "experiments" /
                          "plan_and_track.toml").read_text())
    field = data["reference"]["obstacles"]
    kinds = [o["kind"] for o in field]
    assert kinds.count("obstacle") >= 2 and kinds.count("polygon") >= 2 and "ellipse" in kinds
    assert data["plant"]["kinematic"]["obstacles"] == field
    controllers = {c["controller"]: c for c in data["controllers"]}
    assert set(controllers) == {"gmpc", "nmpc_euler", "nmpc_lie"}
    for c in controllers.values():  # the keep-outs also as constraints
        assert [d for d in c["constraints"] if d["kind"] != "rate_limit"] == field


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["kinematic",
                                   pytest.param("mujoco", marks=pytest.mark.extra("mujoco"))])
def test_plan_and_track_experiment_every_controller_reaches_the_goal(tmp_path, plant):
    from analysis.experiment import run_experiment

    run_experiment("plan_and_track", tmp_path / plant, plant=plant, quick=True,
                   progress=False)
    table = pd.read_csv(tmp_path / plant / "plan.csv")
    assert sorted(table["label"]) == ["GMPC", "NMPC Euler", "NMPC Lie"]
    assert table[["planning_time_s", "path_length_m", "e_p_rmse", "clearance_min_m",
                  "goal_error_m"]].notna().all().all()
    assert (table["clearance_min_m"] > 0).all() and (table["goal_error_m"] < 0.02).all()
    figs = tmp_path / plant / "figures"
    assert (figs / "plan.png").stat().st_size > 0 and (figs / "plan.gif").stat().st_size > 0


@pytest.mark.parametrize("rate", [None, (1.0, 8.0)])
def test_a_piece_between_two_cusps_is_driven_from_rest_to_rest(rate):
    # forwards 10 cm, back 0.2 mm (Reeds-Shepp paths have such pieces), forwards 10 cm
    x = np.r_[np.linspace(0.0, 0.1, 101), 0.1 - np.array([0.0001, 0.0002]),
              np.linspace(0.0998, 0.1998, 101)[1:]]
    xyt = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    ref = time_parameterize(xyt, TURTLEBOT3, max_rate=rate)
    assert ref.xytheta[-1, 0] == pytest.approx(0.1998, abs=1e-6)
    assert np.max(np.abs(ref.u_d[:, 0])) <= 0.22
    if rate is not None:  # slow enough at the cusps to drive the reverse piece backwards
        assert np.min(ref.u_d[:, 0]) < 0
        du = np.abs(np.diff(np.r_[0.0, ref.u_d[:, 0], 0.0])) / ref.dt
        assert np.max(du) <= rate[0] * (1 + 1e-6)


def test_the_free_grid_is_never_optimistic():
    f = _field()
    buffer = 0.005
    g = f.grid(buffer)
    rng = np.random.default_rng(0)
    xy = rng.uniform([BOUNDS[0], BOUNDS[2]], [BOUNDS[1], BOUNDS[3]], size=(20000, 2))
    i = ((xy[:, 0] - g.x0) / g.h + 0.5).astype(int)
    j = ((xy[:, 1] - g.y0) / g.h + 0.5).astype(int)
    free = g.free[i, j]
    exact = f.clearance(xy)
    assert np.all(exact[free] >= buffer)  # free by the grid: free by the exact distance
    # and not much more pessimistic than exact: at most h*sqrt(2) lost
    assert np.all(free[exact >= buffer + g.h * np.sqrt(2.0)])
    assert 0.3 < free.mean() < 0.95


def test_a_plan_reference_is_cached_on_disk_by_its_content(tmp_path, monkeypatch):
    from analysis import plan_reference as pr

    monkeypatch.setenv("GMPC_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(pr, "_PLANS", {})
    ref = pr.parse_plan(_plan_experiment()["reference"], "turtlebot3")
    first = pr.planned(ref, "turtlebot3", 0.02)
    files = list((tmp_path / "cache" / "plans").glob("*.npz"))
    assert len(files) == 1
    monkeypatch.setattr(pr, "_PLANS", {})
    plan_module = importlib.import_module("gmpc.planning.plan")  # the module, not plan()
    with monkeypatch.context() as m:  # the planner is not called
        m.setattr(plan_module, "plan_path", lambda *a, **k: pytest.fail("planned again"))
        again = pr.planned(ref, "turtlebot3", 0.02)
    np.testing.assert_array_equal(again.reference.u_d, first.reference.u_d)
    assert again.path.planning_time == first.path.planning_time  # the recorded time
    files[0].write_bytes(files[0].read_bytes()[:100])  # a partial file: planned again
    monkeypatch.setattr(pr, "_PLANS", {})
    third = pr.planned(ref, "turtlebot3", 0.02)
    np.testing.assert_array_equal(third.reference.u_d, first.reference.u_d)
    assert pr._read_cached(files[0]) is not None  # rewritten whole
