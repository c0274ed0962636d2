"""SE(2)/SO(2) conventions pinned: axioms, round trips, adjoints, Jacobians, two faces."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gmpc.lie import SE2, se2, so2

SHAPES = [(), (1,), (5,), (2, 3)]
FAST = settings(max_examples=60, deadline=None)


@st.composite
def tangents(draw, regime: str | None = None):
    """Batched tangents: random, near-identity (|θ| < 1e-8) or near-π samples."""
    shape = draw(st.sampled_from(SHAPES))
    regime = regime or draw(st.sampled_from(["random", "near_identity", "near_pi"]))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    v = rng.uniform(-2.0, 2.0, shape + (2,))
    if regime == "random":
        th = rng.uniform(-np.pi + 1e-3, np.pi - 1e-3, shape)
    elif regime == "near_identity":
        th = rng.uniform(-1e-8, 1e-8, shape)
        v = v * rng.choice([1.0, 1e-9], shape + (1,))
    else:
        th = np.sign(rng.uniform(-1, 1, shape)) * (np.pi - rng.uniform(1e-7, 1e-3, shape))
    return np.concatenate([v, th[..., None]], -1)


def fd_jacobian(f, x, eps=1e-6):
    """Central differences of f: R^3 -> R^3 at x (single sample)."""
    J = np.zeros((3, 3))
    for i in range(3):
        d = np.zeros(3)
        d[i] = eps
        J[:, i] = (f(x + d) - f(x - d)) / (2 * eps)
    return J


@FAST
@given(tangents())
def test_log_exp_is_identity(xi):
    np.testing.assert_allclose(se2.log(se2.exp(xi)), xi, atol=1e-9, rtol=0)


@FAST
@given(tangents())
def test_exp_log_is_identity(xi):
    X = se2.exp(xi)
    np.testing.assert_allclose(se2.exp(se2.log(X)), X, atol=1e-9, rtol=0)


@FAST
@given(tangents())
def test_exp_is_a_group_element_and_inverse(xi):
    X = se2.exp(xi)
    R = X[..., :2, :2]
    np.testing.assert_allclose(np.swapaxes(R, -1, -2) @ R, np.broadcast_to(np.eye(2), R.shape),
                               atol=1e-12)
    I = np.broadcast_to(np.eye(3), X.shape)
    np.testing.assert_allclose(se2.compose(X, se2.inverse(X)), I, atol=1e-12)
    np.testing.assert_allclose(se2.inverse(X), np.linalg.inv(X), atol=1e-12)
    np.testing.assert_allclose(se2.exp(-xi), se2.inverse(X), atol=1e-12)


@FAST
@given(tangents(), tangents("random"))
def test_adjoint_identity(xi, eta):
    X = se2.exp(xi)
    eta = np.broadcast_to(eta[(0,) * (eta.ndim - 1)], xi.shape)
    lhs = X @ se2.hat(eta) @ se2.inverse(X)
    rhs = se2.hat(np.einsum("...ij,...j->...i", se2.Ad(X), eta))
    np.testing.assert_allclose(lhs, rhs, atol=1e-12)


@FAST
@given(tangents("random"), tangents("random"))
def test_ad_is_commutator_and_derivative_of_Ad(xi, eta):
    eta = np.broadcast_to(eta[(0,) * (eta.ndim - 1)], xi.shape)
    comm = se2.vee(se2.hat(xi) @ se2.hat(eta) - se2.hat(eta) @ se2.hat(xi))
    np.testing.assert_allclose(np.einsum("...ij,...j->...i", se2.ad(xi), eta), comm, atol=1e-12)
    h = 1e-6
    dAd = (se2.Ad(se2.exp(h * xi)) - se2.Ad(se2.exp(-h * xi))) / (2 * h)
    np.testing.assert_allclose(dAd, se2.ad(xi), atol=1e-8)
    np.testing.assert_allclose(se2.adm(xi), -se2.ad(xi), atol=0)


def test_hat_vee_and_adm_layout():
    xi = np.array([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(se2.hat(xi), [[0, -3, 1], [3, 0, 2], [0, 0, 0]])
    np.testing.assert_array_equal(se2.vee(se2.hat(xi)), xi)
    # the convention: adm(ζ) = [[0, ω, −v_y], [−ω, 0, v_x], [0, 0, 0]]
    np.testing.assert_array_equal(se2.adm(xi), [[0, 3, -2], [-3, 0, 1], [0, 0, 0]])


@pytest.mark.parametrize("regime", ["random", "near_identity", "near_pi"])
def test_jacobians_against_finite_differences(regime):
    rng = np.random.default_rng(7)
    for _ in range(20):
        v = rng.uniform(-2, 2, 2)
        th = {"random": rng.uniform(-3, 3), "near_identity": 1e-9,
              "near_pi": np.pi - 1e-3}[regime]
        xi = np.array([v[0], v[1], th])
        X = se2.exp(xi)
        Xinv = se2.inverse(X)
        fr = fd_jacobian(lambda x, Xi=Xinv: se2.log(Xi @ se2.exp(x)), xi)
        fl = fd_jacobian(lambda x, Xi=Xinv: se2.log(se2.exp(x) @ Xi), xi)
        np.testing.assert_allclose(se2.jr(xi), fr, atol=1e-7)
        np.testing.assert_allclose(se2.jl(xi), fl, atol=1e-7)
        np.testing.assert_allclose(se2.jr_inv(xi) @ se2.jr(xi), np.eye(3), atol=1e-12)
        np.testing.assert_allclose(se2.jl_inv(xi) @ se2.jl(xi), np.eye(3), atol=1e-12)
        # Jl = Ad(Exp ξ) Jr
        np.testing.assert_allclose(se2.jl(xi), se2.Ad(X) @ se2.jr(xi), atol=1e-12)


def test_jacobians_batched_match_single():
    xi = np.random.default_rng(1).uniform(-2, 2, (4, 3))
    for f in (se2.jr, se2.jl, se2.jr_inv, se2.jl_inv, se2.exp, se2.ad, se2.hat):
        batched = f(xi)
        for i in range(4):
            np.testing.assert_allclose(batched[i], f(xi[i]), atol=0)


_SYMS = {
    "exp": (se2.exp, "t"),
    "log": (se2.log, "m"),
    "Ad": (se2.Ad, "m"),
    "ad": (se2.ad, "t"),
    "jr": (se2.jr, "t"),
    "jl": (se2.jl, "t"),
    "jr_inv": (se2.jr_inv, "t"),
    "jl_inv": (se2.jl_inv, "t"),
    "inverse": (se2.inverse, "m"),
    "hat": (se2.hat, "t"),
}


@pytest.mark.parametrize("name", list(_SYMS))
@pytest.mark.parametrize("kind", ["SX", "MX"])
def test_casadi_face_equals_numpy(name, kind):
    f, arg = _SYMS[name]
    sym = getattr(ca, kind).sym("x", 3)
    x_in = se2.exp(sym) if arg == "m" else sym
    F = ca.Function("f", [sym], [f(x_in)])
    rng = np.random.default_rng(3)
    samples = [rng.uniform(-2, 2, 3) for _ in range(10)]
    samples += [np.array([0.3, -0.2, 1e-9]), np.array([0.1, 0.2, 0.0]),
                np.array([0.5, 0.5, np.pi - 1e-6])]
    for xi in samples:
        np_in = se2.exp(xi) if arg == "m" else xi
        got = np.array(F(xi)).reshape(np.shape(f(np_in)))
        np.testing.assert_allclose(got, f(np_in), atol=1e-12, rtol=0)
        dm = f(ca.DM(np_in))
        np.testing.assert_allclose(np.array(dm).reshape(got.shape), got, atol=1e-12)


def test_casadi_gradient_of_log_finite_at_identity():
    x = ca.SX.sym("x", 3)
    y = se2.log(se2.exp(x))
    J = ca.Function("J", [x], [ca.jacobian(y, x)])
    H = ca.Function("H", [x], [ca.hessian(ca.sumsqr(y), x)[0]])
    for th in (0.0, 1e-12, -1e-9):
        Jv = np.array(J([0.1, -0.2, th]))
        assert np.all(np.isfinite(Jv))
        np.testing.assert_allclose(Jv, np.eye(3), atol=1e-9)
        assert np.all(np.isfinite(np.array(H([0.0, 0.0, th]))))
    # gradient of log with respect to a matrix argument at the identity
    M = ca.SX.sym("M", 3, 3)
    g = ca.Function("g", [M], [ca.jacobian(se2.log(M), ca.vec(M))])
    assert np.all(np.isfinite(np.array(g(np.eye(3)))))


def test_so2():
    th = np.array([0.0, 0.5, -3.0, np.pi])
    R = so2.exp(th)
    np.testing.assert_allclose(so2.log(R), th, atol=1e-15)
    np.testing.assert_allclose(R[1], [[np.cos(0.5), -np.sin(0.5)], [np.sin(0.5), np.cos(0.5)]])
    np.testing.assert_allclose(so2.wrap([3 * np.pi, -np.pi, 0.1]), [np.pi, np.pi, 0.1])
    np.testing.assert_allclose(so2.distance(np.pi - 0.1, -np.pi + 0.1), 0.2, atol=1e-12)
    np.testing.assert_allclose(so2.vee(so2.hat(th)), th)


def test_se2_value_type():
    X = SE2.from_xytheta(1.0, 2.0, 0.5)
    Y = SE2.exp(np.array([0.3, 0.1, -0.4]))
    np.testing.assert_allclose((X @ Y).matrix, X.matrix @ Y.matrix)
    np.testing.assert_allclose((X @ X.inverse()).matrix, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(X.xytheta(), [1.0, 2.0, 0.5])
    np.testing.assert_allclose(X.apply(np.array([1.0, 0.0])),
                               [1 + np.cos(0.5), 2 + np.sin(0.5)])
    np.testing.assert_allclose(SE2.exp(Y.log()).matrix, Y.matrix, atol=1e-15)
    with pytest.raises(ValueError, match="NaN"):
        SE2(np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match=r"\(\.\.\., 3, 3\)"):
        SE2(np.eye(2))


def test_wrong_shapes_raise():
    with pytest.raises(ValueError, match="tangent"):
        se2.exp(np.zeros(2))
    with pytest.raises(ValueError, match="matrix"):
        se2.log(np.zeros((2, 2)))
