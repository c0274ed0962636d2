"""Closed loops on the exact kinematic plant: the paper's claims, fallback, records."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gmpc import MPC, KinematicPlant, RunRecord, Spec, closed_loop, make_controller
from gmpc.compile import compile_problem
from gmpc.errors import SolverError, ValidationError
from gmpc.record import STEP_COLUMNS
from gmpc.references import circle
from gmpc.status import Status
from gmpc.testing import FailingProblem

REF = circle(0.15, 0.2, 0.02, 1000)  # 20 s
START = (-0.06, -0.06, 0.0)


def run(name, spec=None, ref=REF, start=START):
    return closed_loop(make_controller(name, ref, spec), KinematicPlant("turtlebot3"), ref,
                       start=start)


@pytest.fixture(scope="module")
def records():
    return {
        "improved": run("gmpc", Spec(scheme="improved")),
        "naive": run("gmpc", Spec(scheme="naive")),
        "nmpc_lie": run("nmpc_lie"),
        "nmpc_euler": run("nmpc_euler", Spec.preset("official", formulation="nmpc_euler")),
        "fbc": run("fbc"),
        "dfl": run("dfl"),
    }


def test_improved_converges_and_naive_keeps_a_steady_state_error(records):
    imp, naive = records["improved"].summary(), records["naive"].summary()
    assert imp["e_p_ss"] < 1e-4
    assert naive["e_p_ss"] > 5e-3  # paper Fig. 5
    assert imp["failures"] == naive["failures"] == 0


def test_lie_nmpc_converges(records):
    assert records["nmpc_lie"].summary()["e_p_ss"] < 1e-3


@pytest.mark.parametrize("name", ["nmpc_euler", "fbc", "dfl"])
def test_baselines_stay_bounded(records, name):
    s = records[name].summary()
    assert s["e_p_max"] < 0.2 and s["e_p_ss"] < 0.02
    assert np.all(np.isfinite(records[name].pose))


def test_heading_across_pi_never_grows_for_gmpc():
    # three laps of a circle whose heading crosses ±π every lap, started 0.1 rad off
    steps = int(round(3 * 2 * np.pi / 0.2 / 0.02))
    ref = circle(0.15, 0.2, 0.02, steps, start=(0.0, 0.0, np.pi - 0.05))
    rec = run("gmpc", Spec(), ref=ref, start=(0.0, 0.0, -np.pi + 0.05))
    e_R = rec.e_R
    assert e_R[0] == pytest.approx(0.1, abs=1e-12)
    assert np.all(e_R <= e_R[0] + 1e-12)
    assert np.sum(np.abs(np.diff(rec.pose_ref[:, 2])) > np.pi) >= 3  # the wrap happened


def test_record_frame_save_and_reload_bit_identical(tmp_path, records):
    rec = records["improved"]
    df = rec.to_frame()
    assert list(df.columns) == list(STEP_COLUMNS) and len(df) == 1000
    rec.save(tmp_path / "run")
    back = RunRecord.load(tmp_path / "run")
    for f in ("t", "pose", "pose_ref", "u", "u_cmd", "u_ref", "controller_time_s", "iterations",
              "saturated"):
        np.testing.assert_array_equal(getattr(back, f), getattr(rec, f))
    assert list(back.status) == list(rec.status) and list(back.fallback) == list(rec.fallback)
    pd.testing.assert_frame_equal(back.to_frame(), df)
    assert back.summary() == rec.summary()


def test_fallback_shifted_then_reference_and_counted():
    ref = circle(0.15, 0.2, 0.02, 60)
    spec = Spec()
    problem = FailingProblem(compile_problem(spec), fail_on=range(20, 40))
    mpc = MPC(spec, ref, problem=problem)
    rec = closed_loop(mpc, KinematicPlant("turtlebot3"), ref, start=START)
    fb = rec.fallback
    assert list(fb[20:29]) == ["shifted"] * 9  # N - 1 = 9 shifted inputs available
    assert list(fb[29:40]) == ["reference"] * 11
    assert np.all(fb[:20] == "") and np.all(fb[40:] == "")
    assert set(rec.status[20:40]) == {"max_iter"}
    np.testing.assert_allclose(rec.u[29:40], ref.u_d[29:40])
    s = rec.summary()
    assert s["failures"] == 20 and s["fallbacks"] == {"reference": 11, "shifted": 9}


def test_strict_makes_the_first_failure_fatal():
    ref = circle(0.15, 0.2, 0.02, 30)
    spec = Spec()
    mpc = MPC(spec, ref, strict=True, problem=FailingProblem(compile_problem(spec), [5]))
    with pytest.raises(SolverError, match="step 5.*max_iter"):
        closed_loop(mpc, KinematicPlant("turtlebot3"), ref, start=START)


def test_bad_closed_loop_input():
    ref = circle(steps=10)
    ctrl = make_controller("gmpc", ref)
    with pytest.raises(ValidationError, match="^steps:.*exceeds"):
        closed_loop(ctrl, KinematicPlant("turtlebot3"), ref, steps=11)
    with pytest.raises(ValidationError, match="^dt:"):
        closed_loop(ctrl, KinematicPlant("turtlebot3", dt=0.01), ref)
    with pytest.raises(ValidationError, match="^dt:"):
        MPC(Spec(dt=0.01), ref)
    with pytest.raises(ValidationError, match="^pose:"):
        ctrl(0, np.full((3, 3), np.nan))
    with pytest.raises(ValidationError, match="controller.*fbc"):
        make_controller("pid", ref)


def test_status_values_are_valid(records):
    valid = {s.value for s in Status}
    for rec in records.values():
        assert set(rec.status) <= valid


@pytest.mark.parametrize("name, spec", [
    ("fbc", None), ("dfl", None), ("nmpc_lie", Spec(formulation="nmpc_lie", solver="sqpmethod")),
])
def test_feedback_and_nlp_runs_reload(tmp_path, name, spec):
    ref = circle(0.15, 0.2, 0.02, 50)
    rec = run(name, spec, ref=ref)
    rec.save(tmp_path / name)
    back = RunRecord.load(tmp_path / name)
    np.testing.assert_array_equal(back.solver_time_s, rec.solver_time_s)  # NaN-aware
    np.testing.assert_array_equal(back.u, rec.u)
    import stat
    mode = (tmp_path / name / "steps.csv").stat().st_mode
    assert mode & stat.S_IRGRP  # not the 0600 of mkstemp


@pytest.mark.parametrize("backend, solver", [
    ("casadi", "osqp"), ("casadi", "sqpmethod"), ("casadi", "sqp_rti"), ("casadi", "daqp"),
    ("casadi", "ipopt"), ("cvxpy", "clarabel"), ("cvxpy", "osqp"),
])
def test_reused_controller_equals_a_fresh_one(backend, solver):
    ref = circle(0.15, 0.2, 0.02, 60)
    form = "gmpc" if solver in ("osqp", "daqp", "clarabel") else "nmpc_lie"
    spec = Spec(formulation=form, backend=backend, solver=solver)
    reused = MPC(spec, ref)
    closed_loop(reused, KinematicPlant("turtlebot3"), ref, start=(0.05, 0.0, 0.3))
    a = closed_loop(reused, KinematicPlant("turtlebot3"), ref, start=START)
    b = closed_loop(MPC(spec, ref), KinematicPlant("turtlebot3"), ref, start=START)
    np.testing.assert_array_equal(a.u, b.u)


def test_input_lag_in_the_model_matches_a_lagged_plant():
    # A 0.1 s first-order lag in the plant: GMPC that ignores it keeps a steady-state
    # error (the applied twist trails the plan); with the lag in its model it converges
    # as on the lag-free plant (e_p_ss ~ 1e-6 m over the last 2 s of 20 s).
    ref = circle(0.15, 0.2, 0.02, 1000)
    out = {}
    for lag in (0.0, 0.1):
        plant = KinematicPlant("turtlebot3", input_lag=0.1)
        spec = Spec.preset("official", solver="daqp", input_lag=lag)
        out[lag] = closed_loop(MPC(spec, ref), plant, ref, start=(-0.06, -0.06, 0.0)).summary()
    plain, lagged = out[0.0], out[0.1]
    assert lagged["e_p_ss"] < 1e-5 < 5e-5 < plain["e_p_ss"]
    assert lagged["e_R_ss"] < 1e-5 < plain["e_R_ss"]
    assert lagged["failures"] == 0


@pytest.mark.parametrize("bad", [-1.0, float("nan"), "x"])
def test_kinematic_plant_validates_input_lag(bad):
    with pytest.raises(ValidationError, match="input_lag"):
        KinematicPlant("turtlebot3", input_lag=bad)
