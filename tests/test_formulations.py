"""The symbolic formulations: linearizations, discretizations, exactness, convexity."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import problems
from gmpc.lie import se2
from gmpc.spec import Spec
from problems.gmpc import a_matrix

ZETA = np.array([0.15, 0.0, 0.2])  # unicycle reference twist
U_D = np.array([0.15, 0.2])
P = np.concatenate([ZETA, U_D])


def jacobians(formulation: str, dt: float, **kw):
    spec = Spec(formulation=formulation, dt=dt, **kw).resolved()
    m = problems.get(formulation).model(spec)
    z = ca.vertcat(m.x, m.u)
    J = ca.Function("J", [m.x, m.u, m.p], [ca.jacobian(m.f, m.x), ca.jacobian(m.f, m.u)])
    A, B = J(np.zeros(3), U_D, P)
    return np.array(A), np.array(B), m, z


def test_lie_nmpc_jacobian_is_improved_gmpc_to_second_order():
    errs_imp, errs_naive = [], []
    for dt in (0.02, 0.01, 0.005):
        A_lie, B_lie, _, _ = jacobians("nmpc_lie", dt)
        A_imp, B_imp, _, _ = jacobians("gmpc", dt, scheme="improved")
        A_nai, _, _, _ = jacobians("gmpc", dt, scheme="naive")
        errs_imp.append(max(np.abs(A_lie - A_imp).max(), np.abs(B_lie - B_imp).max()))
        errs_naive.append(np.abs(A_lie - A_nai).max())
    errs_imp, errs_naive = np.array(errs_imp), np.array(errs_naive)
    # improved: O(dt^2) — halving dt divides the error by ~4
    np.testing.assert_allclose(errs_imp[:-1] / errs_imp[1:], 4.0, rtol=0.05)
    assert errs_imp[0] < 0.02**2
    # naive: O(dt) — halving dt only halves the error, and it is much larger
    np.testing.assert_allclose(errs_naive[:-1] / errs_naive[1:], 2.0, rtol=0.05)
    assert np.all(errs_naive > 10 * errs_imp)


def test_continuous_A_matrices_per_scheme():
    z = np.array([0.3, -0.1, 0.7])
    np.testing.assert_allclose(a_matrix(z, "improved"), [[0, 0.7, 0.1], [-0.7, 0, 0.3], [0, 0, 0]])
    np.testing.assert_allclose(a_matrix(z, "naive"), [[0, 0.7, 0], [-0.7, 0, 0], [0, 0, 0]])
    np.testing.assert_allclose(a_matrix(z, "naive-code"),
                               [[0, 0.7, -0.3], [-0.7, 0, 0.1], [0, 0, 0]])


def test_naive_is_the_frobenius_projection_of_minus_zeta_hat_psi_hat():
    rng = np.random.default_rng(0)
    basis = [se2.hat(e) for e in np.eye(3)]
    gram = np.array([[np.sum(a * b) for b in basis] for a in basis])
    for _ in range(10):
        z, psi = rng.normal(size=3), rng.normal(size=3)
        M = -se2.hat(z) @ se2.hat(psi)
        coeff = np.linalg.solve(gram, [np.sum(M * b) for b in basis])
        np.testing.assert_allclose(coeff, a_matrix(z, "naive") @ psi, atol=1e-12)


def test_zoh_is_the_closed_form_exponential():
    dt = 0.02
    spec = Spec(integrator="zoh", dt=dt).resolved()
    m = problems.get("gmpc").model(spec)
    F = ca.Function("f", [m.x, m.u, m.p], [m.f])
    rng = np.random.default_rng(1)
    for _ in range(5):
        psi, u = rng.normal(size=3) * 0.1, rng.normal(size=2)
        z = np.concatenate([rng.normal(size=2), [rng.normal()]])
        p = np.concatenate([z, u])
        expect = se2.Ad(se2.exp(-z * dt)) @ psi + dt * se2.jr(z * dt) @ (
            np.array([u[0], 0.0, u[1]]) - z)
        np.testing.assert_allclose(np.array(F(psi, u, p)).ravel(), expect, atol=1e-13)
        rk4 = problems.get("gmpc").model(Spec(integrator="rk4", dt=dt).resolved())
        Frk = ca.Function("f", [rk4.x, rk4.u, rk4.p], [rk4.f])
        np.testing.assert_allclose(np.array(Frk(psi, u, p)).ravel(), expect, atol=1e-9)


def test_lie_nmpc_dynamics_are_exact():
    dt = 0.02
    m = problems.get("nmpc_lie").model(Spec(formulation="nmpc_lie", dt=dt).resolved())
    F = ca.Function("f", [m.x, m.u, m.p], [m.f])
    rng = np.random.default_rng(2)
    Xd, X = se2.exp(rng.normal(size=3)), se2.exp(rng.normal(size=3))
    for _ in range(10):
        u, ud = rng.normal(size=2), rng.normal(size=2)
        zd = np.array([ud[0], 0.0, ud[1]])
        psi = se2.log(se2.inverse(Xd) @ X)
        Xd, X = Xd @ se2.exp(zd * dt), X @ se2.exp(np.array([u[0], 0, u[1]]) * dt)
        got = np.array(F(psi, u, np.concatenate([zd, ud]))).ravel()
        np.testing.assert_allclose(got, se2.log(se2.inverse(Xd) @ X), atol=1e-12)


def test_euler_nmpc_angle_error_variants_and_singularity():
    q = np.array([0.0, 0.0, np.pi - 0.05])
    p = np.array([0.0, 0.0, -np.pi + 0.05, 0.1, 0.0])  # 0.1 rad apart across ±π
    out = {}
    for scheme in ("raw", "wrapped", "1-cos"):
        m = problems.get("nmpc_euler").model(Spec(formulation="nmpc_euler", scheme=scheme)
                                             .resolved())
        out[scheme] = float(ca.Function("r", [m.x, m.p], [m.r_x])(q, p)[2])
    assert out["raw"] == pytest.approx(2 * np.pi - 0.1)  # the 2π jump
    assert out["wrapped"] == pytest.approx(-0.1)
    assert out["1-cos"] == pytest.approx(2 * np.sin((2 * np.pi - 0.1) / 2))
    assert out["1-cos"] ** 2 == pytest.approx(2 * (1 - np.cos(0.1)))


def test_euler_nmpc_exact_integrator_matches_group_motion():
    dt = 0.02
    m = problems.get("nmpc_euler").model(Spec(formulation="nmpc_euler", integrator="zoh")
                                         .resolved())
    F = ca.Function("f", [m.x, m.u, m.p], [m.f])
    q, u = np.array([0.3, -0.2, 1.0]), np.array([0.5, 1.3])
    X = se2.from_xytheta(q) @ se2.exp(np.array([u[0], 0, u[1]]) * dt)
    got = np.array(F(q, u, np.zeros(5))).ravel()
    np.testing.assert_allclose(got[:2], se2.to_xytheta(X)[:2], atol=1e-14)
    assert got[2] == pytest.approx(q[2] + u[1] * dt)


@pytest.mark.parametrize("name, convex", [("gmpc", True), ("nmpc_lie", False),
                                          ("nmpc_euler", False)])
def test_convexity_is_detected_symbolically(name, convex):
    m = problems.get(name).model(Spec(formulation=name).resolved())
    assert (m.nonlinearity() is None) == convex
    assert problems.get(name).convex == convex


def test_registry():
    assert problems.names() == ["gmpc", "nmpc_euler", "nmpc_lie"]
    with pytest.raises(Exception, match="already registered"):
        problems.register(type(problems.get("gmpc")))
    with pytest.raises(Exception, match="nmpc_lie"):
        problems.get("nmpc-lie")


def test_input_lag_model_is_the_exact_first_order_lag_and_stays_convex():
    import casadi as ca

    from gmpc.lag import with_input_lag

    spec = Spec().resolved()
    base = problems.get("gmpc").model(spec)
    lag = with_input_lag(base, 0.1, spec.dt)
    assert lag.nonlinearity() is None and lag.nx == 5
    f, fb = lag.functions()["f"], base.functions()["f"]
    rng = np.random.default_rng(1)
    x, u, p = rng.normal(size=5), rng.normal(size=2), rng.normal(size=5)
    a = np.exp(-spec.dt / 0.1)
    out = np.array(f(x, u, p)).ravel()
    np.testing.assert_allclose(out[:3], np.array(fb(x[:3], x[3:], p)).ravel(), atol=1e-15)
    np.testing.assert_allclose(out[3:], a * x[3:] + (1 - a) * u, atol=1e-15)
    # residuals act on the original state and on the command
    rx = np.array(lag.functions()["r_x"](x, p)).ravel()
    np.testing.assert_allclose(rx, np.array(base.functions()["r_x"](x[:3], p)).ravel())
    assert ca.depends_on(lag.r_u, lag.u)
