"""Executors: in-process, process pool and Dask give identical tables."""

import dataclasses

import pandas as pd
import pytest

from analysis import executors
from analysis.experiment import Experiment, execute, run_experiment
from analysis.tables import RunFailure, deterministic, run_table, step_table
from gmpc.errors import ValidationError

# Reusable (daqp, ipopt) and non-reusable (osqp: solver memory) controllers, feedback laws,
# random starts and plant noise: everything that could make a run depend on its executor.
MIXED = {
    "name": "mixed",
    "seeds": 2,
    "reference": {"kind": "circle", "mu": 0.15, "omega": 0.2, "duration": 0.6},
    "plant": {"kinematic": {"twist_noise_std": [0.002, 0.0, 0.01]}},
    "start": {"x": {"uniform": [-0.1, 0.0]}, "y": {"normal": [-0.05, 0.02]},
              "theta": {"uniform": ["-pi/6", 0.0]}},
    "controllers": [
        {"label": "GMPC", "controller": "gmpc", "solver": "daqp"},
        {"label": "GMPC osqp", "controller": "gmpc", "solver": "osqp"},
        {"label": "NMPC", "controller": "nmpc_euler", "preset": "official"},
        {"label": "FBC", "controller": "fbc"},
        {"label": "DFL", "controller": "dfl"},
    ],
}


def _square(x: int) -> int:
    if x == 3:
        raise RuntimeError("three")
    return x * x


@pytest.fixture(scope="module")
def reference_tables(tmp_path_factory):
    res = run_experiment(Experiment.from_dict(MIXED), tmp_path_factory.mktemp("local"),
                         executor="local", progress=False, figures=False)
    assert res.failed == 0 and len(res.runs) == 10
    return deterministic(res.runs), deterministic(res.steps)


@pytest.mark.parametrize(("name", "kwargs"), [
    ("process", {"workers": 2}),
    pytest.param("dask", {"workers": 2, "executor_options": {"processes": False}},
                 marks=pytest.mark.extra("dask")),
    pytest.param("dask", {"workers": 2}, marks=pytest.mark.extra("dask")),
], ids=["process-pool", "dask-localcluster-threads", "dask-localcluster-processes"])
def test_executors_give_identical_tables(name, kwargs, reference_tables, tmp_path):
    res = run_experiment(Experiment.from_dict(MIXED), tmp_path, executor=name,
                         progress=False, figures=False, **kwargs)
    runs, steps = reference_tables
    assert res.executed == 10 and res.failed == 0
    pd.testing.assert_frame_equal(deterministic(res.runs), runs, check_exact=True)
    pd.testing.assert_frame_equal(deterministic(res.steps), steps, check_exact=True)
    assert runs["e_p_rmse"].gt(0).all() and runs["e_p_rmse"].nunique() == 10


def test_reused_controller_equals_fresh_one():
    """Runs through the per-worker controller cache equal runs on fresh controllers."""
    tasks = Experiment.from_dict(MIXED).tasks()
    cached = [execute(t) for t in tasks] + [execute(t) for t in reversed(tasks)]
    n = len(tasks)
    for a, b in zip(cached[:n], reversed(cached[n:]), strict=True):
        pd.testing.assert_frame_equal(deterministic(step_table([a])),
                                      deterministic(step_table([b])), check_exact=True)
    assert run_table(cached[:n])["steps"].tolist() == [30] * n


def test_executor_map_reports_task_exceptions():
    with executors.make_executor("local") as ex:
        out = dict(ex.map(_square, [1, 2, 3, 4]))
    assert out[1] == 4 and out[3] == 16 and isinstance(out[2], RuntimeError)
    with executors.make_executor("process", workers=2) as ex:
        out = dict(ex.map(_square, [0, 1, 2, 3, 4, 5]))
    assert [out[i] for i in (0, 1, 2, 4, 5)] == [0, 1, 4, 16, 25]
    assert isinstance(out[3], RuntimeError) and str(out[3]) == "three"
    assert ex.describe() == "process (2 workers)"


def _die_on_two(x: int) -> object:
    import os

    if x == 2:
        os._exit(7)  # a crash in native code looks like this to the pool
    if x == 4:
        return lambda: x  # a result that does not pickle
    return x + 10


def test_a_crashing_worker_fails_its_own_task_only():
    with executors.make_executor("process", workers=2) as ex:
        out = dict(ex.map(_die_on_two, list(range(7))))
        pids = [w.proc.pid for w in ex._pool]
    assert sorted(out) == list(range(7))
    assert [out[i] for i in (0, 1, 3, 5, 6)] == [10, 11, 13, 15, 16]
    assert isinstance(out[2], executors.WorkerDiedError)
    assert "task 2 exited (exit code 7)" in str(out[2])
    assert isinstance(out[4], RuntimeError) and "could not be sent back" in str(out[4])
    assert len(pids) == 2  # the dead worker was replaced


def test_execute_turns_exceptions_into_failures():
    bad = dict(MIXED, controllers=[{"label": "bad", "controller": "dfl",
                                    "options": {"kp": "x"}}])
    with pytest.raises(ValidationError,
                       match=r"^controllers\[0\]\.options: kp: expected a finite number > 0"):
        Experiment.from_dict(bad)  # bad options are refused at load
    good = dict(MIXED, controllers=[{"label": "bad", "controller": "dfl"}])
    (task, _) = Experiment.from_dict(good).tasks()
    out = execute(dataclasses.replace(task, options={"kp": "x"}))  # past the load check
    assert isinstance(out, RunFailure) and out.meta["run_id"] == "bad__s000"
    assert out.error == "ValidationError: kp: expected a finite number > 0, got 'x'"
    assert "kp" in out.traceback


def test_make_executor_validates():
    with pytest.raises(ValidationError, match="Did you mean 'dask'"):
        executors.make_executor("dusk")
    with pytest.raises(ValidationError, match="scheduler"):
        executors.make_executor("process", scheduler="tcp://localhost:8786")
    with pytest.raises(ValidationError, match="workers"):
        executors.make_executor("process", workers=0)
    assert executors.default_workers() >= 1


@pytest.mark.extra("dask")
def test_dask_scheduler_address(reference_tables, tmp_path):
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster:
        res = run_experiment(Experiment.from_dict(MIXED), tmp_path, executor="dask",
                             scheduler=cluster.scheduler_address, progress=False,
                             figures=False)
        assert cluster.scheduler_address in (tmp_path / "report.md").read_text()
    pd.testing.assert_frame_equal(deterministic(res.runs), reference_tables[0],
                                  check_exact=True)
