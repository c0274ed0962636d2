"""Optional extras: without one, the features that need it fail with one line naming it.

The missing packages are simulated by ``sys.modules[name] = None`` (what ``import name``
then refuses); ``make test-core`` runs the whole suite in a venv that really lacks them.
"""

from __future__ import annotations

import importlib.util
import logging
import sys

import numpy as np
import pandas as pd
import pytest

import problems
from analysis import tables
from analysis.executors import make_executor
from analysis.experiment import Experiment, run_experiment
from gmpc.cli import main as gmpc_main
from gmpc.compile import compile_problem
from gmpc.errors import (
    EXTRAS,
    MissingExtraError,
    UnknownNameError,
    ValidationError,
    require_extra,
)
from gmpc.lie import se2
from gmpc.references import circle
from gmpc.spec import Spec

TINY = {
    "name": "tiny",
    "robot": "turtlebot3",
    "seeds": 1,
    "reference": {"kind": "circle", "mu": 0.15, "omega": 0.2, "duration": 0.2},
    "start": {"x": -0.05, "y": 0.0, "theta": 0.0},
    "controllers": [{"label": "GMPC", "controller": "gmpc", "solver": "daqp"}],
}


def hide(monkeypatch: pytest.MonkeyPatch, extra: str) -> None:
    """Make the modules of ``extra`` (and whatever imported them) unimportable.

    pyarrow stays loaded (pandas, having imported it, uses it internally): for it only
    the check of :func:`require_extra` is made to see no pyarrow.
    """
    if extra == "parquet":
        real = importlib.util.find_spec
        monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a, **k: None if (
            name.split(".")[0] == "pyarrow") else real(name, *a, **k))
        return
    for name in list(sys.modules):
        if name.split(".")[0] in (*EXTRAS[extra], "dm_tasks"):
            monkeypatch.delitem(sys.modules, name)
    for module in EXTRAS[extra]:
        monkeypatch.setitem(sys.modules, module, None)


@pytest.mark.parametrize("extra", sorted(EXTRAS))
def test_require_extra_names_the_extra_in_one_line(monkeypatch, extra):
    hide(monkeypatch, extra)
    with pytest.raises(MissingExtraError) as err:
        require_extra(extra, "the feature")
    msg = str(err.value)
    assert "\n" not in msg and f"'gmpc[{extra}]'" in msg and msg.startswith("the feature: ")
    assert err.value.extra == extra and err.value.module == EXTRAS[extra][0]
    # the CLI prints ValidationErrors in one line; importorskip skips on ModuleNotFoundError
    assert isinstance(err.value, ValidationError) and isinstance(err.value, ModuleNotFoundError)


def test_require_extra_rejects_an_unknown_extra():
    with pytest.raises(UnknownNameError, match="Did you mean 'parquet'"):
        require_extra("parket", "x")


def test_pyproject_declares_every_extra_and_all_of_them():
    import tomllib
    from pathlib import Path

    meta = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]
    extras = meta["optional-dependencies"]
    assert set(EXTRAS) <= set(extras)
    assert extras["all"] == [f"gmpc[{','.join(sorted(EXTRAS, key=list(extras).index))}]"]
    core = " ".join(meta["dependencies"])
    for banned in ("dm-control", "mujoco", "dask", "pyarrow"):
        assert banned not in core


def test_dm_tasks_and_the_mujoco_plant_need_the_mujoco_extra(monkeypatch):
    hide(monkeypatch, "mujoco")
    with pytest.raises(MissingExtraError, match=r"'mujoco' extra .*gmpc\[mujoco\]"):
        import dm_tasks  # noqa: F401
    with pytest.raises(MissingExtraError, match="'mujoco' extra"):
        importlib.import_module("dm_tasks.plant")  # the MuJoCo plant lives in dm_tasks


def test_cli_mujoco_plant_without_the_extra_is_one_line_and_status_2(monkeypatch, capsys,
                                                                     tmp_path):
    hide(monkeypatch, "mujoco")
    code = gmpc_main(["run", "--formulation", "gmpc", "--plant", "mujoco", "--steps", "20",
                      "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "gmpc[mujoco]" in err


def test_mujoco_experiment_fails_before_any_run(monkeypatch, tmp_path):
    hide(monkeypatch, "mujoco")
    with pytest.raises(MissingExtraError, match="plant 'mujoco'"):
        run_experiment(Experiment.from_dict(TINY), tmp_path / "out", plant="mujoco",
                       progress=False, figures=False)
    assert not (tmp_path / "out").exists()


def test_dask_executor_needs_the_dask_extra(monkeypatch):
    hide(monkeypatch, "dask")
    with pytest.raises(MissingExtraError, match=r"executor 'dask'.*gmpc\[dask\]"):
        make_executor("dask", 2)
    assert make_executor("process", 2).describe().startswith("process")  # others still work


def test_tables_fall_back_to_exact_csv_without_pyarrow(monkeypatch, tmp_path, caplog):
    hide(monkeypatch, "parquet")
    monkeypatch.setattr(tables, "_warned_csv", False)
    assert tables.table_format() == "csv"
    (tmp_path / "runs.parquet").write_text("stale")
    df = pd.DataFrame({"run_id": ["a", "b"], "e_p_rmse": [0.1, 1 / 3],
                       "t": [np.pi, np.nextafter(1.0, 2.0)]})
    with caplog.at_level(logging.WARNING, logger="analysis.tables"):
        path = tables.write_table(df, tmp_path / "runs")
        tables.write_table(df, tmp_path / "again")
    assert path == tmp_path / "runs.csv" and not (tmp_path / "runs.parquet").exists()
    assert [r.getMessage() for r in caplog.records].count(
        "pyarrow is not installed: tables are written as CSV "
        "(pip install 'gmpc[parquet]' for Parquet)") == 1
    back = tables.read_table(tmp_path / "runs")
    assert list(back["run_id"]) == ["a", "b"]
    np.testing.assert_array_equal(back["t"], df["t"])  # bit-identical floats
    with pytest.raises(ValidationError, match="neither"):
        tables.read_table(tmp_path / "nothing")


def test_experiment_without_pyarrow_writes_csv_tables_and_says_so(monkeypatch, tmp_path):
    hide(monkeypatch, "parquet")
    res = run_experiment(Experiment.from_dict(TINY), tmp_path, progress=False, figures=False)
    assert res.failed == 0
    assert (tmp_path / "runs.csv").is_file() and (tmp_path / "steps.csv").is_file()
    assert not (tmp_path / "runs.parquet").exists()
    runs = tables.read_table(tmp_path / "runs")
    np.testing.assert_array_equal(runs["e_p_rmse"], res.runs["e_p_rmse"])
    assert len(tables.read_table(tmp_path / "steps")) == len(res.steps) == 10
    assert "`runs.csv`" in (tmp_path / "report.md").read_text()


def test_cvxpy_fast_path_falls_back_with_one_warning_on_any_error(monkeypatch, caplog):
    import gmpc.backends.cvxpy_backend as cb

    def broken(*args, **kwargs):
        raise KeyError(230)  # what an unexpected CVXPY internal layout raises

    monkeypatch.setattr(cb, "build_fast", broken)
    monkeypatch.setattr(cb, "_warned", set())
    spec = Spec(backend="cvxpy", solver="clarabel")
    with caplog.at_level(logging.WARNING, logger=cb.__name__):
        first, second = compile_problem(spec), compile_problem(spec)
    assert not first.fast and "KeyError: 230" in first.fast_reason
    assert len([r for r in caplog.records if "generic path" in r.getMessage()]) == 1
    generic = compile_problem(Spec(backend="cvxpy", solver="clarabel",
                                   solver_options={"fast": False}))
    form, ref = problems.get("gmpc"), circle(0.15, 0.2, 0.02, 50)
    params = form.reference_params(ref)[:11]
    x0 = form.initial_state(ref.poses[0] @ se2.from_xytheta(np.array([-0.06, -0.06, 0.1])),
                            ref.poses[0])
    a, b = second.solve(x0, params), generic.solve(x0, params)
    assert a.status.ok and b.status.ok
    np.testing.assert_allclose(a.u, b.u, atol=1e-9)
