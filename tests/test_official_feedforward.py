"""The butterfly's official feed-forward option and the CLI's butterfly start pose."""

from __future__ import annotations

import json

import numpy as np
import pytest

from analysis.experiment import build_reference, load_experiment
from gmpc.cli import main
from gmpc.errors import ValidationError
from gmpc.references import butterfly


def test_official_feedforward_is_zero_first_and_lagged_one_sample() -> None:
    ours = butterfly(1.8, 0.02, 200)
    off = butterfly(1.8, 0.02, 200, official_feedforward=True)
    np.testing.assert_array_equal(off.poses, ours.poses)  # the same curve
    np.testing.assert_array_equal(off.u_d[0], [0.0, 0.0])
    np.testing.assert_array_equal(off.u_d[1:], ours.u_d[:-1])
    assert off.params["official_feedforward"] is True
    with pytest.raises(ValidationError, match="official_feedforward"):
        butterfly(official_feedforward=1)  # type: ignore[arg-type]


def test_toml_option_builds_the_official_inputs(tmp_path) -> None:
    ref = build_reference({"kind": "butterfly", "dt": 0.02, "steps": 10,
                           "official_feedforward": True})
    np.testing.assert_array_equal(ref.u_d[0], [0.0, 0.0])
    f = tmp_path / "x.toml"
    f.write_text('[reference]\nkind = "butterfly"\nofficial_feedforward = "yes"\n'
                 '[[controllers]]\ncontroller = "fbc"\n')
    with pytest.raises(ValidationError, match="official_feedforward"):
        load_experiment(f)


def _start(out) -> list[float]:
    import pandas as pd

    row = pd.read_csv(out / "steps.csv").iloc[0]
    return [row["x"], row["y"], row["theta"]]


def test_cli_butterfly_starts_on_the_reference_unless_x0(tmp_path) -> None:
    ref = butterfly(0.2, 0.02, 20)
    assert main(["run", "--formulation", "fbc", "--reference", "butterfly", "--steps", "20",
                 "--out", str(tmp_path / "a")]) == 0
    np.testing.assert_allclose(_start(tmp_path / "a"), ref.xytheta[0], atol=1e-12)
    assert ref.xytheta[0][2] == pytest.approx(np.arctan2(1, 2))  # 0.46 rad, not 0
    assert main(["run", "--formulation", "fbc", "--reference", "butterfly", "--steps", "20",
                 "--x0", "0,0,0", "--out", str(tmp_path / "b")]) == 0
    np.testing.assert_allclose(_start(tmp_path / "b"), [0, 0, 0], atol=1e-12)
    assert main(["run", "--formulation", "fbc", "--reference", "butterfly", "--steps", "20",
                 "--official-feedforward", "--out", str(tmp_path / "c")]) == 0
    s = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert s["steps"] == 20
    assert main(["run", "--formulation", "fbc", "--official-feedforward",
                 "--out", str(tmp_path / "d")]) == 2  # circle: one clear error


def test_fbc_spins_with_the_official_feedforward_not_with_ours() -> None:
    from gmpc.controllers import make_controller
    from gmpc.loop import closed_loop
    from gmpc.plants import KinematicPlant

    lag = {}
    for off in (False, True):
        ref = butterfly(0.2, 0.02, 2500, start=(0, 0, 0), official_feedforward=off)
        rec = closed_loop(make_controller("fbc", ref), KinematicPlant("turtlebot3"), ref,
                          start=(0, 0, 0))
        lag[off] = np.max(np.abs(np.unwrap(rec.pose[:, 2]) - np.unwrap(rec.pose_ref[:, 2])))
    assert lag[False] < 1e-6  # ours: tracked exactly, no spin
    assert lag[True] > 2 * np.pi - 0.3  # official: one full turn at the ±π crossing
