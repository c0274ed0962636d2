"""Compiled by default where it changes no answer (issue 29).

GMPC's default step (the fused condensed DAQP QP) and the fused real-time iteration run as
generated C when a C compiler is present; the compiled step computes the same numbers as
the interpreted one (1e-12), ``solver_options = {"codegen": False}`` opts out, and without
a compiler the step runs interpreted after one line on stderr.
"""

from __future__ import annotations

import numpy as np
import pytest

from gmpc import MPC, KinematicPlant, Spec, closed_loop
from gmpc.backends import codegen
from gmpc.errors import ValidationError
from gmpc.references import butterfly, circle

REF = butterfly(0.2, 0.02, 400)
START = (0.03, -0.04, 0.5)

pytestmark = pytest.mark.skipif(codegen.shutil.which("cc") is None, reason="no C compiler")


def _loop(ctrl: MPC, steps: int = 200, ref=REF, start=START):
    return closed_loop(ctrl, KinematicPlant("turtlebot3"), ref, steps=steps, start=start)


@pytest.mark.parametrize("spec", [Spec(), Spec(scheme="naive", integrator="zoh"),
                                  Spec(input_lag=0.05), Spec(formulation="nmpc_euler",
                                                             solver="rti")],
                         ids=["gmpc-default", "gmpc-naive-zoh", "gmpc-lag", "euler-rti"])
def test_the_default_step_is_compiled_and_equals_the_interpreted_one(spec):
    fast = MPC(spec, REF)
    slow = MPC(Spec(**{**spec.to_dict(), "solver_options": {"codegen": False}}), REF)
    assert fast.compiled and fast.step_kind == "compiled"
    assert not slow.compiled and slow.step_kind == "interpreted"
    a, b = _loop(fast), _loop(slow)
    np.testing.assert_allclose(a.u, b.u, atol=1e-12, rtol=0)
    np.testing.assert_allclose(a.pose, b.pose, atol=1e-12, rtol=0)
    assert list(a.status) == list(b.status)
    np.testing.assert_allclose(fast.last_result.x, slow.last_result.x, atol=1e-12, rtol=0)
    assert a.meta["step"] == "compiled" and b.meta["step"] == "interpreted"


def test_the_step_by_step_path_is_named_in_the_meta():
    rec = _loop(MPC(Spec(), REF, fused=False), steps=5)
    assert rec.meta["step"] == "steps"


def test_a_failed_qp_of_the_compiled_step_reports_the_solvers_own_status():
    # DAQP capped at 3 iterations: 8 of the 40 steps stop at the cap (the others solve)
    ref = circle(0.15, 0.2, 0.02, 80)
    runs = []
    for cg in (True, False):
        ctrl = MPC(Spec(solver_options={"codegen": cg, "daqp": {"iter_limit": 3}}), ref)
        assert ctrl.compiled is cg
        runs.append(_loop(ctrl, steps=40, ref=ref, start=(0.0, -0.01, 0.1)))
    a, b = runs
    assert 0 < (a.status == "max_iter").sum() < 40
    assert list(a.status) == list(b.status) and list(a.fallback) == list(b.fallback)
    np.testing.assert_allclose(a.u, b.u, atol=1e-12, rtol=0)
    failed = a.status != "optimal"
    # compiled: the solver's time is read (from the interpreted re-run) on failed steps only
    np.testing.assert_array_equal(np.isfinite(a.solver_time_s), failed)


@pytest.mark.parametrize("spec", [Spec(), Spec(formulation="nmpc_lie", solver="rti")],
                         ids=["gmpc", "lie-rti"])
def test_without_a_compiler_one_notice_and_the_same_numbers(monkeypatch, capsys, spec):
    want = MPC(spec, REF)
    capsys.readouterr()
    monkeypatch.setenv("CC", "/nonexistent/cc")
    codegen._NOTICED.clear()
    ctrl = MPC(spec, REF)
    again = MPC(spec, REF)  # a second controller: no second notice
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no C compiler" in err
    assert not ctrl.compiled and not again.compiled and ctrl.step_kind == "interpreted"
    a, b = _loop(ctrl, steps=60), _loop(want, steps=60)
    np.testing.assert_allclose(a.u, b.u, atol=1e-12, rtol=0)


@pytest.mark.parametrize("solver", ["daqp", "rti"])
def test_codegen_takes_a_boolean_only(solver):
    with pytest.raises(ValidationError, match="solver_options.codegen"):
        MPC(Spec(solver=solver, solver_options={"codegen": "yes"}), REF)


def test_codegen_is_not_an_option_of_an_nlp_plugin():
    with pytest.raises(ValidationError, match="solver_options.codegen"):
        Spec(formulation="nmpc_lie", solver="ipopt", solver_options={"codegen": True}).resolved()


def test_other_qp_plugins_stay_interpreted_by_default():
    assert not MPC(Spec(solver="qpoases"), REF).compiled
    assert not MPC(Spec(solver="daqp", transcription="multiple"), REF).compiled


def test_a_five_value_weight_sweep_compiles_one_library(monkeypatch, tmp_path):
    # the RTI step reads its diagonal weights as data (gmpc.backends.lifting)
    monkeypatch.setenv("GMPC_CACHE", str(tmp_path))
    ref = circle(0.15, 0.2, 0.02, 60)
    qs = [50.0, 100.0, 200.0, 400.0, 800.0]
    runs = []
    for q in qs:
        ctrl = MPC(Spec(formulation="nmpc_euler", solver="rti", Q=(q, q, 1.0)), ref)
        assert ctrl.compiled
        runs.append(_loop(ctrl, steps=30, ref=ref))
    libraries = [p for p in (tmp_path / "codegen").glob("*.so") if p.stem.count(".") == 0]
    assert len(libraries) == 1  # the weights are data of the compiled step, not constants
    # each run used its own weight: equal to the interpreted step of that weight, and the
    # runs differ from each other
    for q, rec in zip(qs[::2], runs[::2], strict=True):
        want = _loop(MPC(Spec(formulation="nmpc_euler", solver="rti", Q=(q, q, 1.0),
                              solver_options={"codegen": False}), ref), steps=30, ref=ref)
        np.testing.assert_allclose(rec.u, want.u, atol=1e-12, rtol=0)
    assert np.abs(runs[0].u - runs[-1].u).max() > 1e-3


def test_lifted_weights_are_the_same_problem():
    # the weights as data change the QP data's last bits only (CasADi groups constant
    # factors differently), not the problem: the same closed loop to 1e-9
    from gmpc.backends.casadi_backend import CasadiProblem
    from gmpc.compile import ocp_of

    spec = Spec(Q=(1e4, 2e4, 3e3), scale_by_dt=True).resolved()
    lifted = CasadiProblem(ocp_of(spec), "daqp", {}, lift=True)
    assert lifted.theta.size == 3 + 2 + 3 and lifted.np_data == ocp_of(spec).model.np
    a = _loop(MPC(spec, REF, problem=lifted), steps=100)
    b = _loop(MPC(spec, REF), steps=100)
    np.testing.assert_allclose(a.u, b.u, atol=1e-9, rtol=0)


@pytest.mark.parametrize("form", ["gmpc", "nmpc_lie", "nmpc_euler"])
def test_the_realtime_preset_is_the_compiled_rti(form):
    spec = Spec.preset("realtime", formulation=form)
    assert spec.resolved().solver == "rti"
    ctrl = MPC(spec, REF)
    assert ctrl.compiled
    rec = _loop(ctrl, steps=50)
    assert rec.summary()["failures"] == 0


def test_gmpc_run_names_the_preset_and_the_step_kind(tmp_path, capsys):
    from gmpc.cli import main

    assert main(["run", "--preset", "realtime", "--formulation", "nmpc_euler", "--steps",
                 "20", "--no-progress", "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    assert "nmpc_euler/raw, compiled step on turtlebot3/circle (20 steps)" in out
    spec = tmp_path / "interpreted.toml"
    spec.write_text(Spec(solver_options={"codegen": False}).to_toml())
    assert main(["run", "--spec", str(spec), "--steps", "20", "--no-progress", "--out",
                 str(tmp_path / "s")]) == 0
    assert "gmpc/improved, interpreted step on turtlebot3/circle" in capsys.readouterr().out
