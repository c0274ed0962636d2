"""Sweeps: grid parsing (lists, ranges, joint axes), expansion, ``gmpc sweep``."""

import math

import pytest

from analysis import sweep
from analysis.experiment import Experiment
from analysis.tables import read_table
from gmpc.cli import main as gmpc_main
from gmpc.errors import ValidationError

BASE = {
    "name": "base",
    "seeds": 2,
    "reference": {"kind": "circle", "mu": 0.15, "omega": 0.2, "duration": 0.8},
    "start": {"pose": [-0.05, -0.05, 0.0]},
    "controllers": [{"label": "GMPC", "controller": "gmpc", "solver": "daqp"},
                    {"label": "NMPC", "controller": "nmpc_euler"},
                    {"label": "FBC", "controller": "fbc"}],
}


@pytest.mark.parametrize(("text", "values"), [
    ("5,10,20", [5, 10, 20]),
    ("5:20:5", [5, 10, 15, 20]),
    ("0.1:0.3:0.1", [0.1, 0.2, 0.3]),
    ("20:5:-5", [20, 15, 10, 5]),
    ("linspace(0.01,0.04,4)", [0.01, 0.02, 0.03, 0.04]),
    ("euler,rk4", ["euler", "rk4"]),
    ("true,false", [True, False]),
    ("[1,2,3],[4,5,6]", [[1, 2, 3], [4, 5, 6]]),
    ('"naive-code"', ["naive-code"]),
])
def test_parse_values(text, values):
    got = sweep.parse_values("f", text)
    assert got == pytest.approx(values) if isinstance(values[0], float) else got == values


def test_axis_values_and_grid_expansion():
    assert sweep.axis_values("horizon", {"range": [5, 15, 5]}) == [5, 10, 15]
    assert sweep.axis_values("dt", {"linspace": [0.02, 0.04, 3]}) == pytest.approx(
        [0.02, 0.03, 0.04])
    grid = {"scheme": ["improved", "naive"], "horizon": [5, 10, 20],
            "bs": [{"backend": "casadi", "solver": "daqp"},
                   {"backend": "cvxpy", "solver": "clarabel"}]}
    points = sweep.expand_grid(grid)
    assert len(points) == 2 * 3 * 2
    assert points[0] == ({"scheme": "improved", "horizon": 5, "backend": "casadi",
                          "solver": "daqp"},
                         {"scheme": "improved", "horizon": 5, "bs": "casadi/daqp"})
    assert points[-1][1] == {"scheme": "naive", "horizon": 20, "bs": "cvxpy/clarabel"}
    assert sweep.expand_grid({}) == [({}, {})]
    assert sweep.number("theta", "-pi/6") == pytest.approx(-math.pi / 6)
    assert sweep.number("x", "2*(1+0.5)**2") == pytest.approx(4.5)


@pytest.mark.parametrize(("grid", "match"), [
    ({"horizn": [5]}, "Did you mean 'horizon'"),
    ({"bs": [{"backend": "casadi", "solvr": "daqp"}]}, "Did you mean 'solver'"),
    ({"horizon": []}, "no values"),
    ({"horizon": {"range": [5, 1, 1]}}, "empty or endless"),
    ({"horizon": {"steps": [1, 2]}}, "range, linspace, values"),
    ({"x": [{"horizon": 5}, 5]}, "mixes"),
])
def test_bad_grids_raise(grid, match):
    with pytest.raises(ValidationError, match=match):
        sweep.expand_grid(grid)


def test_parse_grid_joint_axes_and_errors():
    grid = sweep.parse_grid(["horizon=4:8:4", "backend/solver=casadi/daqp,cvxpy/clarabel"])
    assert grid == {"horizon": [4, 8], "backend_solver": [
        {"backend": "casadi", "solver": "daqp"}, {"backend": "cvxpy", "solver": "clarabel"}]}
    with pytest.raises(ValidationError, match="FIELD=VALUES"):
        sweep.parse_grid(["horizon"])
    with pytest.raises(ValidationError, match="2 parts"):
        sweep.parse_grid(["backend/solver=casadi"])


def test_sweep_experiment_keeps_the_base_and_replaces_the_grid():
    base = Experiment.from_dict(BASE)
    exp = sweep.sweep_experiment(base, {"horizon": [3, 6]}, fixed={"integrator": "rk4"},
                                 seeds=[7], controllers=["GMPC"])
    assert exp.labels == ["GMPC horizon=3", "GMPC horizon=6"]
    assert [t.spec["integrator"] for t in exp.tasks()] == ["rk4", "rk4"]
    assert exp.seeds == (7,) and exp.report.ablation_axes == ("horizon",)
    assert exp.tasks()[0].reference == base.tasks()[0].reference
    default = sweep.sweep_experiment(base, {"horizon": [3, 6]})
    assert len(default.variants) == 4  # GMPC and NMPC swept, the feedback law left out
    with pytest.raises(ValidationError, match="Did you mean 'GMPC'"):
        sweep.sweep_experiment(base, {"horizon": [3]}, controllers=["GMCP"])
    with pytest.raises(ValidationError, match="no MPC controller"):
        sweep.sweep_experiment(base, {"horizon": [3]}, controllers=["FBC"])


def test_gmpc_sweep_cli(tmp_path, capsys):
    toml = tmp_path / "base.toml"
    toml.write_text("""
seeds = 2
[reference]
kind = "circle"
duration = 0.8
[start]
x = { uniform = [-0.1, 0.0] }
[[controllers]]
label = "GMPC"
controller = "gmpc"
solver = "daqp"
""")
    out = tmp_path / "out"
    argv = ["sweep", str(toml), "--out", str(out), "--grid", "horizon=2:6:4",
            "--grid", "scheme=improved,naive", "--set", "integrator=zoh", "--seeds", "1,4",
            "--no-progress"]
    assert gmpc_main(argv) == 0
    text = capsys.readouterr().out
    assert "base-sweep" not in text and "8 runs (8 executed, 0 reused, 0 failed)" in text
    runs = read_table(out / "runs")
    assert len(runs) == 8 and sorted(set(runs["seed"])) == [1, 4]
    assert set(runs["integrator"]) == {"zoh"} and sorted(set(runs["horizon"])) == [2, 6]
    assert (out / "figures" / "ablation.png").is_file()
    # Per (horizon, scheme) the metrics differ: the grid really changed the controller.
    means = runs.groupby(["horizon", "scheme"])["e_p_rmse"].mean()
    assert means.nunique() == 4
    # Resumable: a second call reuses every run.
    assert gmpc_main(argv) == 0
    assert "8 runs (0 executed, 8 reused, 0 failed)" in capsys.readouterr().out
    assert gmpc_main(["sweep", str(toml), "--out", str(out), "--grid", "horizn=2"]) == 2
    assert "Did you mean 'horizon'" in capsys.readouterr().err


def test_scalar_weights_sweep_like_their_diagonal(tmp_path, capsys):
    """``--grid R=0.3,...`` (a scalar is ``0.3 I``) and ``R = 0.3`` in the experiment TOML run
    the same closed loop as the diagonal ``[0.3, 0.3]``; a bad weight is one clear error."""
    assert sweep.parse_grid(["R=0.3,3"]) == {"R": [0.3, 3]}
    toml = tmp_path / "base.toml"
    toml.write_text("""
seeds = 1
[reference]
kind = "circle"
duration = 0.6
[[controllers]]
label = "GMPC"
controller = "gmpc"
solver = "daqp"
R = 0.3
""")
    out = tmp_path / "out"
    argv = ["sweep", str(toml), "--out", str(out), "--grid", "R=0.3,[0.3,0.3],3",
            "--no-progress"]
    assert gmpc_main(argv) == 0
    capsys.readouterr()
    runs = read_table(out / "runs")
    assert len(runs) == 3
    e = runs["e_p_rmse"].to_numpy()
    assert e[0] == e[1] and e[0] != e[2] and e[0] > 0
    bare = tmp_path / "bare"
    assert gmpc_main(["sweep", str(toml), "--out", str(bare), "--grid", "horizon=10",
                      "--no-progress"]) == 0  # the TOML's scalar R = 0.3, not swept
    assert read_table(bare / "runs")["e_p_rmse"].iloc[0] == e[0]
    assert gmpc_main(["sweep", str(toml), "--out", str(tmp_path / "bad"),
                      "--grid", "R=1,-1", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "R" in err and "positive semidefinite" in err
