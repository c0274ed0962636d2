"""Predicted horizons (gmpc.horizons): recorded on request, saved, reloaded bit-identical."""

from __future__ import annotations

import numpy as np
import pytest

from gmpc import KinematicPlant, RunRecord, Spec, closed_loop, make_controller
from gmpc.batch import batch_closed_loop
from gmpc.errors import ValidationError
from gmpc.fsio import TornFolderError
from gmpc.horizons import FILE, Predictions, load_predictions
from gmpc.references import circle

REF = circle(0.15, 0.2, 0.02, 150)  # 3 s
START = (0.05, -0.05, 0.1)  # off the reference: the plan is not the feed-forward


def run(name, spec=None, **kw):
    return closed_loop(make_controller(name, REF, spec, **kw), KinematicPlant("turtlebot3"),
                       REF, start=START)


@pytest.fixture(scope="module")
def gmpc_run():
    return run("gmpc", Spec(record_predictions=True))


def test_predictions_have_the_documented_shapes_and_match_the_steps(gmpc_run):
    P = gmpc_run.predictions
    N = 10
    assert P.x_pred.shape == (150, N + 1, 3) and P.u_pred.shape == (150, N, 2)
    assert P.horizon == N and P.steps == 150
    np.testing.assert_array_equal(P.t, gmpc_run.t)
    np.testing.assert_array_equal(P.status, gmpc_run.status)
    assert P.available.all()
    # the first planned input is the command; the first predicted pose the measured one
    np.testing.assert_array_equal(P.u_pred[:, 0], gmpc_run.u_cmd)
    np.testing.assert_allclose(P.x_pred[:, 0], gmpc_run.pose, rtol=0, atol=1e-12)
    assert np.all(np.abs(P.x_pred[..., 2]) <= np.pi)


def test_predictions_reload_bit_identical(gmpc_run, tmp_path):
    gmpc_run.save(tmp_path / "run")
    assert (tmp_path / "run" / FILE).is_file()
    for P in (load_predictions(tmp_path / "run"), RunRecord.load(tmp_path / "run").predictions):
        assert isinstance(P, Predictions)
        for name in ("t", "x_pred", "u_pred"):
            a, b = getattr(P, name), getattr(gmpc_run.predictions, name)
            assert a.dtype == b.dtype == np.float64
            assert a.tobytes() == b.tobytes()
        np.testing.assert_array_equal(P.status, gmpc_run.predictions.status)
    # the same arrays give the same file (fixed zip dates): a rerun writes identical bytes
    assert gmpc_run.predictions.to_bytes() == load_predictions(tmp_path / "run").to_bytes()


def test_the_file_is_plain_npz(gmpc_run, tmp_path):
    gmpc_run.save(tmp_path / "run")
    with np.load(tmp_path / "run" / FILE, allow_pickle=False) as z:
        assert sorted(z.files) == ["status", "t", "u_pred", "x_pred"]
        assert z["x_pred"].shape == (150, 11, 3)
        assert z["status"].dtype.kind == "U"


def test_exact_model_predicts_the_next_measured_pose():
    """nmpc_lie's model is the exact discrete motion the kinematic plant integrates."""
    rec = run("nmpc_lie", Spec(formulation="nmpc_lie", record_predictions=True))
    P = rec.predictions
    err = np.abs(P.x_pred[:-1, 1] - rec.pose[1:]).max()
    assert err < 1e-9
    # GMPC's linearized error dynamics predict the same step only to second order
    lin = run("gmpc", Spec(record_predictions=True))
    lin_err = np.abs(lin.predictions.x_pred[:-1, 1] - lin.pose[1:]).max()
    assert 1e-5 < lin_err < 1e-2


def test_exact_arc_integrator_of_the_euler_nmpc_also_predicts_the_next_pose():
    rec = run("nmpc_euler", Spec(formulation="nmpc_euler", integrator="zoh",
                                 record_predictions=True))
    err = np.abs(rec.predictions.x_pred[:-1, 1] - rec.pose[1:]).max()
    assert err < 1e-8  # multiple shooting: the dynamics hold to IPOPT's tolerance


def test_feedback_law_gives_nan_rows():
    rec = closed_loop(make_controller("fbc", REF), KinematicPlant("turtlebot3"), REF,
                      start=START, predictions=True)
    P = rec.predictions
    assert P.horizon == 0 and P.x_pred.shape == (150, 1, 3) and P.u_pred.shape == (150, 0, 2)
    assert np.isnan(P.x_pred).all() and not P.available.any()


def test_fallback_steps_are_nan_rows():
    # a 1 ns budget: every solve arrives too late, the fallback is applied, no prediction
    rec = run("gmpc", Spec(record_predictions=True), time_budget_s=1e-9)
    assert (rec.fallback != "").all()
    assert np.isnan(rec.predictions.x_pred).all() and np.isnan(rec.predictions.u_pred).all()
    assert set(rec.predictions.status) == {"time_limit"}


def test_off_by_default_and_the_spec_round_trips(tmp_path):
    rec = run("gmpc", Spec())
    assert rec.predictions is None
    rec.save(tmp_path / "run")
    assert not (tmp_path / "run" / FILE).exists()
    with pytest.raises(ValidationError, match="run_dir.*record-predictions"):
        load_predictions(tmp_path / "run")
    assert "record_predictions" not in Spec().to_dict()  # older spec dicts unchanged
    on = Spec(record_predictions=True)
    assert Spec.from_toml(on.to_toml()) == on and "record_predictions = true" in on.to_toml()
    with pytest.raises(ValidationError, match="record_predictions"):
        Spec(record_predictions="yes")


def test_a_replaced_predictions_file_is_a_torn_folder(gmpc_run, tmp_path):
    gmpc_run.save(tmp_path / "run")
    p = tmp_path / "run" / FILE
    P = load_predictions(tmp_path / "run")
    P.x_pred[0, 0, 0] += 1.0
    p.write_bytes(P.to_bytes())
    with pytest.raises(TornFolderError, match="predictions.npz"):
        load_predictions(tmp_path / "run")


def test_batch_closed_loop_refuses_to_drop_the_request():
    with pytest.raises(ValidationError, match="^record_predictions: batch_closed_loop"):
        batch_closed_loop(Spec(record_predictions=True), REF, [START])
