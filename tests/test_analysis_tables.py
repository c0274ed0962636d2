"""Tables and metrics: documented columns, hand-computed values on a synthetic record."""

import math

import numpy as np
import pandas as pd
import pytest

from analysis import tables
from analysis.tables import RunFailure
from gmpc import metrics
from gmpc.errors import ValidationError
from gmpc.record import RunRecord

DT = 0.5
E_P = np.array([0.3, 0.2, 0.005, 0.002, 0.001])
# heading 3.1 vs reference -3.1 crosses the cut: e_R = 2 pi - 6.2
E_R = np.array([2 * math.pi - 6.2, 0.2, 0.04, 0.01, 0.0])
U = np.array([[0.1, 1.0], [0.2, -1.0], [0.2, 0.5], [0.1, 0.5], [0.1, 0.0]])
SOLVE = np.array([0.001, 0.002, 0.003, 0.004, 0.010])


def synthetic(scale: float = 1.0, label: str = "A", seed: int = 0, run_id: str | None = None,
              **meta) -> RunRecord:
    """e_p = scale * E_P along x, e_R = E_R (first step across the +-pi cut)."""
    T = len(E_P)
    pose_ref = np.zeros((T, 3))
    pose_ref[0, 2] = -3.1
    pose = np.zeros((T, 3))
    pose[:, 0] = scale * E_P
    pose[0, 2] = 3.1
    pose[1:, 2] = -E_R[1:]
    return RunRecord(
        t=np.arange(T) * DT, pose=pose, pose_ref=pose_ref, u=U.copy(), u_cmd=U * 1.5,
        u_ref=np.tile([0.15, 0.2], (T, 1)), status=np.array(["optimal"] * T),
        fallback=np.array(["", "shifted", "", "", ""]),
        saturated=np.array([True, False, False, False, False]), controller_time_s=SOLVE.copy(),
        solver_time_s=SOLVE / 2, iterations=np.array([3, 4, 2, 2, 1]),
        meta={"controller": "gmpc/improved", "dt": DT, "robot": "turtlebot3",
              "plant": "KinematicPlant", "reference": "circle", "build_time_s": 0.25,
              "spec": {"formulation": "gmpc", "scheme": "improved", "integrator": "euler",
                       "horizon": 10, "dt": DT, "backend": "casadi", "solver": "daqp"},
              "backend": "casadi", "solver": "daqp", "label": label, "seed": seed,
              "run_id": run_id or f"{label.lower()}__s{seed:03d}", **meta})


def test_new_metrics_hand_computed():
    e = np.array([[0.3, 0.2, 0.005, 0.002, 0.001], [0.001, 0.001, 0.001, 0.001, 0.001],
                  [0.0, 0.0, 0.0, 0.0, 0.5]])
    np.testing.assert_allclose(metrics.time_to_converge(e, DT, 0.01), [1.0, 0.0, np.nan])
    assert metrics.time_to_converge([0.02, 0.01, 0.0], 0.1, 0.01) == pytest.approx(0.2)
    np.testing.assert_allclose(metrics.control_effort(U, DT, axis=0), [0.055, 1.25])
    np.testing.assert_allclose(metrics.total_variation(U, axis=0), [0.2, 4.0])
    assert metrics.total_variation([1.0]) == 0.0
    with pytest.raises(ValidationError, match="threshold"):
        metrics.time_to_converge(e, DT, 0.0)


def test_run_metrics_hand_computed():
    row = tables.run_table([synthetic()], ss_last=1.0, converge_e_p=0.01,
                           converge_e_R=0.03).iloc[0]
    assert row["steps"] == 5 and row["duration_s"] == pytest.approx(2.5)
    assert row["e_p_rmse"] == pytest.approx(np.sqrt(np.mean(E_P**2)), rel=1e-12)
    assert row["e_p_ss"] == pytest.approx(0.0015, rel=1e-12)  # last 1 s = 2 samples
    assert row["e_p_max"] == pytest.approx(0.3)
    assert row["e_R_rmse"] == pytest.approx(np.sqrt(np.mean(E_R**2)), rel=1e-9)
    assert row["e_R_max"] == pytest.approx(0.2)
    assert row["e_R_ss"] == pytest.approx(0.005)
    assert row["t_conv_e_p_s"] == pytest.approx(1.0)  # e_p < 1 cm from sample 2
    assert row["t_conv_e_R_s"] == pytest.approx(1.5)  # e_R < 0.03 rad from sample 3
    assert row["effort_mu"] == pytest.approx(0.055) and row["effort_omega"] == pytest.approx(1.25)
    assert row["tv_mu"] == pytest.approx(0.2) and row["tv_omega"] == pytest.approx(4.0)
    assert row["saturation_fraction"] == pytest.approx(0.2)
    assert row["failures"] == 1
    assert row["controller_time_median_s"] == pytest.approx(0.003)
    assert row["controller_time_p95_s"] == pytest.approx(0.0088)  # linear interpolation
    assert row["controller_time_max_s"] == pytest.approx(0.010)
    assert row["build_time_s"] == pytest.approx(0.25)
    assert (row["status"], row["error"]) == ("ok", "")
    assert (row["formulation"], row["scheme"], row["solver"], row["plant"]) == (
        "gmpc", "improved", "daqp", "kinematic")


def test_tables_have_documented_columns(tmp_path):
    recs = [synthetic(label="A", seed=1), synthetic(2.0, label="B", seed=0)]
    fail = RunFailure({"run_id": "c__s000", "label": "C", "seed": 0, "controller": "fbc",
                       "robot": "turtlebot3"}, "ValueError: boom")
    steps = tables.step_table(recs + [fail])
    assert list(steps.columns) == list(tables.STEP_COLUMNS)
    assert len(steps) == 10 and list(steps["run_id"].unique()) == ["a__s001", "b__s000"]
    np.testing.assert_allclose(steps.loc[steps.run_id == "b__s000", "e_p"], 2 * E_P)
    np.testing.assert_allclose(steps["controller_time_s"][:5], SOLVE)
    runs = tables.run_table(recs + [fail])
    assert list(runs.columns) == list(tables.RUN_COLUMNS)
    assert list(runs["run_id"]) == ["a__s001", "b__s000", "c__s000"]
    assert list(runs["status"]) == ["ok", "ok", "error"]
    assert runs.loc[2, "error"] == "ValueError: boom" and math.isnan(runs.loc[2, "e_p_rmse"])
    assert runs["seed"].tolist() == [1, 0, 0]
    # Saved run folders load back to the same tables.
    for r in recs:
        r.save(tmp_path / "runs" / r.meta["run_id"])
    pd.testing.assert_frame_equal(tables.run_table(tmp_path), tables.run_table(recs))
    pd.testing.assert_frame_equal(tables.step_table(tmp_path / "runs" / "a__s001"),
                                  tables.step_table(recs[:1]))
    with pytest.raises(ValidationError, match="no run folder"):
        tables.load_runs(tmp_path / "runs" / "nothing")


def test_sweep_params_become_columns():
    runs = tables.run_table([synthetic(params={"backend_solver": "casadi/daqp"})])
    assert runs.loc[0, "backend_solver"] == "casadi/daqp"


def test_summary_mean_std_across_seeds_and_markdown():
    recs = [synthetic(1.0, "A", 0), synthetic(3.0, "A", 1), synthetic(2.0, "B", 0)]
    fail = RunFailure({"run_id": "b__s001", "label": "B", "seed": 1}, "RuntimeError: x")
    runs = tables.run_table(recs + [fail])
    s = tables.summarize(runs, by=["label"])
    a, b = s.set_index("label").loc["A"], s.set_index("label").loc["B"]
    r1, r3 = (np.sqrt(np.mean((k * E_P) ** 2)) for k in (1.0, 3.0))
    assert a["e_p_rmse_mean"] == pytest.approx((r1 + r3) / 2, rel=1e-12)
    assert a["e_p_rmse_std"] == pytest.approx(abs(r3 - r1) / np.sqrt(2), rel=1e-12)
    assert a["e_p_max_mean"] == pytest.approx(0.6)
    assert (a["n_runs"], a["n_errors"], b["n_runs"], b["n_errors"]) == (2, 0, 2, 1)
    assert b["e_p_max_mean"] == pytest.approx(0.6) and math.isnan(b["e_p_max_std"])
    assert a["t_conv_e_p_s_n"] == 2  # both settle below 1 cm
    assert list(s["label"]) == ["A", "B"] and s.loc[0, "solver"] == "daqp"
    md = tables.summary_markdown(s, ["e_p_max", "controller_time_median_s"])
    lines = md.strip().splitlines()
    assert lines[0] == ("| label | controller | solver | runs | e_p max [m] | "
                        "ctrl median [ms] |")
    assert lines[2] == "| A | gmpc/improved | daqp | 2 | 0.6 ± 0.42 | 3 ± 0 |"
    assert lines[3] == "| B | gmpc/improved | daqp | 1 (+1 failed) | 0.6 | 3 |"
    with pytest.raises(ValidationError, match="unknown column"):
        tables.summarize(runs, by=["lable"])


def test_deterministic_drops_timing_columns():
    runs = tables.run_table([synthetic()])
    det = tables.deterministic(runs)
    assert not set(tables.TIMING_COLUMNS) & set(det.columns)
    assert "e_p_rmse" in det and len(det.columns) == len(runs.columns) - 4
    s = tables.deterministic(tables.summarize(runs))
    assert not [c for c in s.columns if c.startswith("controller_time")]


def test_means_selects_the_mean_columns_by_label():
    summary = pd.DataFrame({"label": ["a", "b"], "e_p_rmse_mean": [1.0, 2.0],
                            "e_p_rmse_std": [0.1, 0.2], "e_R_rmse_mean": [3.0, 4.0]})
    m = tables.means(summary, ["e_R_rmse", "e_p_rmse"])
    assert list(m.columns) == ["e_R_rmse", "e_p_rmse"] and list(m.index) == ["a", "b"]
    assert m.loc["b", "e_p_rmse"] == 2.0
    with pytest.raises(ValidationError, match="metrics"):
        tables.means(summary, ["tv_omega"])
