"""Model mismatch: the kinematic plant's actuator gains, and the study's quick form."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.mismatch import grid, heatmap, load_config, run_mismatch
from gmpc.errors import UnknownNameError, ValidationError
from gmpc.lie import se2
from gmpc.plants import KinematicPlant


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
