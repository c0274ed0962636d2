"""Experiments on the researcher's own problem: file and Python references, dotted-path
sweeps and ``--set``, start sets, and the result schema documented from the code."""

import json
import math
import pickle
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis import paths
from analysis.experiment import (
    Experiment,
    build_reference,
    execute,
    load_experiment,
    run_experiment,
)
from analysis.plots import run_figures
from analysis.result_schema import schema_rst, sections
from analysis.sweep import sweep_experiment
from analysis.tables import deterministic, read_table, run_table, step_table
from gmpc.cli import main as gmpc_main
from gmpc.errors import ValidationError
from gmpc.reference_files import write_reference
from gmpc.references import circle, from_inputs

ROOT = Path(__file__).resolve().parents[1]
STARTS = [-0.04, 0.0, 0.04, 0.08]


def lemniscate(steps: int = 40, dt: float = 0.02, wobble: float = 0.3):
    """An own reference: speed and turn rate varying along the path."""
    t = np.arange(steps) * dt
    u = np.column_stack([0.15 + 0.03 * np.sin(2 * t), wobble * np.cos(3 * t)])
    return from_inputs(u, dt, (0.0, 0.0, 0.0))


def own_toml(folder: Path) -> Path:
    write_reference(lemniscate(), folder / "lemniscate.csv")
    toml = folder / "own.toml"
    toml.write_text(f"""
name = "own"
seeds = 1
[reference]
kind = "file"
path = "lemniscate.csv"
[start]
pose = [-0.05, 0.0, 0.0]
[sweep]
"start.pose[1]" = {STARTS}
horizon = [4, 8]
[[controllers]]
label = "GMPC"
controller = "gmpc"
solver = "daqp"
[[report.claims]]
text = "a start on the path tracks better than one 8 cm off it"
metric = "e_p_rmse"
lhs = "GMPC start.pose.1=0.0, horizon=8"
op = "<"
rhs = "GMPC start.pose.1=0.08, horizon=8"
""")
    return toml


@pytest.fixture(scope="module")
def own(tmp_path_factory):
    """The own-reference experiment run once in process (with figures and the report)."""
    folder = tmp_path_factory.mktemp("own")
    toml = own_toml(folder)
    res = run_experiment(load_experiment(toml), folder / "out", progress=False)
    return folder, toml, res


def test_paths_split_normalize_and_set():
    assert paths.split_path("start.pose[1]") == ("start", "pose", 1)
    assert paths.normalize("start.pose[1]") == paths.normalize("start.pose.1") == "start.pose.1"
    assert paths.normalize("constraints[2].radius") == "constraints.2.radius"
    data = {"start": {"pose": [0.0, 0.0, 0.0]}, "reference": {"kind": "circle"}}
    paths.set_path(data, "start.pose.1", 0.5)
    paths.set_path(data, "plant.kinematic.delay", 2)  # missing tables are created
    assert data["start"]["pose"] == [0.0, 0.5, 0.0] and data["plant"] == {"kinematic":
                                                                          {"delay": 2}}
    with pytest.raises(ValidationError, match=r"3 entries: index 3 is out of range \(valid: "
                                              r"0\.\.2\)"):
        paths.set_path(data, "start.pose.3", 1.0)
    with pytest.raises(ValidationError, match="not a list"):
        paths.set_path(data, "reference.kind.0", 1.0)
    for bad in ("start..pose", "start.pose[x]", "0.start", ""):
        with pytest.raises(ValidationError):
            paths.split_path(bad)


def test_own_csv_reference_sweeps_the_start_and_the_horizon(own):
    """The issue's "done when": a file reference, start.pose.1 x horizon = 8 runs whose
    results differ by the start; the swept values are columns of every table."""
    folder, _, res = own
    runs = res.runs
    assert len(runs) == 8 and res.failed == 0 and res.executed == 8
    assert set(runs["reference"]) == {"file"} and set(runs["steps"]) == {40}
    assert sorted(set(runs["start.pose.1"])) == STARTS
    assert sorted(set(runs["horizon"])) == [4, 8]
    by_start = runs.groupby("start.pose.1")["e_p_rmse"].mean()
    assert by_start.nunique() == 4 and by_start.loc[0.0] < by_start.loc[0.08]
    # The start really is the swept pose: the first step's y.
    first = res.steps[res.steps["k"] == 0].set_index("run_id")
    for _, r in runs.iterrows():
        assert first.loc[r["run_id"], "y"] == r["start.pose.1"]
    assert "start.pose.1" in res.summary.columns and len(res.summary) == 8
    assert "start.pose.1" in read_table(folder / "out" / "runs").columns
    assert "start.pose.1" in read_table(folder / "out" / "steps").columns
    assert "start.pose.1" in pd.read_csv(folder / "out" / "summary.csv").columns
    assert res.claims[0]["holds"]
    report = res.report.read_text()
    assert "kind = file" in report and "sha256 = " in report
    assert "`start.pose.1`, `horizon`" in report and "**holds**" in report
    assert (folder / "out" / "figures" / "ablation.png").is_file()
    task = json.loads(next((folder / "out" / "runs").glob("*/task.json")).read_text())
    assert len(task["task"]["reference"]["sha256"]) == 64
    # Figures group by a swept value (one series per start, pooled over the horizons).
    with pytest.warns(UserWarning, match="pools 2 runs"):  # the horizons differ
        figs = run_figures([folder / "out"], folder / "by_start", group_by="start.pose.1",
                           kinds=("errors",))
    assert figs["errors"][0].is_file()


def test_gmpc_experiment_sets_any_key_by_path(tmp_path, capsys):
    toml = tmp_path / "tiny.toml"
    toml.write_text('[reference]\nkind = "circle"\nduration = 0.2\n[start]\npose = [0.0, '
                    '0.0, 0.0]\n[[controllers]]\ncontroller = "gmpc"\nsolver = "daqp"\n')
    out = tmp_path / "out"
    assert gmpc_main(["experiment", str(toml), "--out", str(out), "--no-progress",
                      "--no-figures", "--set", "start.pose[1]=0.05", "--set", "horizon=4",
                      "--set", "plant.kinematic.delay=1"]) == 0
    capsys.readouterr()
    task = json.loads(next((out / "runs").glob("*/task.json")).read_text())["task"]
    assert task["start"] == [0.0, 0.05, 0.0] and task["spec"]["horizon"] == 4
    assert task["plant"]["delay"] == 1
    assert gmpc_main(["experiment", str(toml), "--out", str(out), "--set",
                      "start.pos[1]=0.05"]) == 2
    assert "start has: pose. Did you mean 'pose'?" in capsys.readouterr().err


@pytest.mark.parametrize(("name", "kwargs"), [
    pytest.param("process", {}, marks=pytest.mark.slow),  # ~10 s of worker start-up
    pytest.param("dask", {"executor_options": {"processes": False}},
                 marks=pytest.mark.extra("dask")),
], ids=["process-pool", "dask-threads"])
def test_own_reference_on_other_executors_gives_the_same_tables(own, tmp_path, name, kwargs):
    """Two points of the same dotted sweep on a pool: the same rows as in process."""
    folder, toml, res = own
    exp = load_experiment(toml).with_overrides({"sweep": {"start.pose[1]": [0.0, 0.08],
                                                          "horizon": [8]}})
    again = run_experiment(exp, tmp_path / "pool", executor=name, workers=2,
                           progress=False, figures=False, **kwargs)
    assert again.executed == 2 and again.failed == 0
    local = res.runs[res.runs["run_id"].isin(again.runs["run_id"])].reset_index(drop=True)
    pd.testing.assert_frame_equal(deterministic(again.runs).drop(columns="variant"),
                                  deterministic(local).drop(columns="variant"),
                                  check_exact=True)


def test_tasks_of_own_references_travel_to_worker_processes(own, tmp_path):
    """What a process pool or a Dask worker does with a task: unpickle it and run it. A
    file task and a Python-object task (a callable's sample) give the same run."""
    _, toml, res = own
    file_task = load_experiment(toml).tasks()[0]
    obj = Experiment.from_dict({"reference": lambda dt: lemniscate(dt=dt),
                                "start": {"pose": [-0.05, STARTS[0], 0.0]},
                                "controllers": [{"controller": "gmpc", "solver": "daqp",
                                                 "horizon": 4}]}).tasks()[0]
    for task in (file_task, obj):
        moved = pickle.loads(pickle.dumps(task))
        assert moved.hash == task.hash
        a, b = execute(task), execute(moved)
        pd.testing.assert_frame_equal(deterministic(step_table([a])),
                                      deterministic(step_table([b])), check_exact=True)
    e_file = res.runs.set_index("run_id").loc[file_task.run_id, "e_p_rmse"]
    assert run_table([execute(obj)])["e_p_rmse"].iloc[0] == pytest.approx(e_file, rel=1e-12)


def test_resume_redoes_the_runs_of_a_changed_file(tmp_path):
    toml = own_toml(tmp_path)
    exp = load_experiment(toml)
    first = run_experiment(exp, tmp_path / "out", progress=False, figures=False)
    same = run_experiment(load_experiment(toml), tmp_path / "out", progress=False,
                          figures=False)
    assert (same.executed, same.reused) == (0, 8)
    old_hash = exp.tasks()[0].reference["sha256"]
    write_reference(lemniscate(wobble=0.6), tmp_path / "lemniscate.csv")
    with pytest.raises(ValidationError, match="changed since the experiment was loaded") as err:
        build_reference(exp.tasks()[0].reference)  # a task made before the change
    assert old_hash in str(err.value)
    changed = run_experiment(load_experiment(toml), tmp_path / "out", progress=False,
                             figures=False)
    assert (changed.executed, changed.reused) == (8, 0)
    assert not np.allclose(changed.runs["e_p_rmse"], first.runs["e_p_rmse"])


def test_fig6_sweeps_the_reference_speed(tmp_path, capsys):
    """``gmpc sweep fig6 --grid reference.mu=0.1,0.2`` gives two distinct runs."""
    out = tmp_path / "mu"
    argv = ["sweep", "fig6", "--grid", "reference.mu=0.1,0.2", "--controllers", "GMPC",
            "--seeds", "1", "--set", "reference.duration=1.0", "--out", str(out),
            "--no-progress", "--no-figures"]
    assert gmpc_main(argv) == 0
    assert "2 runs (2 executed, 0 reused, 0 failed)" in capsys.readouterr().out
    runs = read_table(out / "runs")
    assert sorted(runs["reference.mu"]) == [0.1, 0.2] and runs["run_id"].nunique() == 2
    assert runs["e_p_rmse"].nunique() == 2
    tasks = [json.loads(p.read_text())["task"] for p in sorted((out / "runs").glob(
        "*/task.json"))]
    assert sorted(t["reference"]["mu"] for t in tasks) == [0.1, 0.2]
    assert {t["reference"]["steps"] for t in tasks} == {50}  # --set reference.duration


@pytest.mark.parametrize(("axis", "match"), [
    ("refrence.mu", "Did you mean 'reference.mu'"),
    ("horizn", "Did you mean 'horizon'"),
    ("reference.muu", r"valid: kind, duration, steps, mu, omega, start\. Did you mean 'mu'"),
    ("plant.kinemtic.delay", "Did you mean 'kinematic'"),
    ("plant.kinematic.dealy", "Did you mean 'delay'"),
    ("start.pose.3", r"index 3 is out of range \(valid: 0\.\.2\)"),
    ("start.x.uniform.1", "start.x.uniform is not set"),
    ("Q.3", r"Q has 3 entries: index 3 is out of range"),
    ("constraints.0.radius", "the resolved spec has no key 'constraints'"),
    ("horizon.0", "not a list"),
])
def test_unknown_paths_are_refused_with_the_valid_ones(axis, match):
    base = Experiment.from_dict({"reference": {"kind": "circle", "duration": 0.2},
                                 "start": {"pose": [0.0, 0.0, 0.0]},
                                 "controllers": [{"controller": "gmpc", "solver": "daqp"}]})
    with pytest.raises(ValidationError, match=match):
        sweep_experiment(base, {axis: [1]})


def test_paths_into_specs_plants_and_start_distributions():
    data = {"seeds": 2, "reference": {"kind": "circle", "duration": 0.2},
            "start": {"x": {"uniform": [-0.2, 0.0]}},
            "controllers": [{"label": "G", "controller": "gmpc", "solver": "daqp",
                             "constraints": [{"kind": "obstacle", "centre": [1.0, 1.0],
                                              "radius": 0.1}]},
                            {"label": "F", "controller": "fbc"}]}
    exp = Experiment.from_dict({**data, "sweep": {"constraints.0.radius": [0.1, 0.2],
                                                  "Q.0": [10.0, 20.0],
                                                  "plant.kinematic.delay": [0, 2],
                                                  "start.x.uniform.1": [-0.1, 0.0]}})
    tasks = exp.tasks()
    gmpc = [t for t in tasks if t.controller == "gmpc"]
    assert len(gmpc) == 16 * 2 and len(tasks) == 16 * 2 + 4 * 2  # fbc: the plant and start
    assert {t.spec["constraints"][0]["radius"] for t in gmpc} == {0.1, 0.2}
    assert {t.spec["Q"][0] for t in gmpc} == {10.0, 20.0}
    assert {t.spec["Q"][1] for t in gmpc} == {20000.0}  # the rest of the resolved default
    assert {t.plant.get("delay", 0) for t in tasks} == {0, 2}
    hi = [t.start[0] for t in tasks if t.params["start.x.uniform.1"] == -0.1]
    assert max(hi) <= -0.1 and len(hi) == len(tasks) // 2
    # --set by path: the experiment's tables once, a spec path on every MPC controller.
    fixed = Experiment.from_dict(data).with_settings({"Q[0]": 5.0, "reference.mu": 0.1,
                                                      "plant.kinematic.delay": 1})
    t = fixed.tasks()
    assert t[0].spec["Q"][0] == 5.0 and t[0].reference["mu"] == 0.1
    assert {x.plant["delay"] for x in t} == {1}
    with pytest.raises(ValidationError, match="a controller sets spec fields only"):
        Experiment.from_dict({**data, "controllers": [{"controller": "gmpc",
                                                       "reference.mu": 0.1}]})


def test_python_reference_objects_and_callables_and_start_sets(tmp_path):
    ref = circle(0.15, 0.2, 0.02, 20)
    poses = [[-0.05, 0.0, 0.0], [0.0, -0.05, 0.1], [0.02, 0.02, 0.0]]
    base = {"name": "py", "start": {"poses": poses},
            "controllers": [{"controller": "gmpc", "solver": "daqp"}]}
    exp = Experiment.from_dict({**base, "reference": ref})
    assert exp.seeds == (0, 1, 2) and exp.dt == 0.02
    np.testing.assert_allclose([t.start for t in exp.tasks()], poses, atol=1e-15)
    res = run_experiment(exp, tmp_path / "obj", progress=False, figures=False)
    assert res.failed == 0 and res.runs["e_p_rmse"].nunique() == 3
    # A callable of dt: sampled at each variant's period; its content hash is the identity.
    calls = []

    def make(dt):
        calls.append(dt)
        return circle(0.15, 0.2, dt, int(round(0.4 / dt)))

    swept = Experiment.from_dict({**base, "reference": make, "sweep": {"dt": [0.02, 0.04]}})
    tasks = swept.tasks()
    assert sorted(set(calls)) == [0.02, 0.04]
    assert sorted({t.reference["steps"] for t in tasks}) == [10, 20]
    assert len({t.reference["sha256"] for t in tasks}) == 2 and len({t.hash for t in tasks}) == 6
    assert json.dumps(tasks[0].to_dict())  # plain data: the object by its description
    # The same run from a Reference object and from the file it was written to.
    write_reference(ref, tmp_path / "c.csv")
    from_file = Experiment.from_dict({**base, "reference": {"kind": "file",
                                                            "path": str(tmp_path / "c.csv")}})
    a, b = run_experiment(from_file, tmp_path / "file", progress=False, figures=False), res
    np.testing.assert_allclose(a.runs["e_p_rmse"], b.runs["e_p_rmse"], rtol=1e-12)
    # A grid of starts, relative to the reference's first pose.
    grid = Experiment.from_dict({**base, "reference": ref, "start": {
        "grid": {"x": {"linspace": [-0.1, 0.1, 3]}, "theta": [0.0, 0.5]}, "relative": True}})
    assert len(grid.seeds) == 6
    assert [t.start for t in grid.tasks()][:2] == [(-0.1, 0.0, 0.0), (-0.1, 0.0, 0.5)]
    with pytest.raises(ValidationError, match="give 3 seeds"):
        Experiment.from_dict({**base, "reference": ref, "seeds": 2})
    with pytest.raises(ValidationError, match="differs from the period"):
        Experiment.from_dict({**base, "reference": ref, "dt": 0.05})
    with pytest.raises(ValidationError, match="exceed the 20 steps"):
        Experiment.from_dict({**base, "reference": {"kind": "object", "object": ref,
                                                    "duration": 1.0}})
    with pytest.raises(ValidationError, match="reference.path"):
        Experiment.from_dict({**base, "reference": {"kind": "file", "path": "missing.csv"}})


def test_bad_values_are_validation_errors():
    """Issue 25's leftovers: a string linspace count, an overflowing expression, a group_by
    that names no column."""
    base = {"reference": {"kind": "circle", "duration": 0.2},
            "controllers": [{"controller": "gmpc", "solver": "daqp"}]}
    with pytest.raises(ValidationError, match="n an integer >= 1"):
        Experiment.from_dict({**base, "sweep": {"horizon": {"linspace": [1, 5, "3"]}}})
    with pytest.raises(ValidationError, match="overflows"):
        Experiment.from_dict({**base, "start": {"x": "10**10**10"}})
    with pytest.raises(ValidationError, match="overflows"):
        Experiment.from_dict({**base, "sweep": {"dt": {"range": [0.01, "10**10**10", 1]}}})
    with pytest.raises(ValidationError, match=r"report.group_by.*Did you mean 'horizon'"):
        Experiment.from_dict({**base, "report": {"group_by": ["horizn"]}})
    with pytest.raises(ValidationError, match="the same axis as 'start.pose.1'"):
        Experiment.from_dict({**base, "start": {"pose": [0.0, 0.0, 0.0]},
                              "sweep": {"start.pose.1": [0.1], "start.pose[1]": [0.2]}})
    ok = Experiment.from_dict({**base, "sweep": {"reference.mu": [0.1, 0.2]},
                               "report": {"group_by": ["reference.mu"]}})
    assert ok.report.group_by == ("reference.mu",)


def test_a_repeat_from_spec_toml_refuses_a_changed_file(tmp_path, capsys):
    path = tmp_path / "ref.csv"
    write_reference(lemniscate(), path)
    run = tmp_path / "run"
    assert gmpc_main(["run", "--reference", f"file:{path}", "--solver", "daqp",
                      "--out", str(run)]) == 0
    spec = (run / "spec.toml").read_text()
    sha = re.search(r'reference_sha256 = "([0-9a-f]{64})"', spec).group(1)
    assert gmpc_main(["run", "--spec", str(run / "spec.toml"), "--out",
                      str(tmp_path / "again")]) == 0
    a = pd.read_csv(run / "steps.csv")
    b = pd.read_csv(tmp_path / "again" / "steps.csv")
    assert a["e_p"].equals(b["e_p"])
    write_reference(lemniscate(wobble=0.5), path)
    capsys.readouterr()
    assert gmpc_main(["run", "--spec", str(run / "spec.toml"), "--out",
                      str(tmp_path / "changed")]) == 2
    err = capsys.readouterr().err
    assert "changed since the run" in err and sha in err
    assert not (tmp_path / "changed").exists()


def test_the_schema_page_is_generated_and_current():
    page = (ROOT / "docs" / "result_schema.rst").read_text(encoding="utf-8")
    assert page == schema_rst(), "regenerate: python -m analysis.result_schema > " \
                                 "docs/result_schema.rst"


def _documented(title: str) -> set[str]:
    sec = next(s for s in sections() if s.title.startswith(title))
    return {r.name for r in sec.rows}


def _covered(names, documented, axes=()):
    missing = []
    for n in names:
        if n in documented or n in axes or (re.fullmatch(r"clearance_\d+", n)
                                            and "clearance_j" in documented):
            continue
        missing.append(n)
    return missing


def test_the_schema_lists_every_column_of_real_outputs(own, tmp_path, capsys):
    """Every column of a constrained run's steps.csv / summary.json and of an experiment's
    tables is on the page (sweep axes and per-obstacle columns by their patterns)."""
    spec = tmp_path / "spec.toml"
    spec.write_text('formulation = "gmpc"\nsolver = "daqp"\n[[constraints]]\nkind = '
                    '"obstacle"\ncentre = [0.3, 0.9]\nradius = 0.1\n[[constraints]]\n'
                    'kind = "rate_limit"\nmax_rate = [1.0, 20.0]\n')
    run = tmp_path / "run"
    assert gmpc_main(["run", "--spec", str(spec), "--steps", "30", "--out", str(run)]) == 0
    steps_cols = pd.read_csv(run / "steps.csv").columns
    assert "clearance_0" in steps_cols and "violation" in steps_cols
    assert _covered(steps_cols, _documented("steps.csv")) == []
    summary = json.loads((run / "summary.json").read_text())
    assert "clearance_min" in summary
    assert _covered(summary, _documented("summary.json")) == []
    _, _, res = own
    axes = ["start.pose.1"]
    assert _covered(res.runs.columns, _documented("runs.parquet"), axes) == []
    assert _covered(res.steps.columns, _documented("steps.parquet"), axes) == []
    assert _covered(res.summary.columns, _documented("summary.csv"), axes) == []
    capsys.readouterr()
    assert gmpc_main(["list", "columns"]) == 0
    text = capsys.readouterr().out
    for title in ("steps.csv", "summary.json", "steps.parquet", "runs.parquet", "summary.csv"):
        assert title in text
    for name in ("controller_time_median_s", "clearance_j", "e_p_rmse_std", "n_errors",
                 "schema_version", "t_conv_e_p_s_n"):
        assert re.search(rf"^\s+{name}\s", text, re.M), name
    assert math.isfinite(res.runs["e_p_rmse"].max())
