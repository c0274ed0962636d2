"""GMPC in closed loop with the MuJoCo robots (issue 4 acceptance)."""

from __future__ import annotations

import numpy as np
import pytest

from dm_tasks.plant import MujocoPlant
from gmpc import MPC, Spec, closed_loop
from gmpc.cli import main
from gmpc.references import butterfly, circle

# without the 'mujoco' extra: skip this module with the message naming it
pytest.importorskip("dm_tasks")


def test_gmpc_tracks_the_circle_on_mujoco_turtlebot():
    ref = circle(0.15, 0.2, 0.02, 1000)  # 20 s
    plant = MujocoPlant("turtlebot3", ref)
    rec = closed_loop(MPC(Spec(), ref), plant, ref, start=(-0.06, -0.06, 0.0))
    last5 = rec.e_p[-250:]
    assert last5.max() < 0.02
    assert rec.summary()["failures"] == 0
    assert rec.meta["plant"] == "MujocoPlant"


def test_gmpc_tracks_the_butterfly_on_mujoco_scout():
    ref = butterfly(1.8, 0.02, 2500)
    plant = MujocoPlant("scout_mini", ref)
    rec = closed_loop(MPC(Spec(robot="scout_mini"), ref), plant, ref, start=ref.poses[0])
    assert rec.summary()["e_p_rmse"] < 0.10
    assert np.all(np.isfinite(rec.pose))


def test_cli_run_on_mujoco(tmp_path, capsys):
    code = main(["run", "--formulation", "gmpc", "--plant", "mujoco", "--steps", "100",
                 "--x0", "-0.06,-0.06,0", "--out", str(tmp_path / "m")])
    assert code == 0
    assert "gmpc/improved" in capsys.readouterr().out
    assert (tmp_path / "m" / "steps.csv").exists()


def test_identified_servo_lag_is_the_step_responses_mean_delay():
    from dm_tasks import identify

    tau = identify.input_lag("turtlebot3")
    assert 0.04 < tau < 0.08
    # the lag model with this tau has the measured mean delay, dt / (1 - a)
    resp = identify.step_response("turtlebot3", (0.11, 0.0))[:, 0]
    a = np.exp(-0.02 / tau)
    assert 0.02 / (1 - a) == pytest.approx(identify.mean_delay(resp, 0.02), rel=0.05)


def test_the_servo_lag_in_the_model_removes_the_chatter_with_the_official_weights():
    from dm_tasks.identify import input_lag

    ref = butterfly(0.2, 0.02, 1500)  # 30 s of the Fig. 7 figure-eight
    summary = {}
    for lag in (0.0, input_lag("turtlebot3")):
        spec = Spec.preset("official", solver="daqp", input_lag=lag)
        rec = closed_loop(MPC(spec, ref), MujocoPlant("turtlebot3", ref), ref)
        summary[lag] = dict(rec.summary(),
                            tv_omega=float(np.abs(np.diff(rec.u_cmd[:, 1])).sum()))
    plain, lagged = summary.values()
    assert plain["saturation_fraction"] > 0.5  # omega swings between its limits
    assert lagged["saturation_fraction"] < 0.01
    assert lagged["tv_omega"] < 0.05 * plain["tv_omega"]
    assert lagged["e_R_rmse"] < 0.002 < 0.02 < plain["e_R_rmse"]
    assert lagged["e_p_rmse"] < 0.1 * plain["e_p_rmse"]
    assert lagged["failures"] == 0
