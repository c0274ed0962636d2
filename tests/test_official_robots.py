"""The paper's simulated robots (dm_tasks.official) against the figures measured on its simulator.

Targets (the paper's PyBullet environments, run headless; see docs "Reproducing the
paper"): step gains within 5 %, the response shapes, and the Fig. 6 calibration circle
within 1.5x on e_p RMSE per controller.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import dm_tasks
from analysis.experiment import run_experiment
from dm_tasks.identify import mean_delay, step_gain, step_response, yaw_fade_speed
from dm_tasks.official import OFFICIAL_PARAMS, official_command, official_model_xml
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


#: Every step-response gain measured on the paper's simulator:
#: (robot, command held before, step command, axis 0 = μ / 1 = ω, gain there).
REFERENCE_GAINS = [
    ("official_turtlebot", (0.0, 0.0), (0.11, 0.0), 0, 1.002),
    ("official_turtlebot", (0.0, 0.0), (0.0, 0.947), 1, 0.993),
    ("official_turtlebot", (0.11, 0.0), (0.11, 0.947), 1, 0.961),
    ("official_turtlebot", (0.0, 0.0), (0.05, 0.0), 0, 0.990),
    ("official_turtlebot", (0.0, 0.0), (0.0, 0.5), 1, 0.994),
    ("official_scout_mini", (0.0, 0.0), (1.5, 0.0), 0, 0.463),
    ("official_scout_mini", (0.0, 0.0), (0.5, 0.0), 0, 0.462),
    ("official_scout_mini", (0.5, 0.0), (1.5, 0.0), 0, 0.464),
    ("official_scout_mini", (0.0, 0.0), (0.0, 0.841), 1, 0.112),
    ("official_scout_mini", (0.0, 0.0), (0.0, 0.7), 1, 0.104),
    ("official_scout_mini", (0.5, 0.0), (0.5, 0.7), 1, 0.101),
    ("official_scout_mini", (1.5, 0.0), (1.5, 0.841), 1, 0.091),
]


def measured_gain(robot: str, before: tuple[float, float], command: tuple[float, float],
                  axis: int) -> float:
    """Achieved change / commanded change, with the protocol (1 s at rest, 2 s cruise)."""
    lead = SETTLE + (100 if any(before) else 0)
    y = step_response(robot, command, 100, before=before, lead_steps=lead)[:, axis]
    initial = 0.0
    if before[axis] != 0:  # the cruise's own final value, from a step to `before`
        initial = float(np.mean(response(robot, before)[-20:, axis]))
    return (float(np.mean(y[-20:])) - initial) / (command[axis] - before[axis])


@pytest.mark.parametrize(("robot", "before", "command", "axis", "target"), REFERENCE_GAINS)
def test_every_step_gain_within_five_percent(robot, before, command, axis, target) -> None:
    assert measured_gain(robot, before, command, axis) == pytest.approx(target, rel=0.05)


def test_turtlebot_follows_within_one_step() -> None:
    v = response("official_turtlebot", (0.11, 0.0))[:, 0]
    w = response("official_turtlebot", (0.0, 0.947))[:, 1]
    # no measurable lag: most of the step in the first 20 ms sample, mean delay < 10 ms
    assert v[0] / np.mean(v[-20:]) > 0.8 and w[0] / np.mean(w[-20:]) > 0.75
    assert abs(mean_delay(v, 0.02)) < 0.01 and abs(mean_delay(w, 0.02)) < 0.01


def test_scout_mini_forward_gain_and_friction_limited_rise() -> None:
    v = response("official_scout_mini", (1.5, 0.0))[:, 0]
    assert step_gain(v, 1.5) == pytest.approx(0.082 / 0.175, rel=0.02)  # the radius ratio
    y = v / np.mean(v[-20:])
    t90 = 0.02 * int(np.argmax(y > 0.9))
    assert 0.08 <= t90 <= 0.2  # measured 0.14 s: friction-limited, about 5 m/s²
    accel = 0.9 * np.mean(v[-20:]) / t90  # mean acceleration to 90 %
    assert 3.0 < accel < 1.3 * 0.5 * 9.81  # about the friction limit 0.5 g


@pytest.mark.parametrize(("before", "command", "t90_ref"),
                         [((0.0, 0.0), (0.0, 0.841), 1.2), ((0.0, 0.0), (0.0, 0.7), 1.1),
                          ((1.5, 0.0), (1.5, 0.841), None)])
def test_scout_mini_yaw_fast_part_and_creep(before, command, t90_ref) -> None:
    lead = SETTLE + (100 if any(before) else 0)
    w = step_response("official_scout_mini", command, 100, before=before, lead_steps=lead)[:, 1]
    y = w / np.mean(w[-20:])
    assert 0.55 <= y[0] <= 0.85  # measured 72 % in the first step (at 0.841 rad/s)
    t90 = 0.02 * int(np.argmax(y > 0.9))
    assert 0.7 <= t90 <= 1.6  # measured 1.2 s / 1.1 s: a slow creep after the fast part
    if t90_ref is not None:
        assert t90 == pytest.approx(t90_ref, rel=0.25)
    assert np.mean(y[5:15]) < 0.85  # still creeping 0.1-0.3 s after the step


def test_yaw_fade_is_the_fit_to_the_cruising_gains() -> None:
    # the mapping parameter is what identify.yaw_fade_speed gives on the unfaded model
    p = OFFICIAL_PARAMS["official_scout_mini"]
    bare = dataclasses.replace(p, yaw_fade_speed=0.0)
    rest = [step_gain(step_response("official_scout_mini", (0.0, w), 100, lead_steps=SETTLE,
                                    model_params=bare)[:, 1], w) for w in (0.7, 0.841)]
    v0 = yaw_fade_speed([0.5, 1.5], rest, [0.101, 0.091])
    assert p.yaw_fade_speed == pytest.approx(v0, rel=0.02)
    # without the fade the gain does not fall with speed: the physics alone misses by > 15 %
    cruise = step_response("official_scout_mini", (1.5, 0.841), 100, before=(1.5, 0.0),
                           lead_steps=SETTLE + 100, model_params=bare)[:, 1]
    assert step_gain(cruise, 0.841) > 1.15 * 0.091
    np.testing.assert_allclose(official_command(p, [1.5, 0.841]),
                               [1.5, 0.841 / (1 + 1.5 / p.yaw_fade_speed)])
    np.testing.assert_array_equal(official_command(bare, [1.5, 0.841]), [1.5, 0.841])


def test_yaw_fade_fit_recovers_a_synthetic_fade() -> None:
    speeds = np.array([0.3, 0.9, 2.0])
    rest = np.array([0.11, 0.12, 0.10])
    cruise = rest / (1.0 + speeds / 4.0)
    assert yaw_fade_speed(speeds, rest, cruise) == pytest.approx(4.0, rel=1e-12)
    assert yaw_fade_speed(-speeds, rest, cruise) == pytest.approx(4.0, rel=1e-12)
    with pytest.raises(ValidationError, match="cruise_gains"):
        yaw_fade_speed(speeds, rest, 1.1 * rest)
    with pytest.raises(ValidationError, match="speeds"):
        yaw_fade_speed([0.0, 0.0, 0.0], rest, cruise)
    with pytest.raises(ValidationError, match="rest_gains"):
        yaw_fade_speed(speeds, rest[:2], cruise)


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
