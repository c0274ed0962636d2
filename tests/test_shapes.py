"""One shape convention, decided by the argument's role: batches of every size, 3 included.

Every public function of :mod:`gmpc.lie`, :mod:`gmpc.references` and :mod:`gmpc.metrics`
is run on hypothesis batches of 0-7 elements (and a 2-D batch) and compared with the same
function applied element by element. A batch of three tangents ``(3, 3)`` used to be read as
one matrix; these tests pin that it is three tangents.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gmpc import MPC, KinematicPlant, Spec, closed_loop, metrics, references
from gmpc.cli import main
from gmpc.errors import ValidationError
from gmpc.lie import SE2, se2, so2
from gmpc.record import RunRecord

FAST = settings(max_examples=40, deadline=None)

#: (function, role of each argument, unbatched output shape)
SE2_FUNCS = {
    "hat": (se2.hat, ("t",), (3, 3)),
    "vee": (se2.vee, ("w",), (3,)),
    "exp": (se2.exp, ("t",), (3, 3)),
    "log": (se2.log, ("m",), (3,)),
    "Ad": (se2.Ad, ("m",), (3, 3)),
    "ad": (se2.ad, ("t",), (3, 3)),
    "adm": (se2.adm, ("t",), (3, 3)),
    "inverse": (se2.inverse, ("m",), (3, 3)),
    "compose": (se2.compose, ("m", "m"), (3, 3)),
    "jr": (se2.jr, ("t",), (3, 3)),
    "jl": (se2.jl, ("t",), (3, 3)),
    "jr_inv": (se2.jr_inv, ("t",), (3, 3)),
    "jl_inv": (se2.jl_inv, ("t",), (3, 3)),
    "from_xytheta": (se2.from_xytheta, ("t",), (3, 3)),
    "to_xytheta": (se2.to_xytheta, ("m",), (3,)),
}
SO2_FUNCS = {
    "exp": (so2.exp, ("a",), (2, 2)),
    "hat": (so2.hat, ("a",), (2, 2)),
    "vee": (so2.vee, ("r",), ()),
    "log": (so2.log, ("r",), ()),
    "log_of_se2": (so2.log, ("m",), ()),
    "wrap": (so2.wrap, ("a",), ()),
    "distance": (so2.distance, ("a", "a"), ()),
}


def _batch_shapes() -> st.SearchStrategy[tuple[int, ...]]:
    n = st.integers(0, 7)
    return st.one_of(n.map(lambda k: (k,)), st.tuples(st.integers(1, 3), n))


def _sample(role: str, batch: tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
    xi = rng.uniform(-3.0, 3.0, batch + (3,))
    if role == "t":
        return xi
    if role == "m":
        return se2.exp(xi)
    if role == "w":
        return se2.hat(xi)
    if role == "a":
        return xi[..., 2]
    if role == "r":
        return so2.exp(xi[..., 2])
    raise AssertionError(role)


def _check_per_element(f, roles, out_shape, batch, seed):
    rng = np.random.default_rng(seed)
    args = [_sample(r, batch, rng) for r in roles]
    got = np.asarray(f(*args))
    assert got.shape == batch + out_shape
    for idx in np.ndindex(*batch):
        one = np.asarray(f(*[a[idx] for a in args]))
        assert one.shape == out_shape
        np.testing.assert_allclose(got[idx], one, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", list(SE2_FUNCS))
@FAST
@given(batch=_batch_shapes(), seed=st.integers(0, 2**31 - 1))
def test_se2_batches_match_per_element(name, batch, seed):
    _check_per_element(*SE2_FUNCS[name], batch, seed)


@pytest.mark.parametrize("name", list(SO2_FUNCS))
@FAST
@given(batch=_batch_shapes(), seed=st.integers(0, 2**31 - 1))
def test_so2_batches_match_per_element(name, batch, seed):
    _check_per_element(*SO2_FUNCS[name], batch, seed)


def test_three_tangents_are_three_tangents_not_one_matrix():
    xi = np.array([[0.1, 0.0, 0.2], [0.3, -0.1, 1.0], [0.0, 0.2, -2.0]])
    X = se2.exp(xi)
    assert X.shape == (3, 3, 3)
    np.testing.assert_allclose(X[1], se2.exp(xi[1]), atol=0)
    np.testing.assert_allclose(X[1][:2, 2], [0.3 * np.sin(1.0) - (-0.1) * (1 - np.cos(1.0)),
                                             0.3 * (1 - np.cos(1.0)) + (-0.1) * np.sin(1.0)],
                               atol=1e-15)
    # a (3, 3) given to a matrix parameter is one matrix
    assert se2.log(se2.exp(xi[1])).shape == (3,)
    # angles (2, 2) are four angles, a (2, 2) rotation is one rotation
    th = np.array([[0.1, 0.2], [0.3, 0.4]])
    assert so2.exp(th).shape == (2, 2, 2, 2)
    assert np.shape(so2.log(so2.exp(0.3))) == ()
    np.testing.assert_allclose(so2.log(so2.exp(th)), th, atol=1e-15)


@FAST
@given(n=st.integers(0, 7), seed=st.integers(0, 2**31 - 1))
def test_identity_and_value_type_batches(n, seed):
    assert se2.identity((n,)).shape == (n, 3, 3)
    xi = np.random.default_rng(seed).uniform(-2, 2, (n, 3))
    X = SE2.exp(xi)
    assert X.matrix.shape == (n, 3, 3)
    assert X.log().shape == X.xytheta().shape == (n, 3)
    assert X.adjoint().shape == (n, 3, 3)
    assert (X @ X.inverse()).matrix.shape == (n, 3, 3)
    for i in range(n):
        np.testing.assert_allclose(X.log()[i], SE2.exp(xi[i]).log(), atol=1e-12)
        np.testing.assert_allclose(X.xytheta()[i], SE2.exp(xi[i]).xytheta(), atol=1e-12)
    Y = SE2.from_xytheta(xi[:, 0], xi[:, 1], xi[:, 2])
    np.testing.assert_allclose(Y.matrix, se2.from_xytheta(xi), atol=0)


# -------------------------------------------------------------------------------- metrics
@FAST
@given(batch=_batch_shapes(), seed=st.integers(0, 2**31 - 1))
def test_pose_metrics_match_per_element(batch, seed):
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(-3, 3, batch + (3,)), rng.uniform(-3, 3, batch + (3,))
    ep, eR = metrics.position_error(a, b), metrics.heading_error(a, b)
    assert ep.shape == eR.shape == batch
    for idx in np.ndindex(*batch):
        assert ep[idx] == pytest.approx(np.hypot(*(a[idx][:2] - b[idx][:2])), abs=1e-15)
        d = abs(a[idx][2] - b[idx][2]) % (2 * np.pi)
        assert eR[idx] == pytest.approx(min(d, 2 * np.pi - d), abs=1e-12)
        assert metrics.position_error(a[idx], b[idx]) == ep[idx]
    # one reference row broadcasts against the batch
    row = np.array([0.5, -0.5, 3.0])
    np.testing.assert_array_equal(metrics.position_error(a, row),
                                  metrics.position_error(a, np.broadcast_to(row, a.shape)))


SERIES = {
    "rmse": lambda e: metrics.rmse(e),
    "steady_state": lambda e: metrics.steady_state(e, dt=0.5, last=1.0),
    "max_error": lambda e: metrics.max_error(e),
    "time_to_converge": lambda e: metrics.time_to_converge(e, dt=0.5, threshold=0.5),
    "control_effort": lambda e: metrics.control_effort(e, dt=0.5),
    "total_variation": lambda e: metrics.total_variation(e),
}


@pytest.mark.parametrize("name", list(SERIES))
@FAST
@given(runs=st.integers(0, 7), steps=st.integers(1, 7), seed=st.integers(0, 2**31 - 1))
def test_series_metrics_match_per_run(name, runs, steps, seed):
    f = SERIES[name]
    e = np.random.default_rng(seed).uniform(0, 1, (runs, steps))
    got = f(e)
    assert got.shape == (runs,)
    for i in range(runs):
        np.testing.assert_allclose(got[i], f(e[i]), rtol=0, atol=1e-15)


def test_metrics_reject_what_is_not_a_row():
    with pytest.raises(ValidationError, match=r"^pose: expected \(x, y, θ\) rows"):
        metrics.position_error(np.zeros((4, 2)), np.zeros((4, 3)))
    with pytest.raises(ValidationError, match="^pose_ref: shape"):
        metrics.heading_error(np.zeros((4, 3)), np.zeros((5, 3)))
    with pytest.raises(ValidationError, match="^e: needs at least one sample"):
        metrics.rmse(np.zeros((3, 0)))


# ----------------------------------------------------------------------------- references
@pytest.mark.parametrize("steps", range(1, 8))
def test_references_of_every_length(steps):
    ref = references.circle(mu=0.15, omega=0.2, dt=0.02, steps=steps)
    assert ref.poses.shape == (steps + 1, 3, 3) and ref.xytheta.shape == (steps + 1, 3)
    for k in range(steps):
        np.testing.assert_allclose(
            ref.poses[k + 1], ref.poses[k] @ se2.exp(np.array([0.15, 0.0, 0.2]) * 0.02),
            atol=1e-15)
    assert ref.twists.shape == (steps, 3)
    bf = references.butterfly(steps=steps)
    assert bf.poses.shape == (steps + 1, 3, 3)
    pr = references.pose_regulation((1.0, 2.0, 0.5), steps=steps)
    np.testing.assert_allclose(pr.xytheta, np.tile([1.0, 2.0, 0.5], (steps + 1, 1)), atol=1e-15)
    X, u = ref.window(0, 3)
    assert X.shape == (4, 3, 3) and u.shape == (3, 2)


# ---------------------------------------------------------------------------- closed loop
def test_three_step_closed_loop_records_three_errors(tmp_path):
    ref = references.circle(mu=0.15, omega=0.2, dt=0.02, steps=3)
    spec = Spec(formulation="gmpc", scheme="improved", horizon=3)
    rec = closed_loop(MPC(spec, ref), KinematicPlant("turtlebot3"), ref, start=(0.3, 0.2, 0.1))
    assert rec.e_p.shape == rec.e_R.shape == (3,)
    np.testing.assert_allclose(rec.e_p, np.hypot(*(rec.pose[:, :2] - rec.pose_ref[:, :2]).T),
                               rtol=0, atol=1e-15)
    assert rec.e_p[0] == pytest.approx(np.hypot(0.3, 0.2), abs=1e-15)
    s = rec.summary()
    assert s["e_p_max"] == pytest.approx(rec.e_p.max()) and s["steps"] == 3
    back = RunRecord.load(rec.save(tmp_path / "r"))
    np.testing.assert_array_equal(back.e_p, rec.e_p)


def test_cli_run_of_three_steps(tmp_path, capsys):
    out = tmp_path / "run3"
    assert main(["run", "--formulation", "gmpc", "--steps", "3", "--horizon", "3",
                 "--x0", "0.1,0,0", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["steps"] == 3
    assert s["e_p_max"] == pytest.approx(0.1, abs=1e-12)  # the start error is the largest
