"""Issue #16: one-line errors before work, strict validation, honest statuses, whole-or-nothing
files, locks.

Every bad input below must give one ``ValidationError`` line (CLI: exit 2, nothing else on
stdout/stderr, no Python warning); every save interrupted at any step (an injected kill or a
full disk) must reload as the old run, the new run, or one clear error — never a mix.
"""

from __future__ import annotations

import errno
import json
import os
import sys

import numpy as np
import pandas as pd
import pytest

from analysis import experiment as ex
from analysis import schema
from analysis.tables import load_tables, run_table
from gmpc import MPC, KinematicPlant, Spec, closed_loop, fsio, references
from gmpc.cli import main
from gmpc.controllers import DynamicFeedbackLinearization, ErrorFeedback
from gmpc.errors import ValidationError, check_output, check_se2
from gmpc.lie import se2
from gmpc.record import RunRecord

REFLECTED = np.diag([1.0, -1.0, 1.0])
SCALED = np.diag([2.0, 2.0, 1.0])
SHEARED = np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
BAD_BOTTOM = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.1, 0.0, 1.0]])


def _one_line_error(capsys, code, field):
    out, err = capsys.readouterr()
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("gmpc: error: ") and field in lines[0], lines[0]
    assert "Warning" not in err and "Traceback" not in err


# ------------------------------------------------------------------------------ CLI table
@pytest.fixture
def afile(tmp_path):
    p = tmp_path / "afile"
    p.write_text("x")
    return p


@pytest.mark.parametrize("argv, field", [
    (["run", "--formulation", "gmpc", "--out", ""], "--out: expected a non-empty path"),
    (["run", "--formulation", "gmpc", "--out", "{afile}"], "exists and is not a folder"),
    (["run", "--formulation", "gmpc", "--out", "{afile}/x"], "which is a file"),
    (["run", "--formulation", "gmpc", "--out", "/dev/null"], "virtual file system /dev"),
    (["run", "--formulation", "gmpc", "--out", "/proc/gmpc"], "virtual file system /proc"),
    (["run", "--formulation", "fbc", "--scheme", "naive", "--out", "{tmp}/r"], "--scheme"),
    (["run", "--formulation", "dfl", "--solver", "daqp", "--out", "{tmp}/r"], "--solver"),
    (["run", "--formulation", "fbc", "--horizon", "5", "--out", "{tmp}/r"], "feedback law"),
    (["bench", "--out", "{afile}/x.json"], "which is a file"),
    (["bench", "--out", "{tmp}"], "is a folder"),
    (["experiment", "fig5", "--out", "{afile}"], "exists and is not a folder"),
    (["experiment", "fig5", "--out", ""], "non-empty path"),
    (["sweep", "fig5", "--out", "/proc/x", "--grid", "horizon=5,10"], "/proc"),
    (["experiment", "{binary}", "--out", "{tmp}/e"], "is not UTF-8 text"),
    (["experiment", "{q_abc}", "--out", "{tmp}/e"], "Q: expected numbers, got 'abc'"),
    (["experiment", "{bad_option}", "--out", "{tmp}/e"], "takes no option 'bogus'"),
])
def test_bad_invocations_are_one_line_exit_2_before_work(tmp_path, afile, capsys, argv, field):
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe")
    base = (ex.EXPERIMENTS_DIR / "fig5.toml").read_text()
    q_abc = tmp_path / "q_abc.toml"
    q_abc.write_text(base.replace('controller = "gmpc"', 'controller = "gmpc"\nQ = "abc"', 1))
    bad_option = tmp_path / "bad_option.toml"
    bad_option.write_text(base.replace('controller = "gmpc"',
                                       'controller = "gmpc"\noptions = { bogus = 1 }', 1))
    subs = {"{afile}": str(afile), "{tmp}": str(tmp_path), "{binary}": str(binary),
            "{q_abc}": str(q_abc), "{bad_option}": str(bad_option)}
    args = []
    for a in argv:
        for k, v in subs.items():
            a = a.replace(k, v)
        args.append(a)
    _one_line_error(capsys, main(args), field)
    assert not (tmp_path / "r").exists() and not (tmp_path / "e").exists()  # no work done


def test_warnings_are_not_printed_with_an_error(tmp_path, capsys, monkeypatch):
    import warnings

    from gmpc import cli

    def noisy(args):
        warnings.warn("mean of empty slice", RuntimeWarning, stacklevel=1)
        raise ValidationError("--steps", "must be an integer >= 1, got 0")

    monkeypatch.setattr(cli, "_run", noisy)
    _one_line_error(capsys, main(["run", "--formulation", "gmpc", "--out",
                                  str(tmp_path / "r")]), "--steps")


def test_check_output_accepts_new_and_existing_folders(tmp_path):
    assert check_output("--out", tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    assert check_output("--out", tmp_path) == tmp_path
    assert check_output("--out", tmp_path / "f.json", kind="file") == tmp_path / "f.json"
    assert not (tmp_path / "new").exists()  # nothing created


# ----------------------------------------------------------------------------- Spec table
@pytest.mark.parametrize("kw, field", [
    ({"dt": "0.02"}, "dt"), ({"dt": True}, "dt"), ({"horizon": "10"}, "horizon"),
    ({"horizon": 2.5}, "horizon"), ({"Q": "abc"}, "Q"), ({"Q": [[1, 2], [3]]}, "Q"),
    ({"Q": {"x": 1}}, "Q"), ({"Q": ["1", "2", "3"]}, "Q"), ({"R": [True, 1.0]}, "R"),
    ({"Qf": [1, 2, float("nan")]}, "Qf"), ({"u_min": "x"}, "u_min"),
    ({"u_max": [0.2, None]}, "u_max"), ({"solver_options": "abc"}, "solver_options"),
    ({"solver_options": {"tol": None}}, "solver_options.tol"),
    ({"solver_options": {1: 2}}, "solver_options"), ({"scheme": 3}, "scheme"),
    ({"backend": None}, "backend"), ({"robot": ""}, "robot"), ({"input_lag": "0.1"}, "input_lag"),
    ({"warm_start": "yes"}, "warm_start"),
])
def test_spec_fields_are_validated_by_type(kw, field):
    with pytest.raises(ValidationError) as info:
        Spec(**kw)
    assert info.value.field == field
    assert len(str(info.value).splitlines()) == 1


def test_spec_accepts_numpy_numbers():
    s = Spec(Q=np.array([1, 2, 3]), dt=np.float64(0.02), horizon=np.int64(5))
    assert s.Q == (1.0, 2.0, 3.0) and s.dt == 0.02 and s.horizon == 5


# ------------------------------------------------------------------------------ SE(2) poses
@pytest.mark.parametrize("bad, what", [
    (REFLECTED, "proper rotation"), (SCALED, "orthonormal"), (SHEARED, "orthonormal"),
    (BAD_BOTTOM, "bottom row"),
])
def test_non_se2_poses_are_refused_where_they_enter(bad, what):
    with pytest.raises(ValidationError, match=what):
        check_se2("pose", bad)
    ref = references.circle(steps=5)
    poses = ref.poses.copy()
    poses[3] = bad @ poses[3]
    with pytest.raises(ValidationError, match=rf"^Reference.poses: .*index \(3,\).*{what}"):
        references.Reference(poses, ref.u_d, ref.dt)
    with pytest.raises(ValidationError, match=f"^start: .*{what}"):
        references.circle(steps=5, start=bad)
    mpc = MPC(Spec(horizon=3), ref)
    with pytest.raises(ValidationError, match=f"^pose: .*{what}"):
        mpc(0, bad)
    with pytest.raises(ValidationError, match=f"^pose: .*{what}"):
        ErrorFeedback(ref)(0, bad)
    with pytest.raises(ValidationError, match=f"^start: .*{what}"):
        closed_loop(mpc, KinematicPlant("turtlebot3"), ref, start=bad)


def test_poses_within_the_tolerance_pass():
    X = se2.exp(np.array([0.3, -0.2, 1.1]))
    X[:2, :2] *= 1.0 + 3e-9  # drift of a long integration, inside SE2_TOL = 1e-8
    assert check_se2("pose", X) is X


def test_reference_shorter_than_the_horizon_is_padded_by_the_documented_rule():
    ref = references.circle(steps=3)
    X, u = ref.window(1, 10)
    np.testing.assert_array_equal(X[3:], np.broadcast_to(ref.poses[-1], (8, 3, 3)))
    np.testing.assert_array_equal(u[2:], np.broadcast_to(ref.u_d[-1], (8, 2)))


# ------------------------------------------------------------------------- experiments
def _small():
    return {"name": "small", "seeds": 1,
            "reference": {"kind": "circle", "mu": 0.15, "omega": 0.2, "duration": 0.2},
            "controllers": [{"label": "FBC", "controller": "fbc"}]}


@pytest.mark.parametrize("entry, field", [
    ({"controller": "gmpc", "options": {"bogus": 1}}, "controllers[0].options.bogus"),
    ({"controller": "gmpc", "options": {"strict": "yes"}}, "controllers[0].options.strict"),
    ({"controller": "gmpc", "options": {"time_budget_s": 0}},
     "controllers[0].options.time_budget_s"),
    ({"controller": "fbc", "options": {"heading": "sideways"}}, "controllers[0].options"),
    ({"controller": "fbc", "options": {"horizon": 5}}, "controllers[0].options.horizon"),
    ({"controller": "gmpc", "Q": "abc"}, "controllers[0] (gmpc)"),
    ({"controller": "gmpc", "dt": "0.02"}, "controllers[0] (gmpc)"),
])
def test_experiment_files_are_validated_entirely_at_load(entry, field):
    d = _small()
    d["controllers"] = [entry]
    with pytest.raises(ValidationError) as info:
        ex.Experiment.from_dict(d)
    assert info.value.field == field


@pytest.mark.parametrize("plant, field", [
    ({"kinematic": {"twist_noise_std": "abc"}}, "plant.kinematic.twist_noise_std"),
    ({"kinematic": {"twist_noise_std": [0.1, 0.2]}}, "plant.kinematic.twist_noise_std"),
    ({"mujoco": {"model_params": {"friction": "x"}}}, "plant.mujoco.model_params.friction"),
])
def test_plant_options_are_validated_at_load(plant, field):
    with pytest.raises(ValidationError) as info:
        ex.Experiment.from_dict({**_small(), "plant": plant})
    assert info.value.field == field


def test_experiment_exits_1_with_the_count_when_runs_fail(tmp_path, capsys):
    path = tmp_path / "small.toml"
    path.write_text("""seeds = 1
[reference]
kind = "circle"
duration = 0.2
[[controllers]]
controller = "fbc"
[[controllers]]
label = "broken"          # SCS capped at one iteration: max_iter, strict -> the run raises
controller = "gmpc"
backend = "cvxpy"
solver = "scs"
solver_options = { max_iters = 1 }
options = { strict = true }
""")
    code = main(["experiment", str(path), "--out", str(tmp_path / "o"), "--no-figures",
                 "--no-progress"])
    err = capsys.readouterr().err
    assert code == 1
    assert "gmpc: error: 1 of 2 runs failed" in err


def test_explicit_seeds_win_over_quick(tmp_path):
    d = _small()
    d["quick"] = {"seeds": 1}
    d["seeds"] = 5
    res = ex.run_experiment(ex.Experiment.from_dict(d), tmp_path, quick=True,
                            overrides={"seeds": 3}, progress=False, figures=False)
    assert len(res.runs) == 3
    res = ex.run_experiment(ex.Experiment.from_dict(d), tmp_path / "q", quick=True,
                            progress=False, figures=False)
    assert len(res.runs) == 1


# ------------------------------------------------------------------------- solver status
def _record(statuses, fallback=None, meta=None):
    T = len(statuses)
    ref = references.circle(steps=T)
    return RunRecord(
        t=np.arange(T) * 0.02, pose=ref.xytheta[:T] + 0.01, pose_ref=ref.xytheta[:T].copy(),
        u=np.tile([0.15, 0.2], (T, 1)), u_cmd=np.tile([0.15, 0.2], (T, 1)),
        u_ref=ref.u_d.copy(), status=np.array(statuses),
        fallback=np.array(fallback or [""] * T), saturated=np.zeros(T, bool),
        controller_time_s=np.full(T, 1e-4), solver_time_s=np.full(T, np.nan),
        iterations=np.arange(T), meta=dict(meta or {"dt": 0.02}))


def test_inaccurate_solves_are_counted_apart_from_success_and_failure():
    rec = _record(["optimal", "optimal_inaccurate", "max_iter", "optimal_inaccurate"],
                  fallback=["", "", "shifted", ""])
    s = rec.summary()
    assert (s["failures"], s["inaccurate"]) == (1, 2)
    row = run_table([rec]).iloc[0]
    assert (row["failures"], row["inaccurate"]) == (1.0, 2.0)


def test_capped_solves_are_never_optimal():
    from gmpc.status import Status, capped, from_cvxpy

    assert from_cvxpy("optimal_inaccurate",
                      native="solved (inaccurate - reached max_iters)") is Status.MAX_ITER
    assert from_cvxpy("optimal", iterations=50, options={"max_iters": 50}) is Status.MAX_ITER
    assert from_cvxpy("optimal", iterations=49, options={"max_iters": 50}) is Status.OPTIMAL
    assert capped("solved (inaccurate - reached time_limit_secs)") is Status.TIME_LIMIT
    assert from_cvxpy("optimal_inaccurate") is Status.OPTIMAL_INACCURATE


# ------------------------------------------------------------------------- strict JSON
def _strict_loads(text):
    def refuse(token):
        raise AssertionError(f"non-JSON token {token}")

    return json.loads(text, parse_constant=refuse)


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")  # percentiles of inf
def test_every_json_written_is_strict(tmp_path):
    rec = _record(["optimal"] * 4, meta={"dt": 0.02, "build_time_s": float("inf"),
                                         "x": np.float64("nan"), "n": np.int64(3)})
    rec.controller_time_s[:] = np.inf  # -> solve_time_* = Infinity before; null now
    out = rec.save(tmp_path / "r")
    for name in ("summary.json", "meta.json", "manifest.json"):
        _strict_loads((out / name).read_text())
    meta = _strict_loads((out / "meta.json").read_text())
    assert meta["build_time_s"] is None and meta["x"] is None and meta["n"] == 3
    assert _strict_loads((out / "summary.json").read_text())["controller_time_median_s"] is None


# --------------------------------------------------------------------- whole or nothing
@pytest.fixture(scope="module")
def two_runs():
    ref = references.circle(steps=20)
    a = closed_loop(ErrorFeedback(ref), KinematicPlant("turtlebot3"), ref, start=(0.1, 0, 0))
    b = closed_loop(ErrorFeedback(ref), KinematicPlant("turtlebot3"), ref, start=(0, 0.2, 0))
    return a, b


def _steps_of(fn):
    seen = []
    old = fsio.fault_hook
    fsio.fault_hook = seen.append
    try:
        fn()
    finally:
        fsio.fault_hook = old
    return seen


def _same(a, b):
    np.testing.assert_array_equal(a.pose, b.pose)
    np.testing.assert_array_equal(a.u, b.u)
    assert a.meta == b.meta


def _no_temporaries(folder):
    return [p.name for p in folder.iterdir() if p.name.startswith(".") and
            not p.name.endswith(".lock")]


def test_a_full_disk_at_any_step_leaves_the_old_run_and_no_temporaries(tmp_path, two_runs):
    old, new = two_runs
    target = tmp_path / "run"
    steps = _steps_of(lambda: new.save(tmp_path / "probe"))
    assert steps == ["write steps.csv", "write summary.json", "write meta.json",
                     "write manifest.json", "rename"]
    for step in steps:
        old.save(target)

        def full(name, step=step):
            if name == step:
                raise OSError(errno.ENOSPC, "No space left on device")

        fsio.fault_hook = full
        try:
            with pytest.raises(OSError, match="No space left"):
                new.save(target)
        finally:
            fsio.fault_hook = None
        _same(RunRecord.load(target), old)
        assert _no_temporaries(tmp_path) == []


def test_a_save_killed_at_any_step_never_reloads_as_a_mix(tmp_path, two_runs):
    old, new = two_runs
    target = tmp_path / "run"
    steps = _steps_of(lambda: new.save(tmp_path / "probe"))
    outcomes = []
    for step in steps:
        old.save(target)
        pid = os.fork()
        if pid == 0:  # the child saves and is killed (no cleanup runs) at `step`
            try:
                fsio.fault_hook = lambda name, step=step: os._exit(9) if name == step else None
                new.save(target)
            finally:
                os._exit(0)
        _, status = os.waitpid(pid, 0)
        assert os.WEXITSTATUS(status) == 9
        back = RunRecord.load(target)
        outcomes.append("old" if np.array_equal(back.pose, old.pose) else "new")
        _same(back, old if outcomes[-1] == "old" else new)
    assert outcomes == ["old"] * len(steps)  # the rename is the last step: never reached
    new.save(target)  # the next save sweeps what the killed writers left
    _same(RunRecord.load(target), new)
    assert _no_temporaries(tmp_path) == []


def test_a_mixed_or_torn_run_folder_is_one_clear_error(tmp_path, two_runs):
    old, new = two_runs
    a, b = old.save(tmp_path / "a"), new.save(tmp_path / "b")
    (a / "steps.csv").write_bytes((b / "steps.csv").read_bytes())  # a mix of two saves
    with pytest.raises(fsio.TornFolderError, match="steps.csv differs"):
        RunRecord.load(a)
    (b / "meta.json").unlink()
    with pytest.raises(fsio.TornFolderError, match="meta.json is missing"):
        RunRecord.load(b)
    (b / "manifest.json").unlink()
    with pytest.raises(fsio.TornFolderError, match="no manifest.json"):
        RunRecord.load(b)


def test_experiment_tables_are_published_whole(tmp_path):
    d = _small()
    exp = ex.Experiment.from_dict(d)
    first = ex.run_experiment(exp, tmp_path, progress=False, figures=False)
    tables = load_tables(tmp_path)
    pd.testing.assert_frame_equal(tables["runs"], pd.read_parquet(tmp_path / "runs.parquet"))
    longer = ex.Experiment.from_dict({**d, "seeds": 2})
    steps = _steps_of(lambda: ex.run_experiment(longer, tmp_path / "probe", progress=False,
                                                figures=False))
    table_steps = [s for s in steps if s.startswith(("write runs.parquet", "unpublish",
                                                     "rename runs", "rename manifest"))]
    assert len(table_steps) >= 4
    for step in table_steps:  # a full disk anywhere: the previous tables reload intact

        def full(name, step=step):
            if name == step:
                raise OSError(errno.ENOSPC, "No space left on device")

        fsio.fault_hook = full
        try:
            with pytest.raises(OSError):
                ex.run_experiment(longer, tmp_path, progress=False, figures=False)
        finally:
            fsio.fault_hook = None
        if step.startswith(("write", "unpublish")):
            assert len(load_tables(tmp_path)["runs"]) == len(first.runs)
        else:  # interrupted while moving files in: no manifest, one clear error
            with pytest.raises(fsio.TornFolderError, match="manifest"):
                load_tables(tmp_path)
        assert [p.name for p in tmp_path.glob(".stage-*")] == []
    ex.run_experiment(longer, tmp_path, progress=False, figures=False)
    assert len(load_tables(tmp_path)["runs"]) == 2


# ------------------------------------------------------------------------------- locks
def test_a_second_process_on_the_same_out_stops_naming_the_first(tmp_path, capsys):
    out = tmp_path / "run"
    from gmpc.cli import run_lock

    with fsio.OutputLock(run_lock(out.resolve())):
        code = main(["run", "--formulation", "fbc", "--steps", "3", "--out", str(out)])
        _one_line_error(capsys, code, f"pid {os.getpid()}")
        assert not out.exists()
        with pytest.raises(fsio.LockedError, match=f"pid {os.getpid()}"):
            fsio.OutputLock(run_lock(out.resolve())).acquire()
    assert main(["run", "--formulation", "fbc", "--steps", "3", "--out", str(out)]) == 0


def test_experiment_lock(tmp_path):
    with fsio.OutputLock.of(tmp_path):
        with pytest.raises(fsio.LockedError, match=f"in use by another gmpc process \\(pid "
                                                   f"{os.getpid()} on "):
            ex.run_experiment(ex.Experiment.from_dict(_small()), tmp_path, progress=False,
                              figures=False)
    ex.run_experiment(ex.Experiment.from_dict(_small()), tmp_path, progress=False,
                      figures=False)


# ---------------------------------------------------------------------------- bounded work
@pytest.mark.parametrize("argv, field, cap", [
    (["run", "--formulation", "gmpc", "--steps", "1000000000"], "steps:", "cap of 2 GiB"),
    (["run", "--formulation", "gmpc", "--reference", "butterfly", "--dt", "1e-05"], "steps:",
     "50 s at dt = 1e-05 s"),
    (["run", "--formulation", "gmpc", "--horizon", "100000"], "horizon:", "cap of 1000"),
    (["sweep", "fig5", "--grid", "horizon=1:1000000000:1"], "--grid horizon:",
     "cap of 10000"),
    (["sweep", "fig5", "--grid", "dt=linspace(0.01,0.02,100000)"], "--grid dt:",
     "cap of 10000"),
    (["experiment", "fig5", "--seeds", "1000000000"], "seeds:", "cap of 1000000"),
])
def test_work_above_a_cap_is_refused_before_allocating(tmp_path, capsys, argv, field, cap):
    import tracemalloc

    tracemalloc.start()
    code = main(argv + ["--out", str(tmp_path / "o")])
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    _one_line_error(capsys, code, field)
    assert peak < 200e6  # refused from the estimate, nothing big was allocated
    assert not (tmp_path / "o").exists()


def test_a_toml_run_of_a_trillion_steps_is_refused_at_load(capsys):
    d = _small()
    d["reference"] = {"kind": "circle", "steps": 10**12}
    with pytest.raises(ValidationError, match=r"^reference.steps: 1000000000000 steps .*cap"):
        ex.Experiment.from_dict(d)
    d["reference"] = {"kind": "circle", "duration": 60.0}
    d["seeds"] = 100_000
    with pytest.raises(ValidationError, match=r"^seeds: 100000 runs of 3e\+08 control steps"):
        ex.Experiment.from_dict(d)


def test_the_caps_lift_for_users_who_mean_it(monkeypatch):
    from gmpc import budget

    with pytest.raises(ValidationError, match="^horizon: 1001 is above the cap of 1000"):
        Spec(horizon=1001)
    monkeypatch.setenv("GMPC_NO_LIMITS", "1")
    assert budget.limits_lifted() and Spec(horizon=1001).horizon == 1001
    assert references.circle(steps=5).steps == 5
    assert budget.run_bytes(1000) == 1000 * budget.BYTES_PER_STEP


# ------------------------------------------------------------------- resume keyed on code
def test_a_run_made_by_other_code_is_redone_not_reused(tmp_path, monkeypatch):
    exp = ex.Experiment.from_dict(_small())
    first = ex.run_experiment(exp, tmp_path, progress=False, figures=False)
    stored = json.loads(next((tmp_path / "runs").glob("*/task.json")).read_text())
    assert stored["code"] == ex.code_fingerprint(None, None, "kinematic")
    assert stored["code"]["version"] == __import__("gmpc").__version__
    again = ex.run_experiment(exp, tmp_path, progress=False, figures=False)
    assert (again.executed, again.reused) == (0, 1)
    monkeypatch.setattr(schema, "code_fingerprint",
                        lambda *a: {"version": "9.9.9", "sources": "changed"})
    changed = ex.run_experiment(exp, tmp_path, progress=False, figures=False)
    assert (changed.executed, changed.reused) == (1, 0)
    assert first.runs["run_id"].tolist() == changed.runs["run_id"].tolist()


# ------------------------------------------------------------------------ clean shutdown
def _children(pid):
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = open(f"/proc/{d}/stat").read()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d))
    return out


def _alive(pid):
    try:
        state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.parametrize("sig", ["SIGKILL", "SIGINT"])
def test_killing_a_process_executor_experiment_leaves_no_workers(tmp_path, sig):
    import signal
    import subprocess
    import time

    script = tmp_path / "kill_me.py"
    script.write_text(
        "import sys\n"
        "from analysis.experiment import Experiment, run_experiment\n"
        "d = {'name': 'k', 'seeds': 40, 'reference': {'kind': 'circle', 'duration': 4.0},\n"
        "     'controllers': [{'label': 'G', 'controller': 'gmpc'}]}\n"
        "if __name__ == '__main__':\n"
        "    run_experiment(Experiment.from_dict(d), sys.argv[1], executor='process',\n"
        "                   workers=2, progress=False, figures=False)\n")
    proc = subprocess.Popen([sys.executable, str(script), str(tmp_path / "out")])
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not list((tmp_path / "out" / "runs").glob("g__*")):
            time.sleep(0.2)  # until the workers finish their first runs
        kids = _children(proc.pid)
        assert len(kids) >= 2, kids  # two workers (and the resource tracker)
    finally:
        proc.send_signal(getattr(signal, sig))
        proc.wait(timeout=60)  # an interrupt: the workers are terminated, not waited for
    deadline = time.time() + 10
    while time.time() < deadline and any(_alive(k) for k in kids):
        time.sleep(0.2)
    assert [k for k in kids if _alive(k)] == []


@pytest.mark.parametrize("call, field", [
    (lambda: references.from_inputs([["0.1", "0.2"]], 0.02), "u_d"),
    (lambda: references.from_inputs([[0.1, None]], 0.02), "u_d"),
    (lambda: references.circle(mu="0.15"), "mu"),
    (lambda: references.circle(dt="0.02"), "dt"),
    (lambda: references.circle(start=["0", 0, 0]), "start"),
    (lambda: references.Reference(np.zeros((2, 3, 3)), [[0.1, 0.0]], 0.02), "Reference.poses"),
])
def test_reference_inputs_are_numbers_not_strings(call, field):
    with pytest.raises(ValidationError) as info:
        call()
    assert info.value.field == field


@pytest.mark.parametrize("argv", [
    ["run", "--formulation", "gmpc", "--out", "/dev/null"],
    ["experiment", "fig5", "--out", ""],
    ["run", "--formulation", "gmpc", "--steps", "1000000000", "--out", "{tmp}/r"],
])
def test_a_real_process_prints_one_line_and_no_warning(tmp_path, argv):
    import subprocess

    env = {**os.environ, "PYTHONWARNINGS": "default"}  # any warning would be shown
    args = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    p = subprocess.run([sys.executable, "-m", "gmpc.cli", *args], capture_output=True,
                       text=True, env=env, timeout=120)
    assert p.returncode == 2
    assert p.stdout == ""
    assert len(p.stderr.splitlines()) == 1 and p.stderr.startswith("gmpc: error: "), p.stderr


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"gains": (2.0, 2.0)}, "gains"), ({"gains": (2.0, -1.0, 2.0)}, "gains"),
    ({"gains": (2.0, float("nan"), 2.0)}, "gains"), ({"gains": "abc"}, "gains"),
])
def test_error_feedback_gains_are_checked(kwargs, field):
    ref = references.circle(steps=5)
    with pytest.raises(ValidationError, match=f"^{field}: expected three"):
        ErrorFeedback(ref, **kwargs)
    assert ErrorFeedback(ref, gains=[1, 2, 3]).gains == (1.0, 2.0, 3.0)


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"kp": 0.0}, "kp"), ({"kd": -1.0}, "kd"), ({"xi_min": "x"}, "xi_min"),
    ({"kp": float("inf")}, "kp"),
])
def test_dfl_gains_are_checked(kwargs, field):
    with pytest.raises(ValidationError, match=f"^{field}: expected a finite number > 0"):
        DynamicFeedbackLinearization(references.circle(steps=5), **kwargs)
