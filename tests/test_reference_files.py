"""References from CSV / parquet files (gmpc.reference_files): the generator's, read back."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gmpc.errors import ValidationError
from gmpc.reference_files import (
    inputs_from_poses,
    read_reference,
    reference_frame,
    write_reference,
)
from gmpc.references import butterfly, circle

REFS = {"circle": circle(0.15, 0.2, 0.02, 400, start=(0.3, -0.1, 0.5)),
        "butterfly": butterfly(0.2, 0.02, 600)}


def _same(a, b, tol=1e-9):
    assert a.steps == b.steps and a.dt == pytest.approx(b.dt, rel=1e-12)
    np.testing.assert_allclose(a.xytheta, b.xytheta, rtol=0, atol=tol)
    np.testing.assert_allclose(a.u_d, b.u_d, rtol=0, atol=tol)


@pytest.mark.parametrize("name", sorted(REFS))
def test_poses_csv_gives_the_generators_reference(tmp_path, name):
    ref = REFS[name]
    write_reference(ref, tmp_path / "r.csv")
    got = read_reference(tmp_path / "r.csv")
    _same(got, ref)
    assert got.params["columns"] == "poses" and got.name == "file"
    # the inputs are the SE(2) log of consecutive poses over dt: exact to round-off here
    assert np.abs(got.u_d - ref.u_d).max() < 1e-12


@pytest.mark.parametrize("name", sorted(REFS))
def test_inputs_csv_integrates_from_the_start_pose(tmp_path, name):
    ref = REFS[name]
    write_reference(ref, tmp_path / "u.csv", columns="inputs")
    assert list(pd.read_csv(tmp_path / "u.csv").columns) == ["t", "mu", "omega"]
    got = read_reference(tmp_path / "u.csv", start=ref.xytheta[0])
    _same(got, ref)
    assert got.params["columns"] == "inputs"
    np.testing.assert_array_equal(got.u_d, ref.u_d)  # 17 digits: the same floats


def test_inputs_file_start_from_its_first_pose_or_the_origin(tmp_path):
    ref = REFS["circle"]
    df = reference_frame(ref, "inputs")
    df[["x", "y", "theta"]] = ref.xytheta[:-1]
    df.to_csv(tmp_path / "both.csv", index=False, float_format="%.17g")
    _same(read_reference(tmp_path / "both.csv"), ref)  # first row's pose is the start
    plain = read_reference(tmp_path / "both.csv", start=(0.0, 0.0, 0.0))
    np.testing.assert_allclose(plain.xytheta[0], [0, 0, 0], atol=0)
    reference_frame(ref, "inputs").to_csv(tmp_path / "u.csv", index=False)
    np.testing.assert_allclose(read_reference(tmp_path / "u.csv").xytheta[0], [0, 0, 0])


@pytest.mark.extra("parquet")
@pytest.mark.parametrize("columns", ["poses", "inputs"])
def test_parquet_reads_like_csv(tmp_path, columns):
    ref = REFS["circle"]
    write_reference(ref, tmp_path / "r.parquet", columns=columns)
    got = read_reference(tmp_path / "r.parquet", start=ref.xytheta[0])
    _same(got, ref)


def test_dt_is_the_files_spacing_or_must_match(tmp_path):
    ref = circle(0.1, 0.3, 0.05, 100)
    write_reference(ref, tmp_path / "r.csv")
    assert read_reference(tmp_path / "r.csv").dt == pytest.approx(0.05, rel=1e-12)
    assert read_reference(tmp_path / "r.csv", dt=0.05).steps == 100
    with pytest.raises(ValidationError, match=r"^dt: 0.02 s differs from the spacing of "
                                              r"column 't'") as err:
        read_reference(tmp_path / "r.csv", dt=0.02)
    assert err.value.field == "dt"


def test_uneven_t_is_an_error_naming_the_column(tmp_path):
    df = reference_frame(REFS["circle"])
    df.loc[7, "t"] += 1e-4
    df.to_csv(tmp_path / "r.csv", index=False)
    with pytest.raises(ValidationError, match=r"column 't' .* not uniformly spaced: rows "
                                              r"6\.\.7") as err:
        read_reference(tmp_path / "r.csv")
    assert err.value.field == "t"


@pytest.mark.parametrize("edit, field, text", [
    (lambda df: df.drop(columns=["theta"]), "reference", "needs the columns t, x, y, theta"),
    (lambda df: df.drop(columns=["t"]), "reference", "needs the columns"),
    (lambda df: df.assign(y=["a"] + [0.0] * (len(df) - 1)), "y", "non-number"),
    (lambda df: df.assign(x=[np.nan] + [0.0] * (len(df) - 1)), "x", "not finite at row 0"),
    (lambda df: df.iloc[:1], "t", "at least 2 rows"),
    (lambda df: df.iloc[::-1], "t", "must increase"),
])
def test_bad_files_name_the_field(tmp_path, edit, field, text):
    edit(reference_frame(REFS["circle"])).to_csv(tmp_path / "r.csv", index=False)
    with pytest.raises(ValidationError, match=text) as err:
        read_reference(tmp_path / "r.csv")
    assert err.value.field == field


def test_missing_file_and_unknown_suffix(tmp_path):
    with pytest.raises(ValidationError, match="does not exist"):
        read_reference(tmp_path / "none.csv")
    (tmp_path / "r.txt").write_text("t,x,y,theta\n")
    with pytest.raises(ValidationError, match="suffix"):
        read_reference(tmp_path / "r.txt")


def test_sideways_poses_warn_and_drop_the_lateral_velocity(tmp_path):
    t = np.arange(11) * 0.1
    pd.DataFrame({"t": t, "x": 0.0, "y": 0.05 * t, "theta": 0.0}).to_csv(tmp_path / "s.csv",
                                                                         index=False)
    with pytest.warns(UserWarning, match=r"lateral velocity up to 0.05 m/s"):
        ref = read_reference(tmp_path / "s.csv")
    np.testing.assert_allclose(ref.u_d, 0.0, atol=1e-12)  # no forward speed, no turn
    np.testing.assert_allclose(ref.xytheta[:, 1], 0.05 * t, atol=1e-15)  # poses kept


def test_inputs_from_poses_is_the_group_log():
    ref = REFS["butterfly"]
    u, lateral = inputs_from_poses(ref.poses, ref.dt)
    np.testing.assert_allclose(u, ref.u_d, rtol=0, atol=1e-12)
    assert np.abs(lateral).max() < 1e-12
