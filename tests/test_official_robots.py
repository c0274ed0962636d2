"""The paper's simulated robots (dm_tasks.official) against the figures measured on its simulator.

Targets (the paper's PyBullet environments, run headless; see docs "Reproducing the
paper"): step gains within 5 %, the response shapes, and the Fig. 6 calibration circle
within 1.5x on e_p RMSE per controller.
"""

from __future__ import annotations

import numpy as np
import pytest

import dm_tasks
from analysis.experiment import run_experiment
from dm_tasks.identify import mean_delay, step_gain, step_response
from dm_tasks.official import OFFICIAL_PARAMS, official_model_xml
from gmpc.errors import ValidationError
from gmpc.robots import OFFICIAL_SCOUT_MINI, OFFICIAL_TURTLEBOT, SCOUT_MINI, TURTLEBOT3, get_robot

SETTLE = 50  # 1 s at zero command before the step, as in the measurement protocol


def response(robot: str, command: tuple[float, float], **kw) -> np.ndarray:
    return step_response(robot, command, 100, lead_steps=SETTLE, **kw)


def test_registry_limits_and_command_mapping() -> None:
    tb, sc = get_robot("official_turtlebot"), get_robot("official_scout_mini")
    assert tb is OFFICIAL_TURTLEBOT and sc is OFFICIAL_SCOUT_MINI
    np.testing.assert_array_equal(tb.u_min, [0.0, -2.86])  # no reversing
    np.testing.assert_array_equal(tb.u_max, [0.22, 2.86])
    np.testing.assert_array_equal(sc.u_min, [-3.0, -5.0])
    np.testing.assert_array_equal(sc.u_max, [3.0, 5.0])
    # The Scout env mixes with r = 0.175 m and b = 0.55 m, ideal skid steer.
    np.testing.assert_allclose(sc.wheel_speeds([1.0, 2.0]),
                               [(1 - 0.55) / 0.175, (1 + 0.55) / 0.175] * 2)
    assert OFFICIAL_PARAMS["official_scout_mini"].wheel_radius == 0.082
    # the faithful robots are unchanged
    assert (TURTLEBOT3.mu_min, TURTLEBOT3.track, SCOUT_MINI.omega_max) == (-0.22, 0.16, 2.523)


def test_turtlebot_follows_within_one_step() -> None:
    v = response("official_turtlebot", (0.11, 0.0))[:, 0]
    w = response("official_turtlebot", (0.0, 0.947))[:, 1]
    assert step_gain(v, 0.11) == pytest.approx(1.002, rel=0.05)
    assert step_gain(w, 0.947) == pytest.approx(0.993, rel=0.05)
    # no measurable lag: most of the step in the first 20 ms sample, mean delay < 10 ms
    assert v[0] / np.mean(v[-20:]) > 0.8 and w[0] / np.mean(w[-20:]) > 0.75
    assert abs(mean_delay(v, 0.02)) < 0.01 and abs(mean_delay(w, 0.02)) < 0.01
    small = response("official_turtlebot", (0.05, 0.0))[:, 0]
    assert step_gain(small, 0.05) == pytest.approx(0.990, rel=0.05)
    turn = response("official_turtlebot", (0.11, 0.947), before=(0.11, 0.0))[:, 1]
    assert step_gain(turn, 0.947) == pytest.approx(0.961, rel=0.05)


def test_scout_mini_forward_gain_and_friction_limited_rise() -> None:
    v = response("official_scout_mini", (1.5, 0.0))[:, 0]
    g = step_gain(v, 1.5)
    assert g == pytest.approx(0.463, rel=0.05)
    assert g == pytest.approx(0.082 / 0.175, rel=0.02)  # the radius ratio
    y = v / np.mean(v[-20:])
    t90 = 0.02 * int(np.argmax(y > 0.9))
    assert 0.08 <= t90 <= 0.2  # measured 0.14 s: friction-limited, about 5 m/s²
    accel = 0.9 * np.mean(v[-20:]) / t90  # mean acceleration to 90 %
    assert 3.0 < accel < 1.3 * 0.5 * 9.81  # about the friction limit 0.5 g


def test_scout_mini_yaw_gain_fast_part_and_creep() -> None:
    w = response("official_scout_mini", (0.0, 0.841))[:, 1]
    g = step_gain(w, 0.841)
    assert g == pytest.approx(0.112, rel=0.05)
    y = w / np.mean(w[-20:])
    assert 0.6 <= y[0] <= 0.85  # measured 72 % in the first step
    t90 = 0.02 * int(np.argmax(y > 0.9))
    assert 0.7 <= t90 <= 1.6  # measured 1.2 s: a slow creep after the fast part
    assert np.mean(y[5:15]) < 0.85  # still creeping 0.1-0.3 s after the step
    w7 = response("official_scout_mini", (0.0, 0.7))[:, 1]
    assert step_gain(w7, 0.7) == pytest.approx(0.104, rel=0.08)


def test_calibration_circle_within_one_and_a_half_times(tmp_path) -> None:
    res = run_experiment("official_calibration", tmp_path, progress=False, figures=False)
    rmse = res.summary.set_index("label")["e_p_rmse_mean"]
    target = {"GMPC": 0.01475, "NMPC": 0.01481, "FBC": 0.0237}
    for label, ref in target.items():
        assert ref / 1.5 < rmse[label] < 1.5 * ref, (label, rmse[label])
    assert res.runs["steps"].tolist() == [999] * 3 and all(c["holds"] for c in res.claims)


def test_official_models_load_and_reject_wrong_params() -> None:
    env = dm_tasks.load("official_scout_mini", "butterfly", reference_kwargs={"steps": 5})
    assert env.task.reference.params["scale"] == 1.8
    assert env.physics.model.nu == 8 and len(env.physics.wheel_speeds()) == 4  # PI loops
    assert env.control_timestep() / env.physics.timestep() == pytest.approx(40)
    with pytest.raises(ValidationError, match="model_params"):
        dm_tasks.load("official_turtlebot", "circle", model_params=dm_tasks.models.PARAMS[
            "turtlebot3"])
    with pytest.raises(ValidationError, match="drive"):
        official_model_xml(get_robot("turtlebot3").__class__(name="u", mu_min=-1, mu_max=1,
                                                              omega_min=-1, omega_max=1))


def test_fig7_fig8_official_quick_reproduce_the_papers_ordering(tmp_path) -> None:
    f7 = run_experiment("fig7_official", tmp_path / "7", quick=True, progress=False,
                        figures=False)
    f8 = run_experiment("fig8_official", tmp_path / "8", quick=True, progress=False,
                        figures=False)
    for res in (f7, f8):
        assert res.failed == 0 and set(res.runs["plant"]) == {"mujoco"}
        assert all(c["holds"] for c in res.claims), [c for c in res.claims if not c["holds"]]
    s8 = f8.summary.set_index("label")["e_p_rmse_mean"]
    assert s8["GMPC"] < 0.1 and s8["FBC"] > 0.3  # GMPC tracks, FBC fails


def test_experiment_model_params_override_the_official_defaults(tmp_path) -> None:
    from analysis.experiment import Experiment

    data = {"robot": "official_scout_mini", "reference": {"kind": "circle", "steps": 20},
            "plant": {"kind": "mujoco",
                      "mujoco": {"model_params": {"torsional_friction": 0.1}}},
            "controllers": [{"controller": "fbc"}]}
    res = run_experiment(Experiment.from_dict(data), tmp_path, progress=False, figures=False)
    assert res.failed == 0 and res.runs["e_p_rmse"].iloc[0] > 0
    data["plant"]["mujoco"]["model_params"] = {"torsional": 0.1}
    with pytest.raises(ValidationError, match="torsional_friction"):
        Experiment.from_dict(data)
