"""``gmpc run``: spec files, every reference kind, reference files, bounds, progress, help."""

from __future__ import annotations

import io
import json
import re

import numpy as np
import pandas as pd
import pytest

from gmpc import RunRecord, Spec
from gmpc.cli import REFERENCE_KINDS, _parser, main
from gmpc.horizons import load_predictions
from gmpc.reference_files import write_reference
from gmpc.references import butterfly, circle

TIMES = ("controller_time_s", "solver_time_s")


def run(tmp_path, name, *argv):
    out = tmp_path / name
    assert main(["run", *argv, "--out", str(out)]) == 0
    return out


def error(capsys, *argv):
    """Run, expect status 2 and return the one stderr line."""
    capsys.readouterr()
    assert main(["run", *argv]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("gmpc: error: ")
    return lines[0]


def csv_without_times(path):
    df = pd.read_csv(path / "steps.csv", dtype=str, keep_default_na=False)
    return df.drop(columns=list(TIMES)).to_csv(index=False)


# ------------------------------------------------------------------ spec file round trip
def test_run_from_its_written_spec_is_the_same_run(tmp_path, capsys):
    a = run(tmp_path, "a", "--steps", "60", "--R", "0.5", "--horizon", "8",
            "--x0", "-0.05,-0.05,0.1", "--record-predictions")
    spec = Spec.from_toml(a / "spec.toml")
    assert spec == Spec(R=0.5, horizon=8, record_predictions=True).resolved()
    assert spec == Spec.from_dict(RunRecord.load(a).meta["spec"])  # the spec the run used
    b = run(tmp_path, "b", "--spec", str(a / "spec.toml"))
    # every column but the wall-clock times is bit-identical, and so are the predictions
    assert csv_without_times(a) == csv_without_times(b)
    assert (a / "predictions.npz").read_bytes() == (b / "predictions.npz").read_bytes()
    assert (a / "spec.toml").read_text() == (b / "spec.toml").read_text()
    ra, rb = RunRecord.load(a), RunRecord.load(b)
    assert ra.pose.tobytes() == rb.pose.tobytes() and ra.steps == 60
    np.testing.assert_allclose(ra.pose[0], [-0.05, -0.05, 0.1], rtol=0, atol=1e-15)


def test_command_line_overrides_the_spec_file_and_defaults_do_not(tmp_path, capsys):
    a = run(tmp_path, "a", "--steps", "30", "--R", "0.5", "--horizon", "8")
    c = run(tmp_path, "c", "--spec", str(a / "spec.toml"), "--horizon", "5", "--steps", "20")
    s = Spec.from_toml(c / "spec.toml")
    assert s.horizon == 5 and s.R == (0.5, 0.5)  # the given option, the file's other fields
    assert json.loads((c / "summary.json").read_text())["steps"] == 20
    # --preset overrides the file's fields it sets; other options override the preset
    p = run(tmp_path, "p", "--spec", str(a / "spec.toml"), "--preset", "official",
            "--horizon", "6")
    s = Spec.from_toml(p / "spec.toml")
    assert s.solver == "qpoases" and s.R == (0.3, 0.3) and s.horizon == 6


def test_a_hand_written_spec_file(tmp_path, capsys):
    f = tmp_path / "my.toml"
    f.write_text('formulation = "nmpc_euler"\nhorizon = 6\nu_max = [0.2, 2.0]\n'
                 '[run]\nreference = "butterfly"\nsteps = 25\n')
    out = run(tmp_path, "r", "--spec", str(f))
    meta = json.loads((out / "meta.json").read_text())
    assert meta["reference"] == "butterfly" and meta["spec"]["horizon"] == 6
    assert meta["spec"]["u_max"] == [0.2, 2.0] and meta["spec"]["u_min"] == [-0.22, -2.84]
    assert len(pd.read_csv(out / "steps.csv")) == 25


def test_feedback_law_spec_file_round_trip(tmp_path, capsys):
    a = run(tmp_path, "a", "--formulation", "fbc", "--reference", "butterfly", "--steps", "30",
            "--record-predictions")
    text = (a / "spec.toml").read_text()
    assert 'formulation = "fbc"' in text and "horizon" not in text
    b = run(tmp_path, "b", "--spec", str(a / "spec.toml"))
    assert csv_without_times(a) == csv_without_times(b)
    assert np.isnan(load_predictions(b).x_pred).all()


@pytest.mark.parametrize("content, text", [
    ('horizn = 5\n', "horizn: unknown spec key; valid: .* Did you mean 'horizon'"),
    ('[run]\nstepz = 5\n', r"run.stepz .*unknown 'stepz'.* Did you mean 'steps'"),
    ('[run]\nsteps = "5"\n', "run.steps: "),
    ('[run]\nx0 = [0, 0]\n', r"run.x0: expected a pose \[x, y, theta\]"),
    ('horizon = 0\n', "horizon"),
    ('formulation = "fbc"\nhorizon = 5\n', r"horizon \(--spec .*\): 'fbc' is a feedback law"),
    ('horizon = [\n', "toml: cannot parse"),
])
def test_bad_spec_files_name_the_key(tmp_path, capsys, content, text):
    f = tmp_path / "s.toml"
    f.write_text(content)
    line = error(capsys, "--spec", str(f), "--out", str(tmp_path / "x"))
    assert re.search(text, line), line
    assert not (tmp_path / "x").exists()


# ------------------------------------------------------------------ reference kinds
def test_every_reference_kind_runs_with_its_parameters(tmp_path, capsys):
    assert set(REFERENCE_KINDS) == {"circle", "butterfly", "pose_regulation", "from_inputs"}
    c = run(tmp_path, "c", "--reference", "circle", "--mu", "0.1", "--omega", "-0.4",
            "--ref-start", "1,2,0.5", "--steps", "20")
    df = pd.read_csv(c / "steps.csv")
    np.testing.assert_array_equal(df[["mu_ref", "omega_ref"]].iloc[0], [0.1, -0.4])
    np.testing.assert_allclose(df[["x", "y", "theta"]].iloc[0], [1, 2, 0.5])  # x0 = ref start
    b = run(tmp_path, "b", "--reference", "butterfly", "--robot", "scout_mini", "--period",
            "40", "--formulation", "fbc")
    meta = json.loads((b / "meta.json").read_text())
    assert meta["reference_params"]["scale"] == 1.8  # the paper's Scout mini butterfly
    assert meta["reference_params"]["steps"] == round(40 / meta["dt"])  # one period
    p = run(tmp_path, "p", "--reference", "pose_regulation", "--goal", "0.2,0.1,0",
            "--x0", "0,0,0", "--steps", "30")
    df = pd.read_csv(p / "steps.csv")
    assert (df["x_ref"] == 0.2).all() and (df["mu_ref"] == 0).all() and df["x"].iloc[-1] > 0
    i = run(tmp_path, "i", "--reference", "from_inputs", "--inputs", "0.1,0.5;0.1,-0.5",
            "--steps", "40")
    df = pd.read_csv(i / "steps.csv")
    np.testing.assert_array_equal(df["omega_ref"], [0.5] * 20 + [-0.5] * 20)
    again = run(tmp_path, "i2", "--spec", str(i / "spec.toml"))
    assert csv_without_times(i) == csv_without_times(again)


@pytest.mark.parametrize("argv, text", [
    (["--scale", "2"], "--scale: the reference 'circle' does not take it; its parameters: "
                       "--mu, --omega, --ref-start"),
    (["--reference", "butterfly", "--goal", "0,0,0"], "--goal: the reference 'butterfly'"),
    (["--reference", "spiral"], "--reference: unknown 'spiral'; valid: butterfly, circle, "
                                "file:PATH, from_inputs, pose_regulation"),
    (["--reference", "from_inputs"], "--inputs: the reference 'from_inputs' needs"),
    (["--reference", "from_inputs", "--inputs", "0.1;0.2"], "--inputs: expected 2"),
    (["--goal", "1,2"], "--goal: expected 3 comma-separated numbers"),
    (["--official-feedforward"], "--official-feedforward: the reference 'circle'"),
    (["--mu", "nan"], "mu: must be finite"),
])
def test_bad_reference_options_name_the_option(tmp_path, capsys, argv, text):
    line = error(capsys, *argv, "--steps", "5", "--out", str(tmp_path / "x"))
    assert text in line, line


# ------------------------------------------------------------------ reference files
@pytest.mark.parametrize("columns, suffix", [
    ("poses", "csv"), ("inputs", "csv"),
    pytest.param("poses", "parquet", marks=pytest.mark.extra("parquet")),
    pytest.param("inputs", "parquet", marks=pytest.mark.extra("parquet")),
])
def test_reference_file_runs_like_the_generator(tmp_path, capsys, columns, suffix):
    ref = circle(0.12, 0.3, 0.05, 120, start=(0.2, 0.1, 0.3))
    path = write_reference(ref, tmp_path / f"ref.{suffix}", columns=columns)
    x0 = ["--x0", "0.2,0.1,0.3"] if columns == "inputs" else []
    out = run(tmp_path, "f", "--reference", f"file:{path}", *x0)
    df = pd.read_csv(out / "steps.csv")
    assert len(df) == 120
    np.testing.assert_allclose(df["t"].diff().iloc[1:], 0.05, rtol=1e-12)  # dt from the file
    np.testing.assert_allclose(df[["x_ref", "y_ref", "theta_ref"]], ref.xytheta[:-1],
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(df[["mu_ref", "omega_ref"]], ref.u_d, rtol=0, atol=1e-9)
    gen = run(tmp_path, "g", "--reference", "circle", "--mu", "0.12", "--omega", "0.3",
              "--ref-start", "0.2,0.1,0.3", "--dt", "0.05", "--steps", "120")
    np.testing.assert_allclose(df[["x", "y", "theta", "mu", "omega"]],
                               pd.read_csv(gen / "steps.csv")[["x", "y", "theta", "mu",
                                                               "omega"]], rtol=0, atol=1e-9)
    text = (out / "spec.toml").read_text()
    assert f'reference = "file:{path.resolve()}"' in text and "dt = 0.05" in text
    again = run(tmp_path, "again", "--spec", str(out / "spec.toml"))
    assert csv_without_times(out) == csv_without_times(again)


def test_reference_file_errors_name_the_field(tmp_path, capsys):
    ref = circle(0.12, 0.3, 0.05, 50)
    path = write_reference(ref, tmp_path / "ref.csv")
    out = ["--out", str(tmp_path / "x")]
    assert "--dt: 0.02 s differs from the spacing of column 't'" in error(
        capsys, "--reference", f"file:{path}", "--dt", "0.02", *out)
    assert "--steps: 60 exceeds the file's 50 steps" in error(
        capsys, "--reference", f"file:{path}", "--steps", "60", *out)
    df = pd.read_csv(path)
    df.loc[3, "t"] = 0.2
    df.to_csv(tmp_path / "bad.csv", index=False)
    assert "t: column 't' of" in error(capsys, "--reference", f"file:{tmp_path / 'bad.csv'}",
                                       *out)
    df.drop(columns=["t"]).to_csv(tmp_path / "not.csv", index=False)
    assert "--reference: " in error(capsys, "--reference", f"file:{tmp_path / 'not.csv'}",
                                    *out)
    assert "--reference: " in error(capsys, "--reference", "file:none.csv", *out)
    assert not (tmp_path / "x").exists()


# ------------------------------------------------------------------ bounds
def test_input_bounds(tmp_path, capsys):
    out = run(tmp_path, "u", "--u-min=-0.2,-1", "--u-max", "0.2,1", "--steps", "40",
              "--x0", "-0.1,-0.1,0")
    df = pd.read_csv(out / "steps.csv")
    assert json.loads((out / "meta.json").read_text())["spec"]["u_max"] == [0.2, 1.0]
    assert df["mu_cmd"].abs().max() <= 0.2 + 1e-9 and df["omega_cmd"].abs().max() <= 1 + 1e-9
    assert np.isclose(df["mu_cmd"].abs().max(), 0.2)  # the bound is reached: it binds
    o = ["--steps", "5", "--out", str(tmp_path / "x")]
    assert "--u-min: 0.1,0.0 exceeds --u-max 0.0,1.0" in error(
        capsys, "--u-min", "0.1,0", "--u-max", "0,1", *o)
    assert "--u-max: expected 2 comma-separated numbers" in error(capsys, "--u-max", "1", *o)
    assert "u_min: u_min [0.3, 0.0] exceeds u_max [0.22, 2.84]" in error(
        capsys, "--u-min", "0.3,0", *o)  # against the robot's upper bound
    assert "reference.u_d: step 0 needs" in error(capsys, "--u-max", "0.1,1", *o)
    assert "--u-max: 'fbc' is a feedback law" in error(capsys, "--formulation", "fbc",
                                                       "--u-max", "0.1,1", *o)


# ------------------------------------------------------------------ progress and help
class _Terminal(io.StringIO):
    def isatty(self):
        return True


@pytest.mark.parametrize("tty, flag, shown", [
    (True, [], True), (False, [], False), (True, ["--no-progress"], False),
    (False, ["--progress"], True),
])
def test_progress_by_default_on_a_terminal(tmp_path, monkeypatch, tty, flag, shown):
    out, err = (_Terminal(), _Terminal()) if tty else (io.StringIO(), io.StringIO())
    monkeypatch.setattr("sys.stdout", out)
    monkeypatch.setattr("sys.stderr", err)
    assert main(["run", "--formulation", "fbc", "--steps", "50", *flag,
                 "--out", str(tmp_path / "r")]) == 0
    assert ("0/50 [" in err.getvalue()) is shown  # tqdm drew its bar
    assert "fbc on turtlebot3/circle (50 steps)" in out.getvalue()


def test_every_run_option_shows_its_default_and_valid_values():
    run_parser = next(a for a in _parser()._subparsers._group_actions[0].choices.values()
                      if a.prog.endswith(" run"))
    for action in run_parser._actions:
        if action.dest == "help":
            continue
        text = action.help % {"choices": "", "default": ""} if action.help else ""
        assert "default" in text or "required" in text, action.option_strings
    text = run_parser.format_help()
    for word in ("from_inputs", "pose_regulation", "file:PATH", "valid: casadi, cvxpy",
                 "turtlebot3 0.22,2.84", "1.8 on a skid"):
        assert word in " ".join(text.split()), word


def test_list_prints_every_reference_kind_with_parameters(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "references: circle, butterfly, pose_regulation, from_inputs, file:PATH" in out
    assert "--mu (0.15)" in out and "--inputs (required)" in out and "--goal (0,0,0)" in out


def test_butterfly_file_poses_give_the_feedforward(tmp_path, capsys):
    """A non-constant reference: the log of consecutive poses is the generator's input."""
    ref = butterfly(0.2, 0.02, 300)
    path = write_reference(ref, tmp_path / "b.csv")
    out = run(tmp_path, "b", "--reference", f"file:{path}", "--formulation", "fbc")
    df = pd.read_csv(out / "steps.csv")
    np.testing.assert_allclose(df[["mu_ref", "omega_ref"]], ref.u_d, rtol=0, atol=1e-9)


def test_relative_reference_file_in_a_spec_file_is_next_to_it(tmp_path, capsys, monkeypatch):
    sub = tmp_path / "sub"
    sub.mkdir()
    write_reference(circle(0.1, 0.2, 0.02, 30), sub / "ref.csv")
    (sub / "s.toml").write_text('formulation = "fbc"\n[run]\nreference = "file:ref.csv"\n')
    monkeypatch.chdir(tmp_path)
    out = run(tmp_path, "r", "--spec", "sub/s.toml")
    assert len(pd.read_csv(out / "steps.csv")) == 30
    assert f'reference = "file:{sub / "ref.csv"}"' in (out / "spec.toml").read_text()
