"""Learning the wheel parameters: the wheel map, the Q-learning route, the baseline, the study."""

from __future__ import annotations

import numpy as np
import pytest

from analysis import learning as study
from analysis.schema import study_runner
from gmpc.errors import UnknownNameError, ValidationError
from gmpc.learning import (
    ErrorModel,
    NotIdentifiableError,
    Policy,
    Transitions,
    WheelDrive,
    collect,
    fit_q_kernel,
    identify_b,
    identify_wheels,
    learn_wheels,
    policy_iteration,
    project_wheels,
)
from gmpc.lie import se2
from gmpc.plants import KinematicPlant
from gmpc.robots import SCOUT_MINI, TURTLEBOT3, wheel_map

MODEL = ErrorModel.circle(0.02, 0.2, 0.02)
TRUE_R, TRUE_L = 0.036, 0.23


# ---------------------------------------------------------------------- the wheel map
def test_wheel_map_is_the_robots_mixing() -> None:
    w = np.array([[0.3, 1.2], [-2.0, 0.5]])
    for robot in (TURTLEBOT3, SCOUT_MINI):
        twist = w @ robot.wheel_map.T
        np.testing.assert_allclose(twist[:, 1], 0.0)
        per_wheel = w if robot.n_wheels == 2 else np.tile(w, 2)
        np.testing.assert_allclose(twist[:, [0, 2]], robot.twist_from_wheels(per_wheel),
                                   rtol=1e-14)
    np.testing.assert_allclose(wheel_map(0.036, 0.23), [[0.018, 0.018], [0, 0],
                                                        [-0.036 / 0.23, 0.036 / 0.23]])
    tb = TURTLEBOT3.with_wheels(0.036, 0.23)
    assert (tb.wheel_radius, tb.track, tb.mu_max) == (0.036, 0.23, TURTLEBOT3.mu_max)
    assert SCOUT_MINI.with_wheels(0.09, 0.95).effective_track == pytest.approx(0.95)
    with pytest.raises(ValidationError, match="track"):
        TURTLEBOT3.with_wheels(0.036, -0.1)
    with pytest.raises(ValidationError, match="wheel_radius"):
        wheel_map(float("nan"), 0.2)


def test_projection_is_exact_on_the_structure_and_refuses_others() -> None:
    B = MODEL.B(TRUE_R, TRUE_L)
    assert project_wheels(B, MODEL.dt) == pytest.approx((TRUE_R, TRUE_L), rel=1e-14)
    # the Frobenius projection: a perturbation orthogonal to the structure changes nothing
    ortho = np.array([[1.0, -1.0], [0.3, 0.2], [1.0, 1.0]]) * 1e-4
    assert project_wheels(B + ortho, MODEL.dt) == pytest.approx((TRUE_R, TRUE_L), rel=1e-12)
    with pytest.raises(NotIdentifiableError, match="B32 - B31"):
        project_wheels(B[:, ::-1], MODEL.dt)  # wheels swapped: turning the wrong way


# ---------------------------------------------------------------------- the Q-learning route
def _linear_data(noise: float, steps: int = 200, seed: int = 0) -> tuple[Transitions, Policy]:
    guess = MODEL.lqr(MODEL.B(0.045, 0.17))
    data = Transitions.from_model(MODEL, MODEL.B(TRUE_R, TRUE_L), guess, steps, noise,
                                  np.random.default_rng(seed))
    return data, guess


def test_q_learning_recovers_b_exactly_on_noise_free_linear_data() -> None:
    data, guess = _linear_data(2.0)
    res = policy_iteration(data, MODEL, guess)
    assert res.converged and res.iterations <= 5
    np.testing.assert_allclose(res.B, MODEL.B(TRUE_R, TRUE_L), atol=1e-13)
    assert (res.wheel_radius, res.track) == pytest.approx((TRUE_R, TRUE_L), rel=1e-10)
    # the improved policy is the LQR of the true B, the feedforward holds x = 0
    lqr = MODEL.lqr(MODEL.B(TRUE_R, TRUE_L))
    np.testing.assert_allclose(res.policy.K, lqr.K, rtol=1e-8)
    np.testing.assert_allclose(MODEL.B(TRUE_R, TRUE_L) @ res.policy.k + MODEL.c, 0, atol=1e-15)
    assert res.kernel.residual_rms < 1e-10 and abs(res.kernel.average_cost) < 1e-10
    # the first fit, for the guess's wrong feedforward, is exact too: its average cost is > 0
    first = fit_q_kernel(data, MODEL, guess)
    assert first.residual_rms < 1e-10 and first.average_cost > 1e-6


def test_least_squares_is_exact_on_linear_data() -> None:
    data, _ = _linear_data(2.0)
    np.testing.assert_allclose(identify_b(data, MODEL), MODEL.B(TRUE_R, TRUE_L), atol=1e-15)


def test_data_that_cannot_identify_are_refused() -> None:
    quiet, guess = _linear_data(0.0)
    with pytest.raises(NotIdentifiableError, match="rank-deficient fit .*exploration noise"):
        fit_q_kernel(quiet, MODEL, guess)
    few, _ = _linear_data(2.0, steps=10)
    with pytest.raises(NotIdentifiableError, match="10 samples for 21 unknowns"):
        fit_q_kernel(few, MODEL, guess)
    constant = Policy(np.zeros((2, 3)), np.array([0.5, 1.0]))
    data = Transitions.from_model(MODEL, MODEL.B(TRUE_R, TRUE_L), constant, 100, 0.0,
                                  np.random.default_rng(0))
    with pytest.raises(NotIdentifiableError, match="least-squares B: rank-deficient"):
        identify_b(data, MODEL)
    drive = WheelDrive(KinematicPlant(TURTLEBOT3))
    with pytest.raises(ValidationError, match="noise_std"):
        learn_wheels(drive, MODEL, 0.04, 0.2, np.random.default_rng(0), noise_std=0.0)
    with pytest.raises(UnknownNameError, match="method"):
        learn_wheels(drive, MODEL, 0.04, 0.2, np.random.default_rng(0), method="newton")
    with pytest.raises(ValidationError, match="no wheel encoders"):
        collect(drive, MODEL, guess, 10, 1.0, np.random.default_rng(0), wheel_input="encoders")
    with pytest.raises(ValidationError, match="v_d"):
        ErrorModel.circle(0.0, 0.2, 0.02)


def test_both_routes_agree_on_rich_plant_data() -> None:
    truth = TURTLEBOT3.with_wheels(TRUE_R, TRUE_L)
    drive = WheelDrive(KinematicPlant(truth))
    guess = MODEL.lqr(MODEL.B(TRUE_R, TRUE_L))
    data = collect(drive, MODEL, guess, 2000, 2.0, np.random.default_rng(1))
    q = policy_iteration(data, MODEL, guess)
    ls = identify_wheels(data, MODEL)
    assert q.converged
    np.testing.assert_allclose([q.wheel_radius, q.track], ls, rtol=5e-3)
    np.testing.assert_allclose(ls, [TRUE_R, TRUE_L], rtol=5e-3)


# ---------------------------------------------------------------------- the wheel drive
def test_wheel_drive_mixes_with_the_model_and_moves_with_the_truth() -> None:
    u = np.array([0.1, 0.5])
    same = WheelDrive(KinematicPlant(TURTLEBOT3))
    direct = KinematicPlant(TURTLEBOT3)
    np.testing.assert_allclose(same.step(u), direct.step(u), atol=1e-15)
    np.testing.assert_allclose(same.applied, u, rtol=1e-14)
    true = TURTLEBOT3.with_wheels(0.030, 0.184)
    off = WheelDrive(KinematicPlant(true), model=TURTLEBOT3)
    X = off.step(u)
    w = np.linalg.solve(TURTLEBOT3.wheel_map[[0, 2]], u)  # the nominal firmware's wheels
    np.testing.assert_allclose(se2.log(X) / 0.02, true.wheel_map @ w, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(off.applied_wheels, w, rtol=1e-12)


# ---------------------------------------------------------------------- the study
def test_quick_monte_carlo_meets_the_reference_means() -> None:
    cfg = study.load_config(quick=True)
    assert cfg["monte_carlo"]["seeds"] == 3
    rows = study.monte_carlo(cfg)
    assert list(rows.columns[:6]) == ["seed", "iteration", "r", "l", "e_p_rmse", "e_p_final"]
    assert len(rows) == 3 * 4 and (rows["error"] == "").all()
    ref = cfg["reference_table"]
    learned, guess = rows[rows["iteration"] >= 1], rows[rows["iteration"] == 0]
    assert learned["l"].mean() == pytest.approx(ref["l_learned"][0], abs=1e-3)
    assert learned["r"].mean() == pytest.approx(ref["r_learned"][0], abs=2e-4)
    assert learned["l"].std() < 1e-3 and learned["r"].std() < 2e-4
    assert learned["e_p_rmse"].mean() < 5e-5 and learned["e_p_rmse"].max() < 1e-4
    assert 1e-3 < guess["e_p_rmse"].mean() < 1e-2  # the table: 3.98e-3 (max 8.12e-3)
    # every iteration of every seed improves on its own guess by an order of magnitude
    assert (learned["e_p_rmse"].to_numpy() < 0.1 * np.repeat(guess["e_p_rmse"].to_numpy(), 3)).all()


def test_tracking_with_learned_wheels_beats_nominal(tmp_path) -> None:
    cfg = study.load_config(quick=True)
    cfg["plants"] = [p for p in cfg["plants"] if p["plant"] == "kinematic"]
    cfg["tracking"].update(duration=1.0, starts=[[0.0, 0.0, 0.0]], claim_start=0,
                           controllers=cfg["tracking"]["controllers"][:1])
    rows = study.tracking(cfg, {"kinematic": (0.03002, 0.1841)})
    assert list(rows.columns[:4]) == ["controller", "parameters", "plant", "e_p_rmse"]
    e = rows.set_index("parameters")["e_p_rmse"]
    assert e["true"] < 1e-12 < e["learned"] < 1e-2 * e["nominal"]
    assert (rows["failed_steps"] == 0).all()


@pytest.mark.parametrize(("old", "new", "error", "match"), [
    ("noise_hold = 25", "noise_holds = 25", UnknownNameError, "noise_hold"),
    ('method = "least_squares"', 'method = "ls"', UnknownNameError, "q_learning"),
    ('controller = "nmpc_euler"', 'controller = "nmpc_eulr"', UnknownNameError, "nmpc_euler"),
    ("true_track = 0.184", "true_track = -0.184", ValidationError, "track"),
    ("guess_track = [0.15, 0.30]", "guess_track = [0.3, 0.15]", ValidationError, "guess_track"),
])
def test_config_errors(tmp_path, old, new, error, match) -> None:
    text = study._DEFAULT.read_text()
    assert old in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(old, new))
    with pytest.raises(error, match=match):
        study.load_config(bad)


def test_the_study_is_registered() -> None:
    assert study_runner("lie_learning") is study.main


@pytest.mark.extra("mujoco")
def test_encoders_give_the_mean_wheel_speed_on_mujoco() -> None:
    from dm_tasks.plant import MujocoPlant

    drive = WheelDrive(MujocoPlant(TURTLEBOT3))
    drive.reset((0.0, 0.0, 0.0))
    w = np.array([2.0, 3.0])
    for _ in range(50):
        drive.step_wheels(w)
    a0 = drive.encoders()
    drive.step_wheels(w)
    np.testing.assert_allclose((drive.encoders() - a0) / drive.dt, w, rtol=1e-3)
