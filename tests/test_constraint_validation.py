"""Bad constraint input gets one ValidationError naming the field, at every entry, before work.

The bad-input items of issue #13 — a negative radius, an obstacle overlapping the start
pose, a rate limit <= 0, a corridor narrower than zero, a constraint on a formulation that
cannot express it — through the Python :class:`~gmpc.spec.Spec` (and the closed loop), a
TOML experiment (:mod:`analysis.schema`) and ``gmpc run --spec``.
"""

from __future__ import annotations

import copy

import pytest
import tomli_w

import problems
from analysis import experiment as ex
from gmpc import MPC, Spec, closed_loop
from gmpc.cli import main
from gmpc.errors import ValidationError
from gmpc.plants.kinematic import KinematicPlant
from gmpc.references import circle
from problems import constraints as pc

START = (-0.06, -0.06, 0.0)
# (constraint, the field its error names, the constraint's key the message names)
BAD = {
    "negative radius": ({"kind": "obstacle", "centre": [0.5, 0.3], "radius": -0.04},
                        "radius"),
    "zero radius": ({"kind": "obstacle", "centre": [0.5, 0.3], "radius": 0.0}, "radius"),
    "negative margin": ({"kind": "obstacle", "centre": [0.5, 0.3], "radius": 0.04,
                         "margin": -0.01}, "margin"),
    "rate limit zero": ({"kind": "rate_limit", "max_rate": [0.0, 30.0]}, "max_rate"),
    "rate limit negative": ({"kind": "rate_limit", "max_rate": -5.0}, "max_rate"),
    "corridor narrower than zero": ({"kind": "corridor", "half_width": -0.01}, "half_width"),
    "corridor heading below zero": ({"kind": "corridor", "half_width": 0.1, "heading": -0.1},
                                    "heading"),
    "cbf gamma above one": ({"kind": "cbf", "centre": [0.5, 0.3], "radius": 0.04,
                             "gamma": 1.5}, "gamma"),
    # the start (-0.06, -0.06) is 2.8 cm from this centre: inside radius + margin 4.5 cm
    "obstacle overlapping the start": ({"kind": "obstacle", "centre": [-0.04, -0.04],
                                        "radius": 0.04, "margin": 0.005}, "centre"),
    # 4.7 cm from the start: outside the radius, inside radius + margin
    "margin overlapping the start": ({"kind": "obstacle", "centre": [-0.0267, -0.0267],
                                      "radius": 0.04, "margin": 0.01}, "centre"),
}
CASES = list(BAD.values())
IDS = list(BAD)


# ---------------------------------------------------------------------------- Python
@pytest.mark.parametrize("constraint, key", CASES, ids=IDS)
def test_python_spec_and_closed_loop_refuse_bad_constraints(constraint, key):
    ref = circle(0.15, 0.2, 0.02, 20)
    with pytest.raises(ValidationError) as exc:
        spec = Spec(formulation="nmpc_lie", solver="rti", constraints=[constraint])
        spec.check_start(START)
    assert key in exc.value.field and exc.value.field.startswith("constraints")
    if key == "centre":  # a valid spec: the closed loop refuses it before the first step
        mpc = MPC(spec, ref)
        with pytest.raises(ValidationError) as exc:
            closed_loop(mpc, KinematicPlant("turtlebot3"), ref, start=START)
        assert exc.value.field == "constraints[0].centre"
        assert mpc.info.wall_time_s == 0.0  # no step ran
        assert "overlaps the start position [-0.06, -0.06]" in str(exc.value)


def test_python_a_formulation_or_backend_that_cannot_express_a_constraint():
    obstacle = {"kind": "obstacle", "centre": [0.5, 0.3], "radius": 0.04}
    with pytest.raises(ValidationError) as exc:  # CVXPY takes convex QPs; the NMPC is not
        Spec(formulation="nmpc_lie", backend="cvxpy", constraints=[obstacle])
    assert exc.value.field == "backend" and "casadi" in str(exc.value)
    with pytest.raises(ValidationError) as exc:
        Spec(constraints=[{"kind": "wall", "centre": [0.5, 0.3]}])
    assert exc.value.field == "constraints[0].kind"
    assert "valid: cbf, corridor, ellipse, obstacle, polygon, rate_limit" in str(exc.value)

    class NoGeometry:  # a formulation without relative_pose: input-rate terms only
        name = "no_geometry"
        capabilities = frozenset()

    decls = pc.parse([{"kind": "rate_limit", "max_rate": 1.0}, obstacle])
    with pytest.raises(ValidationError) as exc:
        pc.check_formulation(decls, NoGeometry())  # type: ignore[arg-type]
    assert exc.value.field == "constraints[1].kind"
    assert "cannot express 'obstacle'; it takes rate_limit" in str(exc.value)


def test_python_check_start_names_where_the_start_came_from():
    spec = Spec(constraints=[BAD["obstacle overlapping the start"][0]])
    spec.check_start((1.0, 1.0, 0.0))  # clear of it: no error
    with pytest.raises(ValidationError) as exc:
        spec.check_start(START, "--x0")
    assert exc.value.field == "constraints[0].centre"
    assert str(exc.value).endswith("(the start from --x0)")
    with pytest.raises(ValidationError) as exc:
        spec.check_start((0.0, 0.0), "--x0")
    assert exc.value.field == "--x0"


# ---------------------------------------------------------------------------- TOML experiment
EXPERIMENT = {
    "name": "bad_constraints",
    "reference": {"kind": "circle", "mu": 0.15, "omega": 0.2, "duration": 0.2},
    "start": {"pose": list(START)},
    "controllers": [{"label": "Lie", "controller": "nmpc_lie", "solver": "rti", "horizon": 5},
                    {"label": "FBC", "controller": "fbc"}],
}


def _experiment(**changes):
    d = copy.deepcopy(EXPERIMENT)
    for k, v in changes.items():
        d[k] = v
    return d


@pytest.mark.parametrize("constraint, key", CASES, ids=IDS)
def test_an_experiment_refuses_bad_constraints_at_load(constraint, key):
    d = _experiment()
    d["controllers"][0]["constraints"] = [constraint]
    with pytest.raises(ValidationError) as exc:
        ex.Experiment.from_dict(d)
    assert exc.value.field.startswith("controllers[0]")
    assert key in str(exc.value)
    if key == "centre":
        assert exc.value.field == "controllers[0].constraints[0].centre"
        assert "the fixed start" in str(exc.value)


@pytest.mark.parametrize("constraint, key", [c for c in CASES if c[0]["kind"] == "obstacle"],
                         ids=[i for i, c in zip(IDS, CASES, strict=True)
                              if c[0]["kind"] == "obstacle"])
def test_an_experiment_refuses_bad_plant_obstacles_at_load(constraint, key):
    d = _experiment(plant={"kind": "kinematic", "kinematic": {"obstacles": [constraint]}})
    with pytest.raises(ValidationError) as exc:
        ex.Experiment.from_dict(d)
    assert exc.value.field == f"plant.kinematic.obstacles[0].{key}"


def test_an_experiment_refuses_a_sampled_start_inside_an_obstacle_naming_the_seed():
    d = _experiment(seeds=3, start={"x": {"uniform": [-0.1, 0.1]}, "y": 0.0, "theta": 0.0})
    d["controllers"][0]["constraints"] = [{"kind": "obstacle", "centre": [0.0, 0.0],
                                           "radius": 0.2}]
    with pytest.raises(ValidationError) as exc:
        ex.Experiment.from_dict(d)
    assert exc.value.field == "controllers[0].constraints[0].centre"
    assert "the start of seed 0" in str(exc.value)
    # an obstacle away from every sampled start loads
    d["controllers"][0]["constraints"][0]["centre"] = [1.0, 1.0]
    assert len(ex.Experiment.from_dict(d).tasks()) == 6


def test_an_experiment_refuses_constraints_on_a_feedback_law():
    d = _experiment()
    d["controllers"][1]["constraints"] = [{"kind": "corridor", "half_width": 0.1}]
    with pytest.raises(ValidationError) as exc:
        ex.Experiment.from_dict(d)
    assert exc.value.field == "controllers[1].constraints"
    assert "feedback law" in str(exc.value)


def test_the_obstacle_experiments_still_load():
    for name in ("obstacles", "obstacles_butterfly"):
        assert ex.load_experiment(name).variants


# ---------------------------------------------------------------------------- gmpc run
def _cli_error(tmp_path, capsys, spec: dict, *argv: str) -> str:
    path = tmp_path / "spec.toml"
    path.write_text(tomli_w.dumps(spec))
    out = tmp_path / "run"
    capsys.readouterr()
    assert main(["run", "--spec", str(path), "--steps", "5", "--out", str(out), *argv]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gmpc: error: ")
    assert not out.exists()  # refused before any work
    return lines[0]


@pytest.mark.parametrize("constraint, key", CASES, ids=IDS)
def test_gmpc_run_refuses_bad_constraints(tmp_path, capsys, constraint, key):
    line = _cli_error(tmp_path, capsys, {"formulation": "nmpc_lie", "solver": "rti",
                                         "constraints": [constraint]},
                      "--x0", ",".join(map(str, START)))
    assert key in line.split(": ")[2]  # the field, right after "gmpc: error: "
    if key == "centre":
        assert line.endswith("(the start from --x0)")


def test_gmpc_run_refuses_a_constraint_on_a_feedback_law_or_a_convex_only_backend(
        tmp_path, capsys):
    corridor = {"kind": "corridor", "half_width": 0.1}
    line = _cli_error(tmp_path, capsys, {"formulation": "fbc", "constraints": [corridor]})
    assert "constraints" in line and "feedback law" in line
    line = _cli_error(tmp_path, capsys, {"formulation": "nmpc_euler", "backend": "cvxpy",
                                         "constraints": [corridor]})
    assert line.startswith("gmpc: error: backend:")


# ---------------------------------------------------------------------------- solver options
@pytest.mark.parametrize("fields, field, listed", [
    ({"formulation": "nmpc_lie", "solver": "rti", "solver_options": {"iteration": 3}},
     "solver_options (solver 'rti')", "valid: active_set_sweeps, codegen, cold_iterations"),
    ({"solver": "daqp", "solver_options": {"max_iter": 5}}, "solver_options.max_iter",
     "its own options: daqp;"),
    ({"formulation": "nmpc_lie", "solver": "ipopt", "solver_options": {"tol": 1e-8}},
     "solver_options.tol", "go in the table solver_options.ipopt"),
    ({"formulation": "nmpc_lie", "solver": "sqp_rti", "solver_options": {"max_iters": 1}},
     "solver_options.max_iters", "Did you mean 'max_iter'?"),
    ({"formulation": "nmpc_lie", "solver_options": {"qp_sol": "piqp"}},  # default sqpmethod
     "solver_options.qp_sol", "Did you mean 'qpsol'?"),
], ids=["rti", "daqp", "ipopt", "sqp_rti", "default solver"])
def test_an_unknown_solver_option_is_refused_when_the_spec_is_resolved(fields, field, listed):
    spec = Spec(**fields)  # a spec holds any option table (written and read back as TOML)
    with pytest.raises(ValidationError) as exc:
        spec.resolved()  # before anything is built (compile_problem resolves first)
    assert exc.value.field == field
    assert listed in str(exc.value)
    d = copy.deepcopy(EXPERIMENT)
    d["controllers"][0] = {"label": "x", "controller": fields.get("formulation", "gmpc"),
                           **{k: v for k, v in fields.items() if k != "formulation"}}
    with pytest.raises(ValidationError) as exc:  # an experiment: at load
        ex.Experiment.from_dict(d)
    assert field in str(exc.value) and listed in str(exc.value)


def test_known_solver_options_pass_and_cvxpy_options_go_to_the_solver():
    for fields in ({"formulation": "nmpc_lie", "solver": "rti",
                    "solver_options": {"iterations": 2, "qpsol": "daqp", "codegen": False}},
                   {"formulation": "nmpc_lie", "solver": "sqp_rti",
                    "solver_options": {"qpsol": "qpoases", "max_iter": 1, "print_time": True}},
                   {"formulation": "nmpc_euler", "solver": "ipopt",
                    "solver_options": {"ipopt": {"tol": 1e-8}, "error_on_fail": False}},
                   {"solver": "osqp", "solver_options": {"osqp": {"eps_abs": 1e-7}}},
                   {"backend": "cvxpy", "solver": "scs", "solver_options": {"max_iters": 5}}):
        # the formulation's defaults for the solver (problems.base.Formulation.
        # default_solver_options) lie under the spec's own
        form = problems.get(fields.get("formulation", "gmpc"))
        defaults = form.default_solver_options.get(fields["solver"], {})
        assert Spec(**fields).resolved().solver_options == {**defaults,
                                                            **fields["solver_options"]}
    assert problems.get("nmpc_lie").default_solver_options["sqp_rti"] == {
        "convexify_strategy": "eigen-clip"}


def test_gmpc_run_refuses_an_unknown_solver_option(tmp_path, capsys):
    line = _cli_error(tmp_path, capsys, {"formulation": "nmpc_lie", "solver": "rti",
                                         "solver_options": {"warp": 9}})
    assert line.startswith("gmpc: error: solver_options (solver 'rti'): unknown 'warp'")
