from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from gmpc.cli import main

REQUIRED = ["t", "x", "y", "theta", "x_ref", "y_ref", "theta_ref", "mu", "omega", "mu_ref",
            "omega_ref", "e_p", "e_R", "status", "controller_time_s"]
SUMMARY = ["e_p_rmse", "e_p_ss", "e_p_max", "e_R_rmse", "e_R_ss", "e_R_max",
           "controller_time_median_s", "controller_time_p95_s", "controller_time_max_s", "failures",
           "build_time_s", "spec"]


def test_run_writes_steps_and_summary(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["run", "--formulation", "gmpc", "--scheme", "naive", "--robot", "turtlebot3",
                 "--reference", "circle", "--mu", "0.15", "--omega", "0.2",
                 "--x0", "-0.06,-0.06,0", "--steps", "200", "--out", str(out)])
    assert code == 0
    line = capsys.readouterr().out.strip().splitlines()
    assert len(line) == 1 and "gmpc/naive" in line[0]
    df = pd.read_csv(out / "steps.csv")
    assert set(REQUIRED) <= set(df.columns) and len(df) == 200
    assert np.all(np.abs(df["mu"]) <= 0.22 + 1e-12)
    s = json.loads((out / "summary.json").read_text())
    assert set(SUMMARY) <= set(s)
    assert s["spec"]["scheme"] == "naive" and s["failures"] == 0
    assert s["e_p_max"] == pytest.approx(df["e_p"].max())


@pytest.mark.parametrize("argv", [
    ["run", "--formulation", "fbc", "--reference", "butterfly", "--steps", "100"],
    ["run", "--formulation", "gmpc", "--preset", "official", "--backend", "cvxpy",
     "--solver", "osqp", "--steps", "20"],
    ["run", "--formulation", "nmpc_euler", "--robot", "scout_mini", "--reference", "butterfly",
     "--steps", "20"],
])
def test_run_variants(tmp_path, argv):
    assert main(argv + ["--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "steps.csv").exists()


def test_list(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    for word in ("gmpc", "nmpc_lie", "naive-code", "daqp", "ipopt", "clarabel", "scout_mini",
                 "butterfly"):
        assert word in out


@pytest.mark.parametrize("args, text", [
    (["--formulation", "gmcp"], "invalid choice"),
    (["--formulation", "gmpc", "--solver", "qpoasis"], "qpoases"),
    (["--formulation", "gmpc", "--horizon", "0"], "horizon"),
    (["--formulation", "gmpc", "--dt", "0"], "dt"),
    (["--formulation", "gmpc", "--x0", "nan,0,0"], "--x0: contains NaN"),
    (["--formulation", "gmpc", "--x0", "1,2"], "--x0"),
    (["--formulation", "nmpc_lie", "--backend", "cvxpy"], "convex"),
    (["--Q", "1,x,1"], "--Q: expected a number or comma-separated diagonal entries"),
    (["--R", "1,2,3"], "R: expected a scalar (a multiple of I), 2 diagonal entries"),
    (["--Qf", "-1"], "Qf: must be positive semidefinite"),
    (["--formulation", "fbc", "--R", "1"], "--R"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, args, text):
    # in process (the real process's one line and exit status: tests/test_reliability.py)
    code, err = _main_status(["run", *args, "--steps", "5", "--out", str(tmp_path / "x")],
                             capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and text in lines[0] and "Traceback" not in err
    assert not (tmp_path / "x").exists()  # refused before any work


def _main_status(argv, capsys):
    """``gmpc.cli.main(argv)``'s exit status (argparse's own errors exit) and its stderr."""
    capsys.readouterr()
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err


def test_cli_run_with_an_input_lag_model(tmp_path, capsys):
    code = main(["run", "--formulation", "gmpc", "--input-lag", "0.1", "--steps", "50",
                 "--out", str(tmp_path / "lag")])
    assert code == 0
    meta = (tmp_path / "lag" / "meta.json").read_text()
    assert '"input_lag": 0.1' in meta


def test_run_weights_scalar_or_diagonal_and_gmpc_by_default(tmp_path, capsys):
    """``--R 0.3`` is ``0.3 I``: the same closed loop as ``--R 0.3,0.3``; no --formulation is
    GMPC; the weights land in the recorded spec."""
    base = ["run", "--steps", "60", "--x0", "-0.06,-0.06,0"]
    assert main([*base, "--R", "0.3", "--Q", "2000", "--out", str(tmp_path / "s")]) == 0
    assert main([*base, "--formulation", "gmpc", "--R", "0.3,0.3", "--Q", "2000,2000,2000",
                 "--out", str(tmp_path / "d")]) == 0
    assert main([*base, "--R", "3", "--Q", "2000", "--out", str(tmp_path / "r3")]) == 0
    capsys.readouterr()
    s, d, r3 = (json.loads((tmp_path / n / "summary.json").read_text()) for n in ("s", "d", "r3"))
    assert s["spec"]["formulation"] == "gmpc"
    assert s["spec"]["R"] == [0.3, 0.3] and s["spec"]["Q"] == [2000.0] * 3
    np.testing.assert_array_equal(s["spec"]["Qf"], 2e5 * np.eye(3))  # default 100 Q
    cols = ["x", "y", "theta", "mu", "omega"]
    steps = {n: pd.read_csv(tmp_path / n / "steps.csv")[cols] for n in ("s", "d", "r3")}
    pd.testing.assert_frame_equal(steps["s"], steps["d"])
    assert s["e_p_rmse"] == d["e_p_rmse"] != r3["e_p_rmse"]
    help_text = subprocess.run([sys.executable, "-m", "gmpc.cli", "run", "--help"],
                               capture_output=True, text=True).stdout
    assert "default: gmpc" in help_text and "gmpc: 0.3,0.3" in help_text


