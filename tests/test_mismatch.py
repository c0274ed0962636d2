"""Model mismatch: the plants' actuator gains and lags, and the studies' quick forms."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from analysis import mismatch
from analysis.mismatch import grid, heatmap, load_config, run_mismatch
from analysis.schema import EXPERIMENTS_DIR
from dm_tasks.official import OFFICIAL_PARAMS, official_command, official_model_xml
from dm_tasks.physics import Physics
from gmpc.cli import main as gmpc_main
from gmpc.errors import UnknownNameError, ValidationError
from gmpc.lie import se2
from gmpc.plants import KinematicPlant
from gmpc.robots import get_robot


def test_plant_gain_scales_the_applied_twist() -> None:
    plant = KinematicPlant("official_scout_mini", start=(0, 0, 0), gain=(0.46, 0.1))
    X = plant.step(np.array([1.0, 2.0]))
    np.testing.assert_allclose(se2.log(X) / 0.02, [0.46, 0.0, 0.2], atol=1e-12)
    np.testing.assert_array_equal(plant.applied, [1.0, 2.0])  # what the command became
    lagged = KinematicPlant("turtlebot3", gain=0.5, input_lag=0.1)
    lagged.step(np.array([0.2, 0.0]))
    X = lagged.step(np.array([0.2, 0.0]))  # the lag's first output, then scaled by 0.5
    a = np.exp(-0.02 / 0.1)
    assert se2.to_xytheta(X)[0] == pytest.approx(0.5 * (1 - a) * 0.2 * 0.02, rel=1e-12)
    with pytest.raises(ValidationError, match="gain"):
        KinematicPlant("turtlebot3", gain=(0.0, 1.0))


def test_grid_and_config_errors(tmp_path) -> None:
    cfg = load_config()
    pts = grid(cfg)
    assert len(pts) == 25 + 2 * 2  # 5x5 gains at lag 0, two lags at (1, 1) and (0.46, 0.1)
    assert (0.46, 0.1, 0.1) in pts and (1.0, 1.0, 0.05) in pts
    bad = tmp_path / "bad.toml"
    bad.write_text('controllers = ["MPC"]\n')
    with pytest.raises(UnknownNameError, match="controllers"):
        load_config(bad)


def test_quick_mismatch_fbc_fails_on_a_weak_yaw_gain_the_mpcs_do_not(tmp_path) -> None:
    runs = run_mismatch(load_config(quick=True))
    r = runs.set_index(["controller", "gain_mu", "gain_omega", "lag"])
    official = (0.46, 0.1, 0.0)  # the paper's simulated Scout mini
    assert r.loc[("FBC", *official), "failed"]
    for c in ("GMPC", "NMPC (Euler)", "NMPC (Lie)", "GMPC + lag model"):
        assert not r.loc[(c, *official), "failed"], c
    assert r.loc[("GMPC", *official), "e_p_rmse"] < r.loc[("FBC", *official), "e_p_rmse"] / 5
    # matched plant: every controller tracks (to rounding for the exact-model ones), but
    # the lag model, wrong on a plant without lag, costs GMPC centimetres
    matched = r.xs((1.0, 1.0, 0.0), level=[1, 2, 3])["e_p_rmse"]
    assert (matched.drop("GMPC + lag model") < 1e-3).all()
    assert matched["GMPC + lag model"] > 0.01
    # a 0.1 s lag that the model knows is tracked better than the one it does not
    lag = (1.0, 1.0, 0.1)
    assert r.loc[("GMPC + lag model", *lag), "e_p_rmse"] < r.loc[("GMPC", *lag), "e_p_rmse"]
    assert heatmap(runs, tmp_path).stat().st_size > 1000


MUJOCO_STUDY = EXPERIMENTS_DIR / "mismatch_mujoco.toml"


def test_mujoco_study_config_and_command_stage() -> None:
    cfg = load_config(MUJOCO_STUDY)
    assert cfg["plant"] == "mujoco" and cfg["native_gain"] == [0.463, 0.112]
    pts = grid(cfg)
    assert len(pts) == 3 * 4 + 2 * 2 and (0.463, 0.112, 0.1) in pts and (1.0, 1.0, 0.05) in pts
    # the command stage: a gain (1, 2) doubles the yaw command before the fade and the mixing
    p = dataclasses.replace(OFFICIAL_PARAMS["official_scout_mini"], command_gain=(1.0, 2.0))
    np.testing.assert_allclose(official_command(p, [0.0, 0.5]), [0.0, 1.0])
    lagged = dataclasses.replace(p, command_gain=(1.0, 1.0), command_lag=0.1)
    phys = Physics.from_robot(get_robot("official_scout_mini"), lagged)
    phys.set_planar_pose((0.0, 0.0, 0.0))
    np.testing.assert_array_equal(phys.wheel_command([1.0, 0.0], 0.02), 0.0)  # at rest first
    a = np.exp(-0.02 / 0.1)
    np.testing.assert_allclose(phys.wheel_command([1.0, 0.0], 0.02), (1 - a) / 0.175)
    twin = phys.copy()  # the lag state is copied with the physics
    np.testing.assert_array_equal(twin.wheel_command([1.0, 0.0], 0.02),
                                  phys.wheel_command([1.0, 0.0], 0.02))
    phys.set_planar_pose((0.0, 0.0, 0.0))  # the lag restarts at rest with the episode
    np.testing.assert_array_equal(phys.wheel_command([1.0, 0.0], 0.02), 0.0)
    with pytest.raises(ValidationError, match="command_gain"):
        official_model_xml(get_robot("official_scout_mini"),
                           dataclasses.replace(p, command_gain=(0.0, 1.0)))
    with pytest.raises(ValidationError, match="command_lag"):
        official_model_xml(get_robot("official_scout_mini"),
                           dataclasses.replace(p, command_lag=-0.1))


def test_mujoco_study_refuses_a_faithful_robot_or_no_native_gain(tmp_path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('robot = "scout_mini"\nplant = "mujoco"\nnative_gain = [1.0, 1.0]\n'
                   'controllers = ["FBC"]\n')
    with pytest.raises(ValidationError, match="robot"):
        load_config(bad)
    bad.write_text('robot = "official_scout_mini"\nplant = "mujoco"\ncontrollers = ["FBC"]\n')
    with pytest.raises(ValidationError, match="native_gain"):
        load_config(bad)
    bad.write_text('robot = "official_scout_mini"\nplant = "gazebo"\ncontrollers = ["FBC"]\n')
    with pytest.raises(UnknownNameError, match="plant"):
        load_config(bad)


def test_quick_mujoco_mismatch_fbc_fails_on_the_official_yaw_gain_only(tmp_path) -> None:
    # the paper's simulated Scout mini in MuJoCo, forward gain restored to 1: FBC fails at
    # its own yaw gain (0.112) and tracks once the command stage restores it to 1
    runs = run_mismatch(load_config(MUJOCO_STUDY, quick=True))
    assert set(runs["plant"]) == {"mujoco"}
    r = runs.set_index(["controller", "gain_mu", "gain_omega", "lag"])
    weak, restored = (1.0, 0.112, 0.0), (1.0, 1.0, 0.0)
    assert r.loc[("FBC", *weak), "failed"] and not r.loc[("FBC", *restored), "failed"]
    assert r.loc[("FBC", *restored), "e_p_rmse"] < r.loc[("FBC", *weak), "e_p_rmse"] / 5
    assert not r.loc[("GMPC", *weak), "failed"]
    assert r.loc[("GMPC", *weak), "e_p_rmse"] < r.loc[("FBC", *weak), "e_p_rmse"] / 3
    assert heatmap(runs, tmp_path).stat().st_size > 1000


def test_cli_runs_each_study_with_its_own_file(tmp_path, monkeypatch) -> None:
    seen = []

    def fake_run(cfg):  # the study's runs, replaced: only which file was read matters here
        seen.append(cfg)
        return pd.DataFrame([{"plant": cfg["plant"], "controller": "FBC", "gain_mu": 1.0,
                              "gain_omega": 1.0, "lag": 0.0, "e_p_rmse": 0.01,
                              "e_R_rmse": 0.01, "e_p_max": 0.02, "saturation_fraction": 0.0,
                              "failed": False}])

    monkeypatch.setattr(mismatch, "run_mismatch", fake_run)
    for name in ("mismatch", "mismatch_mujoco"):
        assert gmpc_main(["experiment", name, "--quick", "--out", str(tmp_path / name)]) == 0
        assert (tmp_path / name / "mismatch.csv").is_file()
    assert [c["plant"] for c in seen] == ["kinematic", "mujoco"]
    assert seen[1]["duration"] == 10.0  # the [quick] table of mismatch_mujoco.toml
