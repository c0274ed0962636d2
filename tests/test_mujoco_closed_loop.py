"""GMPC in closed loop with the MuJoCo robots (issue 4 acceptance)."""

from __future__ import annotations

import numpy as np

from gmpc import MPC, Spec, closed_loop
from gmpc.cli import main
from gmpc.plants import MujocoPlant
from gmpc.references import butterfly, circle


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
