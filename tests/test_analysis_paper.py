"""CI-sized runs of the paper's experiments assert its qualitative claims."""

import pytest

from analysis.experiment import run_experiment


def test_fig5_improved_linearization_converges_within_the_papers_window(tmp_path):
    res = run_experiment("fig5", tmp_path, progress=False, figures=False)
    s = res.summary.set_index("label")["e_p_ss_mean"]
    assert res.failed == 0 and res.runs["failures"].sum() == 0
    assert s["GMPC improved"] < 1e-6  # converges onto the circle
    assert s["GMPC naive"] > 5e-3 and s["GMPC naive-code"] > 5e-3  # slow: tau ~ 21 s
    assert s["GMPC improved"] < s["GMPC naive"] and s["GMPC improved"] < s["GMPC naive-code"]
    assert [c["holds"] for c in res.claims] == [True] * 5
    assert res.runs["steps"].tolist() == [1650] * 3


def test_fig6_reduced_gmpc_heading_beats_euler_nmpc(tmp_path):
    res = run_experiment("fig6", tmp_path, progress=False, figures=False,
                         overrides={"seeds": 4, "reference": {"duration": 10.0}})
    runs = res.runs
    assert len(runs) == 12 and res.failed == 0 and runs["failures"].sum() == 0
    s = res.summary.set_index("label")
    assert s.loc["GMPC", "e_R_rmse_mean"] < s.loc["NMPC", "e_R_rmse_mean"]
    # Paired per start: GMPC's heading RMSE is below the NMPC's from every start.
    pivot = runs.pivot(index="seed", columns="label", values="e_R_rmse")
    assert (pivot["GMPC"] < pivot["NMPC"]).all()
    assert s.loc["GMPC", "e_p_rmse_mean"] < s.loc["FBC", "e_p_rmse_mean"]
    assert s.loc["GMPC", "n_runs"] == 4 and s.loc["GMPC", "e_R_rmse_std"] > 0


@pytest.mark.slow
def test_fig6_full_monte_carlo(tmp_path):
    res = run_experiment("fig6", tmp_path, progress=False, executor="process")
    s = res.summary.set_index("label")
    assert len(res.runs) == 150 and res.failed == 0
    assert s.loc["GMPC", "e_R_rmse_mean"] < s.loc["NMPC", "e_R_rmse_mean"]
    assert s.loc["GMPC", "e_p_rmse_mean"] < s.loc["FBC", "e_p_rmse_mean"]
    assert all(c["holds"] for c in res.claims)


@pytest.mark.slow
def test_fig9_gmpc_is_faster_than_nmpc_at_both_rates(tmp_path):
    res = run_experiment("fig9", tmp_path, progress=False, figures=False, quick=True)
    t = res.summary.set_index("label")["controller_time_median_s_mean"]
    assert t["GMPC 50 Hz"] < t["NMPC 50 Hz"] and t["GMPC 5 Hz"] < t["NMPC 5 Hz"]


@pytest.mark.slow
def test_fig8_quick_on_mujoco(tmp_path):
    res = run_experiment("fig8", tmp_path, plant="mujoco", quick=True, progress=False,
                         figures=False)
    assert res.failed == 0 and set(res.runs["plant"]) == {"mujoco"}
    # Wheel dynamics and slip: no controller tracks exactly, every one stays within 5 cm.
    assert (res.runs["e_p_max"] > 1e-4).all() and (res.runs["e_p_max"] < 0.05).all()
