"""One column schema across steps.csv, to_frame(), summary.json and the experiment tables."""

import json

import numpy as np
import pandas as pd
import pytest

from analysis import experiment as ex
from analysis.tables import METRIC_COLUMNS, RUN_COLUMNS, read_table, table_format
from gmpc import columns
from gmpc.cli import main as gmpc_main
from gmpc.fsio import write_folder
from gmpc.record import RunRecord

OBSTACLE_RUN = """
[reference]
kind = "circle"
duration = 0.4
[[controllers]]
label = "GMPC"
controller = "gmpc"
solver = "daqp"
constraints = [{ kind = "obstacle", centre = [0.3, 0.3], radius = 0.05 }]
[[controllers]]
label = "FBC"
controller = "fbc"
"""


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    """A ``gmpc run`` folder and a tiny experiment (one constrained MPC, one feedback law)."""
    tmp = tmp_path_factory.mktemp("schema")
    assert gmpc_main(["run", "--steps", "20", "--solver", "daqp", "--out",
                      str(tmp / "run")]) == 0
    toml = tmp / "tiny.toml"
    toml.write_text(OBSTACLE_RUN)
    res = ex.run_experiment(ex.Experiment.from_toml(toml), tmp / "exp", progress=False,
                            figures=False)
    return tmp / "run", tmp / "exp", res


def test_every_output_lists_the_schema_columns(outputs):
    run_dir, exp_dir, _ = outputs
    step = list(columns.STEP)
    csv = pd.read_csv(run_dir / "steps.csv")
    assert list(csv.columns) == step
    rec = RunRecord.load(run_dir)
    assert list(rec.to_frame().columns) == step
    summary = json.loads((run_dir / "summary.json").read_text())
    assert set(summary) == set(columns.SUMMARY) | {"spec", "controller", "schema_version"}
    assert summary["schema_version"] == columns.SCHEMA_VERSION == 2

    steps = read_table(exp_dir / "steps")
    constrained = list(columns.STEP_CONSTRAINT)
    per_obstacle = ["clearance_0"] + [c for c in constrained if c not in ("clearance_j",
                                                                          "slack")]
    assert list(steps.columns) == (list(columns.DESCRIPTORS) + per_obstacle + step)
    runs = read_table(exp_dir / "runs")
    assert list(runs.columns) == list(RUN_COLUMNS)
    # every name is in the schema, and the run-table metrics shared with summary.json
    # carry the same names there
    known = columns.units()
    assert all(c in known for c in runs.columns)
    assert all(c in known or c == "clearance_0" for c in steps.columns)
    shared = [c for c in METRIC_COLUMNS if c in columns.SUMMARY]
    assert "controller_time_median_s" in shared and "e_p_rmse" in shared
    # the same quantity has the same value under the same name in both places
    gm = runs[runs["label"] == "GMPC"].iloc[0]
    run_folder = next((exp_dir / "runs").glob("gmpc__*"))
    s = json.loads((run_folder / "summary.json").read_text())
    for key in ("e_p_rmse", "controller_time_median_s", "clearance_min"):
        assert gm[key] == pytest.approx(s[key], rel=1e-12)
    # a gmpc run CSV and an experiment's step table join on the shared columns
    joined = pd.concat([csv.assign(label="cli"), steps[step + ["label"]]])
    assert joined["controller_time_s"].notna().all()


@pytest.mark.skipif(table_format() != "parquet", reason="needs the parquet extra (pyarrow)")
def test_parquet_files_carry_schema_version_units_and_versions(outputs):
    import pyarrow.parquet as pq

    _, exp_dir, _ = outputs
    for name in ("steps", "runs"):
        meta = json.loads(pq.read_schema(exp_dir / f"{name}.parquet").metadata[b"gmpc"])
        assert meta["schema_version"] == columns.SCHEMA_VERSION
        assert meta["units"]["controller_time_median_s" if name == "runs" else
                             "controller_time_s"] == "s"
        assert meta["units"]["e_p_rmse" if name == "runs" else "e_p"] == "m"
        assert set(meta["versions"]) >= {"python", "numpy", "pandas", "casadi"}


def test_old_steps_csv_reads_back_under_the_current_names(outputs, tmp_path):
    run_dir, _, _ = outputs
    rec = RunRecord.load(run_dir)
    old = {name: (run_dir / name).read_text() for name in ("steps.csv", "meta.json")}
    old["steps.csv"] = old["steps.csv"].replace("controller_time_s", "solve_time_s", 1)
    assert "solve_time_s" in old["steps.csv"].splitlines()[0]
    write_folder(tmp_path / "old", old)  # a schema-1 folder with its own manifest
    rec2 = RunRecord.load(tmp_path / "old")
    assert np.array_equal(rec2.controller_time_s, rec.controller_time_s)
    assert list(rec2.to_frame().columns) == list(columns.STEP)
