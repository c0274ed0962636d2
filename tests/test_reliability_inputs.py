"""Bad input is one clear error before any work: reference files, TOML, run options, spec keys.

Reference files are read as typed (no coercion of text, true/false, date-time or
dictionary-encoded columns), their time step is uniform relative to the step, and they
are checked against the step cap before they are read; deep TOML nesting, a spec file
that tries to lift the caps, out-of-range periods and coordinates and non-string spec
keys are refused naming the field and what is allowed.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from analysis import grid
from analysis.experiment import Experiment
from gmpc import budget, reference_files
from gmpc.cli import DT_RANGE, main
from gmpc.errors import BoundError, ValidationError
from gmpc.reference_files import read_reference, reference_frame, write_reference
from gmpc.references import circle
from gmpc.spec import MAX_TOML_DEPTH, Spec, load_toml

REF = circle(0.15, 0.2, 0.02, 50)


def _one_line_error(capsys, code, *needles):
    out, err = capsys.readouterr()
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("gmpc: error: "), lines[0]
    assert "Traceback" not in err and "Warning" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def _not_read(monkeypatch):
    """Make reading a table whole fail the test: the checks must come first."""
    def refuse(*args, **kwargs):
        raise AssertionError("the file was read whole")

    monkeypatch.setattr(reference_files.pd, "read_csv", refuse)
    monkeypatch.setattr(reference_files.pd, "read_parquet", refuse)


# ------------------------------------------------------------ reference files: types
@pytest.mark.extra("parquet")
@pytest.mark.parametrize("column, make, what", [
    ("t", lambda df: df.assign(t=df["t"].map(repr)), "text values"),
    ("x", lambda df: df.assign(x=df["x"] > 0), "true/false values"),
    ("x", lambda df: df.assign(x=df["x"].map(repr).astype("category")), "dictionary-encoded"),
    ("t", lambda df: df.assign(t=pd.date_range("2026-01-01", periods=len(df), freq="20ms")),
     "date-time values"),
    ("theta", lambda df: df.assign(theta=df["theta"].astype(str)), "text values"),
])
def test_parquet_columns_are_taken_as_typed_not_coerced(tmp_path, column, make, what):
    path = tmp_path / "r.parquet"
    make(reference_frame(REF)).to_parquet(path, index=False)
    with pytest.raises(ValidationError, match=f"^{column}: column '{column}' of .* {what}.*"
                                              "allowed: float or integer"):
        read_reference(path)


@pytest.mark.extra("parquet")
def test_a_dictionary_encoded_arrow_column_is_refused(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    df = reference_frame(REF)
    table = pa.table({"t": df["t"], "x": pa.array(df["x"].map(repr)).dictionary_encode(),
                      "y": df["y"], "theta": df["theta"]})
    pq.write_table(table, tmp_path / "r.parquet")
    with pytest.raises(ValidationError, match="^x: .* dictionary-encoded"):
        read_reference(tmp_path / "r.parquet")


@pytest.mark.extra("parquet")
def test_float_columns_stored_with_a_dictionary_read_as_their_numbers(tmp_path):
    """Parquet's dictionary page encoding of numbers is storage only: the values are floats."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    df = reference_frame(REF)
    table = pa.table({c: pa.array(df[c]).dictionary_encode() if c != "t" else df[c]
                      for c in df.columns})
    pq.write_table(table, tmp_path / "r.parquet", use_dictionary=True)
    df.to_parquet(tmp_path / "plain.parquet", index=False)
    got, plain = read_reference(tmp_path / "r.parquet"), read_reference(tmp_path / "plain.parquet")
    np.testing.assert_array_equal(got.xytheta, plain.xytheta)
    np.testing.assert_array_equal(got.u_d, plain.u_d)


def test_a_csv_of_true_false_is_refused(tmp_path):
    df = reference_frame(REF).assign(y=lambda d: d["y"] > 0)
    df.to_csv(tmp_path / "r.csv", index=False)
    with pytest.raises(ValidationError, match="^y: .* true/false values"):
        read_reference(tmp_path / "r.csv")


def test_a_text_cell_names_its_row(tmp_path):
    df = reference_frame(REF).astype({"x": object})
    df.loc[7, "x"] = "oops"
    df.to_csv(tmp_path / "r.csv", index=False)
    with pytest.raises(ValidationError, match=r"^x: .* non-number: text values \(row 7: 'oops'\)"):
        read_reference(tmp_path / "r.csv")


# ---------------------------------------------------------- reference files: uniform step
def _unix(dt: float, jump_at: int | None = None, jump: float = 0.0) -> pd.DataFrame:
    df = reference_frame(circle(0.15, 0.2, dt, 50))
    t = 1.7e9 + np.arange(len(df)) * dt
    if jump_at is not None:
        t[jump_at] += jump
    return df.assign(t=t)


@pytest.mark.parametrize("suffix", [".csv", pytest.param(".parquet", marks=pytest.mark.extra(
    "parquet"))])
@pytest.mark.parametrize("jump", [0.5, -0.5])
def test_unix_seconds_with_half_second_jumps_are_not_uniform(tmp_path, suffix, jump):
    path = tmp_path / f"r{suffix}"
    df = _unix(1.0, 20, jump)
    if suffix == ".csv":
        df.to_csv(path, index=False, float_format="%.17g")
    else:
        df.to_parquet(path, index=False)
    with pytest.raises(ValidationError, match=r"^t: column 't' .* not uniformly spaced: rows "
                                              r"19\.\.20 step"):
        read_reference(path)


@pytest.mark.parametrize("dt", [1.0, 0.02])
def test_unix_seconds_at_a_uniform_step_pass(tmp_path, dt):
    _unix(dt).to_csv(tmp_path / "r.csv", index=False, float_format="%.17g")
    ref = read_reference(tmp_path / "r.csv")
    assert ref.steps == 50 and ref.dt == pytest.approx(dt, rel=1e-6)


def test_a_jump_of_a_tenth_of_a_step_is_caught_at_any_offset(tmp_path):
    for offset in (0.0, 1e3, 1.7e9):
        df = reference_frame(REF).assign(t=lambda d, o=offset: d["t"] + o)
        df.loc[30, "t"] += 0.002
        df.to_csv(tmp_path / "r.csv", index=False, float_format="%.17g")
        with pytest.raises(ValidationError, match="not uniformly spaced: rows 29..30"):
            read_reference(tmp_path / "r.csv")


def test_times_too_large_for_their_step_are_refused(tmp_path):
    df = reference_frame(REF).assign(t=lambda d: 1e14 + d["t"])  # float64 resolves ~0.06 s
    df.to_csv(tmp_path / "r.csv", index=False, float_format="%.17g")
    with pytest.raises(ValidationError, match="^t: .* too large for its step.*allowed: times "
                                              "relative to the start"):
        read_reference(tmp_path / "r.csv")


# ------------------------------------------------------- reference files: before reading
def test_a_sparse_3_gb_file_is_refused_from_its_size(tmp_path, monkeypatch):
    path = tmp_path / "huge.csv"
    with open(path, "wb") as fh:
        fh.truncate(3 * 1024**3)  # sparse: nothing written
    _not_read(monkeypatch)
    with pytest.raises(BoundError, match=r"^reference: .*huge.csv' is 3221 MB, more than a "
                                         r"reference within the step cap can take .*--no-limits"):
        read_reference(path)


def test_a_csv_above_the_step_cap_is_refused_from_its_lines(tmp_path, monkeypatch):
    path = tmp_path / "long.csv"
    rows = budget.max_steps() + 10
    path.write_bytes(b"t,mu,omega\n" + b"0,0,0\n" * rows)  # 27 MB of rows above the cap
    _not_read(monkeypatch)
    with pytest.raises(BoundError, match=r"^reference: .*long.csv' holds at least \d+ steps, "
                                         r"which need about 2 GiB, above the cap"):
        read_reference(path)


@pytest.mark.extra("parquet")
def test_a_parquet_above_the_step_cap_is_refused_from_its_metadata(tmp_path, monkeypatch):
    write_reference(circle(0.15, 0.2, 0.02, 400), tmp_path / "r.parquet")
    monkeypatch.setattr(budget, "MAX_RUN_BYTES", 100 * budget.BYTES_PER_STEP)  # 100 steps
    with monkeypatch.context() as m:
        _not_read(m)
        with pytest.raises(BoundError, match="holds at least 400 steps"):
            read_reference(tmp_path / "r.parquet")
    monkeypatch.setenv("GMPC_NO_LIMITS", "1")  # lifted: read
    assert read_reference(tmp_path / "r.parquet").steps == 400


def test_a_binary_or_one_line_csv_is_refused_without_parsing(tmp_path, monkeypatch):
    _not_read(monkeypatch)
    (tmp_path / "nul.csv").write_bytes(b"t,x,y,theta\n0,0,0,0\n\0\0\0")
    with pytest.raises(ValidationError, match=r"^reference: .*nul.csv' is not a text file \(a "
                                              r"NUL byte at byte 20\)"):
        read_reference(tmp_path / "nul.csv")
    (tmp_path / "line.csv").write_bytes(b"t," + b"9" * (2 << 20))
    with pytest.raises(ValidationError, match="has a line longer than 65536 bytes"):
        read_reference(tmp_path / "line.csv")


def test_the_cli_names_the_reference_option_for_a_file_above_the_cap(tmp_path, capsys):
    path = tmp_path / "long.csv"
    path.write_bytes(b"t,mu,omega\n" + b"0,0,0\n" * (budget.max_steps() + 10))
    code = main(["run", "--reference", f"file:{path}", "--out", str(tmp_path / "o")])
    _one_line_error(capsys, code, "--reference:", "above the cap")
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------------------ TOML
DEEP = {
    "arrays (parser recursion)": "a = " + "[" * 2000 + "]" * 2000,
    "inline tables (parser recursion)": "a = " + "{b = " * 600 + "1" + "}" * 600,
    "dotted tables": "[" + ".".join(["a"] * 3000) + "]\nx = 1\n",
    "arrays just over the depth": "a = " + "[" * (MAX_TOML_DEPTH + 1) + "]" * (MAX_TOML_DEPTH + 1),
}


@pytest.mark.parametrize("text", DEEP.values(), ids=list(DEEP))
def test_deep_toml_is_one_error_not_a_recursion_error(text):
    with pytest.raises(ValidationError, match=f"^toml: .*allowed: at most {MAX_TOML_DEPTH} "
                                              "levels"):
        load_toml(text)
    with pytest.raises(ValidationError, match="^toml: "):
        Experiment.from_toml(text + "\n")


def test_toml_at_the_depth_limit_parses():
    text = "a = " + "[" * MAX_TOML_DEPTH + "]" * MAX_TOML_DEPTH
    assert load_toml(text)["a"] is not None


@pytest.mark.parametrize("text", DEEP.values(), ids=list(DEEP))
def test_a_deep_spec_file_is_one_line_exit_2(tmp_path, capsys, text):
    spec = tmp_path / "deep.toml"
    spec.write_text(text)
    code = main(["run", "--spec", str(spec), "--out", str(tmp_path / "o")])
    _one_line_error(capsys, code, "toml:", "deep.toml")
    assert not (tmp_path / "o").exists()


def test_a_deep_grid_value_is_one_error():
    with pytest.raises(ValidationError, match="^horizon: .*nests too deep"):
        grid._scalar("horizon", "[" * 2000 + "]" * 2000)


# ----------------------------------------------------------------- caps and run options
def test_a_spec_file_cannot_lift_the_caps(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("GMPC_NO_LIMITS", raising=False)
    spec = tmp_path / "s.toml"
    spec.write_text('formulation = "gmpc"\n\n[run]\nno_limits = true\nsteps = 1000000000\n')
    code = main(["run", "--spec", str(spec), "--out", str(tmp_path / "o")])
    _one_line_error(capsys, code, f"run.no_limits (--spec {spec})", "--no-limits")
    assert not budget.limits_lifted() and not (tmp_path / "o").exists()


def test_the_command_line_flag_lifts_the_caps_and_is_not_written(tmp_path, capsys,
                                                                 monkeypatch):
    monkeypatch.delenv("GMPC_NO_LIMITS", raising=False)
    code = main(["run", "--formulation", "fbc", "--steps", "5", "--no-limits", "--out",
                 str(tmp_path / "o")])
    assert code == 0, capsys.readouterr().err
    assert budget.limits_lifted()
    text = (tmp_path / "o" / "spec.toml").read_text()
    assert "no_limits" not in text
    # the run folder's spec.toml repeats the run (no refused key in it)
    monkeypatch.delenv("GMPC_NO_LIMITS")
    code = main(["run", "--spec", str(tmp_path / "o" / "spec.toml"), "--out",
                 str(tmp_path / "again")])
    assert code == 0, capsys.readouterr().err


@pytest.mark.parametrize("argv, needles", [
    (["--dt", "1e300"], ["--dt: 1e+300 s is outside the allowed range", f"{DT_RANGE[1]:g}] s"]),
    (["--dt", "1e-300"], ["--dt: 1e-300 s is outside the allowed range", f"[{DT_RANGE[0]:g}"]),
    (["--x0", "1e300,0,0"], ["--x0: ", "outside the allowed range", "+-1e+06"]),
    (["--ref-start", "0,-1e300,0"], ["--ref-start: ", "outside the allowed range"]),
    (["--mu", "1e300"], ["--mu: ", "outside the allowed range"]),
    (["--reference", "from_inputs", "--inputs", "0.1,1e300"], ["--inputs: ", "outside"]),
])
def test_out_of_range_periods_and_coordinates_are_refused(tmp_path, capsys, argv, needles):
    code = main(["run", *argv, "--out", str(tmp_path / "o")])
    _one_line_error(capsys, code, *needles)
    assert not (tmp_path / "o").exists()


def test_a_spec_file_dt_out_of_range_is_refused(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text("dt = 1e300\n")
    code = main(["run", "--spec", str(spec), "--out", str(tmp_path / "o")])
    _one_line_error(capsys, code, f"dt (--spec {spec}): 1e+300 s is outside the allowed range")


def test_a_reference_file_spacing_out_of_range_is_refused(tmp_path, capsys):
    df = reference_frame(REF).assign(t=lambda d: d["t"] * 1000)  # milliseconds read as s
    df.to_csv(tmp_path / "ms.csv", index=False, float_format="%.17g")
    code = main(["run", "--reference", f"file:{tmp_path / 'ms.csv'}", "--out",
                 str(tmp_path / "o")])
    _one_line_error(capsys, code, "--reference (the spacing of its t): 20.0 s is outside")


@pytest.mark.parametrize("key", [1, None, 2.5, ("Q",)])
def test_a_non_string_spec_key_is_a_validation_error(key):
    with pytest.raises(ValidationError, match=r"^spec: keys are field names \(strings\), got "
                                              r".*; valid: formulation, "):
        Spec.from_dict({"formulation": "gmpc", key: 1})
