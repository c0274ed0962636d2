"""Experiment files: schema validation, expansion into runs, failures, resume, CLI."""

import copy
import json
import math

import numpy as np
import pandas as pd
import pytest

from analysis import experiment as ex
from analysis.tables import deterministic, read_table, table_format
from gmpc.cli import main as gmpc_main
from gmpc.errors import ValidationError

SMALL = {
    "name": "small",
    "robot": "turtlebot3",
    "seeds": 2,
    "reference": {"kind": "circle", "mu": 0.15, "omega": 0.2, "duration": 1.0},
    "start": {"x": {"uniform": [-0.1, 0.0]}, "y": {"uniform": [-0.1, 0.0]},
              "theta": {"uniform": ["-pi/6", 0.0]}},
    "controllers": [
        {"label": "GMPC", "controller": "gmpc", "preset": "official", "solver": "daqp"},
        {"label": "FBC", "controller": "fbc"},
    ],
    "report": {"claims": [{"metric": "e_p_rmse", "lhs": "GMPC", "op": "<", "rhs": "FBC"}]},
    "quick": {"seeds": 1, "reference": {"duration": 0.5}},
}


def small(**changes):
    d = copy.deepcopy(SMALL)
    d.update(changes)
    return d


@pytest.mark.parametrize(("path", "value", "field", "hint"), [
    (("seed",), 3, "seed", "seeds"),
    (("reference", "omgea"), 0.2, "reference.omgea", "omega"),
    (("start", "tehta"), 0.0, "start.tehta", "theta"),
    (("controllers", 0, "shceme"), "naive", "controllers[0].shceme", "scheme"),
    (("plant", "kinematik"), {}, "plant.kinematik", "kinematic"),
    (("report", "group_bye"), ["label"], "report.group_bye", "group_by"),
    (("sweep", "horizn"), [5, 10], "sweep.horizn", "horizon"),
    (("quick", "sedes"), 1, "quick.sedes", "seeds"),
    (("report", "claims", 0, "metirc"), "e_p_ss", "report.claims[0].metirc", "metric"),
], ids=lambda v: v if isinstance(v, str) else None)
def test_unknown_keys_name_the_key_and_the_nearest(path, value, field, hint):
    d = small()
    node = d
    for p in path[:-1]:
        node = node.setdefault(p, {}) if isinstance(p, str) else node[p]
    node[path[-1]] = value
    with pytest.raises(ValidationError) as err:
        ex.Experiment.from_dict(d)
    assert err.value.field == field
    assert f"Did you mean {hint!r}?" in str(err.value)


@pytest.mark.parametrize(("changes", "field"), [
    ({"controllers": [{"controller": "gmpc", "horizon": 0}]}, "horizon"),
    ({"controllers": [{"controller": "gmcp"}]}, "controllers[0].controller"),
    ({"controllers": [{"controller": "fbc", "horizon": 5}]}, "controllers[0].horizon"),
    ({"controllers": []}, "controllers"),
    ({"seeds": 0}, "seeds"),
    ({"reference": {"kind": "circle"}}, "reference.duration"),
    ({"reference": {"kind": "square", "duration": 1.0}}, "reference.kind"),
    ({"start": {"x": {"uniform": [0.1, -0.1]}}}, "start.x.uniform"),
    ({"start": {"theta": "pi/"}}, "start.theta"),
    ({"report": {"claims": [{"metric": "e_p_ss", "lhs": "GMPC", "op": "<",
                             "rhs": "NMPC"}]}}, "report.claims[0].rhs"),
])
def test_invalid_values_raise_naming_the_field(changes, field):
    with pytest.raises(ValidationError) as err:
        ex.Experiment.from_dict(small(**changes))
    assert field in str(err.value)


def test_expansion_seeds_starts_and_sweeps():
    exp = ex.Experiment.from_dict(small(report={}, sweep={"horizon": {"range": [5, 15, 5]},
                                               "backend_solver": [
                                                   {"backend": "casadi", "solver": "daqp"},
                                                   {"backend": "casadi", "solver": "osqp"}]}))
    assert len(exp.variants) == 3 * 2 + 1  # the sweep applies to MPC entries only
    assert exp.labels[0] == "GMPC horizon=5, backend_solver=casadi/daqp"
    assert exp.labels[-1] == "FBC"
    tasks = exp.tasks()
    assert len(tasks) == 7 * 2 and len({t.run_id for t in tasks}) == 14
    assert tasks[0].run_id == "gmpc-horizon-5-backend-solver-casadi-daqp__s000"
    assert [t.spec["horizon"] for t in tasks[:12:2]] == [5, 5, 10, 10, 15, 15]
    assert tasks[2].spec["solver"] == "osqp" and tasks[2].params == {
        "horizon": 5, "backend_solver": "casadi/osqp"}
    # Same seed -> same start for every controller (paired); within the bounds.
    by_seed = {}
    for t in tasks:
        by_seed.setdefault(t.seed, set()).add(t.start)
    assert all(len(v) == 1 for v in by_seed.values())
    s0, s1 = by_seed[0].pop(), by_seed[1].pop()
    rng = np.random.default_rng(1)
    expected = (rng.uniform(-0.1, 0.0), rng.uniform(-0.1, 0.0), rng.uniform(-math.pi / 6, 0))
    np.testing.assert_allclose(s1, expected, rtol=0, atol=0)
    assert s0 != s1 and -0.1 <= s0[0] <= 0 and -math.pi / 6 <= s0[2] <= 0
    # Resolved reference: 1 s at 50 Hz; the spec carries the experiment's robot and dt.
    assert tasks[0].reference == {"kind": "circle", "mu": 0.15, "omega": 0.2, "dt": 0.02,
                                  "steps": 50}
    assert tasks[0].spec["robot"] == "turtlebot3" and tasks[0].spec["dt"] == 0.02
    assert tasks[0].hash != tasks[1].hash


def test_relative_start_and_quick_overrides():
    exp = ex.Experiment.from_dict(small(
        reference={"kind": "circle", "mu": 0.15, "omega": 0.2, "duration": 2.0,
                   "start": [1.0, 2.0, "pi/2"]},
        start={"relative": True, "x": 0.1, "y": 0.0, "theta": 0.0}))
    t = exp.tasks()[0]
    np.testing.assert_allclose(t.start, (1.0, 2.1, math.pi / 2), atol=1e-12)
    q = exp.quick_version()
    assert q.seeds == (0,) and q.tasks()[0].reference["steps"] == 25
    assert q.reference["mu"] == 0.15  # merged, not replaced
    assert q.title.endswith("(quick)")


def test_failing_run_is_recorded_reported_and_retried(tmp_path):
    # a run that fails at run time: SCS capped at one iteration (max_iter), strict
    d = small(controllers=SMALL["controllers"] + [
        {"label": "broken", "controller": "gmpc", "backend": "cvxpy", "solver": "scs",
         "solver_options": {"max_iters": 1}, "options": {"strict": True}}])
    res = ex.run_experiment(ex.Experiment.from_dict(d), tmp_path, progress=False)
    assert (res.executed, res.reused, res.failed) == (6, 0, 2)
    runs = res.runs.set_index("run_id")
    assert list(runs.loc[["broken__s000", "broken__s001"], "status"]) == ["error", "error"]
    assert "max_iter" in runs.loc["broken__s000", "error"]
    assert math.isnan(runs.loc["broken__s000", "e_p_rmse"])
    assert (runs.loc[["gmpc__s000", "fbc__s001"], "status"] == "ok").all()
    summ = res.summary.set_index("label")
    assert summ.loc["broken", "n_errors"] == 2 and summ.loc["GMPC", "n_errors"] == 0
    assert summ.loc["GMPC", "e_p_rmse_mean"] > 0
    err = json.loads((tmp_path / "runs" / "broken__s000" / "error.json").read_text())
    assert "SolverError" in err["error"] and "Traceback" in err["traceback"]
    report = res.report.read_text()
    assert "## Failed runs" in report and "broken__s001" in report
    assert "| broken | gmpc/improved | scs | 0 (+2 failed) |" in res.summary_md
    # Resume: the four finished runs are reused, the failed ones retried.
    again = ex.run_experiment(ex.Experiment.from_dict(d), tmp_path, progress=False,
                              figures=False)
    assert (again.executed, again.reused, again.failed) == (2, 4, 2)
    pd.testing.assert_frame_equal(deterministic(again.runs), deterministic(res.runs))


def test_resume_reuses_only_unchanged_runs(tmp_path):
    exp = ex.Experiment.from_dict(small())
    first = ex.run_experiment(exp, tmp_path, progress=False, figures=False)
    assert (first.executed, first.reused, first.failed) == (4, 0, 0)
    stored = read_table(tmp_path / "runs")
    assert list(stored["run_id"]) == list(first.runs["run_id"])
    np.testing.assert_array_equal(stored["e_p_rmse"], first.runs["e_p_rmse"])
    second = ex.run_experiment(exp, tmp_path, progress=False, figures=False)
    assert (second.executed, second.reused) == (0, 4)
    pd.testing.assert_frame_equal(deterministic(second.runs), deterministic(first.runs))
    pd.testing.assert_frame_equal(deterministic(second.steps), deterministic(first.steps))
    # A changed task (another start distribution) is redone; a new seed is added.
    changed = exp.with_overrides({"seeds": 3, "start": {"x": {"uniform": [-0.2, -0.1]}}})
    third = ex.run_experiment(changed, tmp_path, progress=False, figures=False)
    assert (third.executed, third.reused) == (6, 0)
    assert not list((tmp_path / "runs").glob(".*"))  # no temporary folders left
    # Claims are evaluated on the per-label means.
    (claim,) = third.claims
    gm = third.summary.set_index("label").loc["GMPC", "e_p_rmse_mean"]
    assert claim["lhs_value"] == pytest.approx(gm) and claim["holds"] == (
        claim["lhs_value"] < claim["rhs_value"])


def test_monte_carlo_summary_is_deterministic(tmp_path):
    exp = ex.Experiment.from_dict(small(seeds=3))
    a = ex.run_experiment(exp, tmp_path / "a", progress=False, figures=False)
    b = ex.run_experiment(exp, tmp_path / "b", progress=False, figures=False, resume=False)
    pd.testing.assert_frame_equal(deterministic(a.summary), deterministic(b.summary),
                                  check_exact=True)
    gm = a.runs[a.runs.label == "GMPC"]["e_R_rmse"]
    assert a.summary.loc[0, "e_R_rmse_mean"] == pytest.approx(gm.mean(), rel=1e-12)
    assert a.summary.loc[0, "e_R_rmse_std"] == pytest.approx(gm.std(ddof=1), rel=1e-12)
    assert a.summary.loc[0, "n_runs"] == 3 and a.summary.loc[0, "e_R_rmse_std"] > 0


def test_cli_experiment_writes_every_output(tmp_path, capsys):
    toml = tmp_path / "tiny.toml"
    toml.write_text("""
title = "tiny"
seeds = [3]
[reference]
kind = "butterfly"
duration = 1.0
[start]
relative = true
pose = [0.02, -0.02, 0.1]
[[controllers]]
label = "GMPC"
controller = "gmpc"
[[controllers]]
label = "DFL"
controller = "dfl"
[report]
figures = ["paths", "errors"]
""")
    out = tmp_path / "out"
    assert gmpc_main(["experiment", str(toml), "--out", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "tiny: 2 runs (2 executed, 0 reused, 0 failed)" in text
    assert "| GMPC | gmpc/improved | daqp | 1 |" in text
    ext = table_format()
    for f in (f"runs.{ext}", f"steps.{ext}", "summary.csv", "summary.md", "report.md",
              "experiment.json", "figures/paths.png", "figures/errors.svg",
              "runs/gmpc__s003/steps.csv", "runs/dfl__s003/task.json"):
        assert (out / f).is_file(), f
    steps = read_table(out / "steps")
    assert len(steps) == 2 * 50 and set(steps["seed"]) == {3}
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary["label"]) == ["GMPC", "DFL"]
    assert "![paths](figures/paths.png)" in (out / "report.md").read_text()
    # A bad file: one-line error, exit status 2.
    toml.write_text(toml.read_text().replace("seeds = [3]", "sedes = [3]"))
    assert gmpc_main(["experiment", str(toml), "--out", str(out)]) == 2
    assert "sedes: unknown key" in capsys.readouterr().err
    assert gmpc_main(["experiment", "fig55", "--out", str(out)]) == 2
    assert "Did you mean 'fig5'?" in capsys.readouterr().err


def test_bundled_experiments_parse():
    names = ex.list_experiments()
    assert {"fig5", "fig6", "fig7", "fig8", "fig9", "ablation", "heading_wrap"} <= set(names)
    fig6 = ex.load_experiment("fig6")
    assert len(fig6.seeds) == 50 and fig6.labels == ["GMPC", "NMPC", "FBC"]
    nmpc = fig6.variants[1].spec
    assert (nmpc["formulation"], nmpc["scheme"], nmpc["solver"], nmpc["Q"]) == (
        "nmpc_euler", "raw", "ipopt", [200.0, 200.0, 0.0])
    starts = np.array([t.start for t in fig6.tasks() if t.label == "GMPC"])
    assert starts[:, :2].min() >= -0.2 and starts[:, :2].max() <= 0.0
    assert starts[:, 2].min() >= -math.pi / 6 and starts[:, 2].max() <= 0.0
    fig9 = ex.load_experiment("fig9")
    assert [v.dt for v in fig9.variants] == [0.02, 0.02, 0.2, 0.2]
    assert [t.reference["steps"] for t in fig9.tasks()] == [2500, 2500, 250, 250]
    abl = ex.load_experiment("ablation")
    assert len(abl.variants) == 3 * 3 * 3 * 4
    assert len(abl.quick_version().variants) == 3 * 2 * 2 * 2
    for name in names:
        exp = ex.load_experiment(name)
        assert exp.tasks(plant="mujoco")[0].plant["kind"] == "mujoco"


def test_interrupted_experiment_resumes_without_duplicates_or_losses(tmp_path):
    """Simulate a kill mid-experiment: one run folder never written, one half-written
    temporary folder left behind, the tables not yet written. Resuming redoes exactly the
    missing run and gives the same tables as an uninterrupted experiment."""
    import shutil

    exp = ex.Experiment.from_dict(small())
    full = ex.run_experiment(exp, tmp_path / "full", progress=False, figures=False)
    out = tmp_path / "interrupted"
    ex.run_experiment(exp, out, progress=False, figures=False)
    runs = sorted(p for p in (out / "runs").iterdir() if not p.name.startswith("."))
    victim = runs[-1]
    half = victim.parent / f".{victim.name}.deadbeef.tmp"  # what a kill during a write leaves
    shutil.copytree(victim, half)
    (half / "steps.csv").write_text("t,x\n0.0,")
    shutil.rmtree(victim)
    for f in (f"runs.{table_format()}", "summary.csv", "summary.md"):
        (out / f).unlink(missing_ok=True)
    again = ex.run_experiment(exp, out, progress=False, figures=False)
    assert (again.executed, again.reused, again.failed) == (1, len(runs) - 1, 0)
    ids = list(again.runs["run_id"])
    assert len(ids) == len(set(ids)) == len(runs)
    pd.testing.assert_frame_equal(deterministic(again.runs), deterministic(full.runs))
