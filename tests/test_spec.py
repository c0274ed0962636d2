from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gmpc.errors import NotConvexError, UnknownNameError, ValidationError
from gmpc.spec import Spec


def test_defaults_resolve_to_formulation_and_robot_defaults():
    r = Spec().resolved()
    assert (r.scheme, r.integrator, r.horizon, r.dt) == ("improved", "euler", 10, 0.02)
    assert r.Q == (20000.0, 20000.0, 2000.0) and r.R == (0.3, 0.3)
    np.testing.assert_array_equal(np.diag(r.Qf), np.array([2e6, 2e6, 2e5]))
    assert r.u_min == (-0.22, -2.84) and r.u_max == (0.22, 2.84)
    assert r.solver == "daqp"
    e = Spec(formulation="nmpc_euler").resolved()
    assert e.Q == (200.0, 200.0, 0.0) and e.R == (0.8, 0.8) and e.scheme == "raw"
    assert e.solver == "ipopt"
    assert Spec(formulation="nmpc_lie").resolved().solver == "sqpmethod"
    assert Spec(backend="cvxpy").resolved().solver == "clarabel"
    assert Spec(robot="scout_mini").resolved().u_max == (3.0, 2.523)


def test_weights_scale_by_dt():
    Q, R, Qf = Spec(scale_by_dt=True).weights()
    np.testing.assert_allclose(np.diag(Q), [400.0, 400.0, 40.0])
    np.testing.assert_allclose(np.diag(R), [0.006, 0.006])
    np.testing.assert_allclose(np.diag(Qf), [2e6, 2e6, 2e5])  # terminal not scaled
    Q1, _, _ = Spec().weights()
    np.testing.assert_allclose(np.diag(Q1), [20000.0, 20000.0, 2000.0])


def test_dict_and_toml_round_trip():
    spec = Spec(formulation="gmpc", scheme="naive", horizon=20, Q=[[1, 0, 0], [0, 2, 0], [0, 0, 3]],
                solver="osqp", solver_options={"osqp": {"eps_abs": 1e-7}}, u_max=(0.1, 1.0),
                u_min=(-0.1, -1.0))
    assert Spec.from_dict(spec.to_dict()) == spec
    text = spec.to_toml()
    assert "horizon = 20" in text
    assert Spec.from_toml(text) == spec
    r = spec.resolved()
    assert Spec.from_toml(r.to_toml()) == r


def test_replace_is_the_ablation_tool():
    base = Spec()
    naive = dataclasses.replace(base, scheme="naive")
    assert naive.scheme == "naive" and base.scheme is None
    other = dataclasses.replace(base, formulation="nmpc_euler")
    assert other.resolved().scheme == "raw"
    with pytest.raises(UnknownNameError, match="improved"):
        dataclasses.replace(other, scheme="improved")


def test_presets():
    off = Spec.preset("official")
    assert off.solver == "qpoases" and off.scale_by_dt is False and off.Q == (20000.0, 20000.0,
                                                                                 2000.0)
    nm = Spec.preset("official", formulation="nmpc_euler")
    assert nm.Q == (200.0, 200.0, 0.0) and nm.R == (0.8, 0.8) and nm.solver == "ipopt"
    assert Spec.preset("paper").scale_by_dt is True
    assert Spec.preset("official", horizon=5).horizon == 5
    with pytest.raises(UnknownNameError, match="official"):
        Spec.preset("oficial")


@pytest.mark.parametrize(
    "kwargs, field, text",
    [
        ({"formulation": "gmcp"}, "formulation", "gmpc"),
        ({"solver": "qpoasis"}, "solver", "qpoases"),
        ({"backend": "jax"}, "backend", "casadi"),
        ({"horizon": 0}, "horizon", ">= 1"),
        ({"horizon": 2.5}, "horizon", ">= 1"),
        ({"dt": 0.0}, "dt", "> 0"),
        ({"dt": -0.1}, "dt", "> 0"),
        ({"u_min": (0.5, 0.0), "u_max": (0.1, 1.0)}, "u_min", "exceeds"),
        ({"Q": (1.0, -1.0, 1.0)}, "Q", "positive semidefinite"),
        ({"R": (1.0, 2.0, 3.0)}, "R", "diagonal"),
        ({"Q": (np.nan, 1.0, 1.0)}, "Q", "NaN"),
        ({"scheme": "fancy"}, "scheme", "naive-code"),
        ({"integrator": "rk45"}, "integrator", "rk4"),
        ({"robot": "turtlebot"}, "robot", "turtlebot3"),
        ({"transcription": "single"}, "transcription", "condensed"),
    ],
)
def test_bad_spec_raises_one_clear_error(kwargs, field, text):
    with pytest.raises(ValidationError) as info:
        Spec(**kwargs)
    assert info.value.field.startswith(field)
    assert text in str(info.value)


def test_unknown_key_names_nearest():
    with pytest.raises(ValidationError, match="Did you mean 'horizon'"):
        Spec.from_dict({"horizn": 3})
    with pytest.raises(ValidationError, match="toml"):
        Spec.from_toml("horizon = ")


def test_cvxpy_refuses_nlp_with_reason():
    with pytest.raises(NotConvexError, match="nmpc_lie.*NLP"):
        Spec(formulation="nmpc_lie", backend="cvxpy")
    with pytest.raises(ValidationError, match="ipopt"):
        Spec(formulation="nmpc_euler", solver="daqp")


def test_default_qp_solver_follows_the_horizon():
    from gmpc.backends.registry import LONG_HORIZON, RTI_FROM_HORIZON

    shortest = Spec(horizon=RTI_FROM_HORIZON - 1).resolved()
    short = Spec(horizon=LONG_HORIZON).resolved()
    long = Spec(horizon=LONG_HORIZON + 1).resolved()
    assert (shortest.solver, shortest.transcription) == ("daqp", None)
    # from N = 20 the RTI (its compiled Riccati step: linear in N), without constraints
    assert (short.solver, short.transcription) == ("rti", None)
    rate = {"kind": "rate_limit", "max_rate": [2.0, 20.0]}
    assert Spec(horizon=LONG_HORIZON, constraints=[rate]).resolved().solver == "daqp"
    assert (long.solver, long.transcription) == ("piqp", "multiple")
    named = Spec(horizon=80, solver="daqp").resolved()  # a named solver is kept as is
    assert (named.solver, named.transcription) == ("daqp", None)
    kept = Spec(horizon=80, transcription="condensed").resolved()
    assert (kept.solver, kept.transcription) == ("piqp", "condensed")
    assert Spec(horizon=80, backend="cvxpy").resolved().transcription is None


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf"), True, "0.1"])
def test_input_lag_must_be_a_nonnegative_time_constant(bad):
    with pytest.raises(ValidationError, match="input_lag"):
        Spec(input_lag=bad)


def test_input_lag_round_trips_and_enlarges_the_state():
    from gmpc.compile import compile_problem

    spec = Spec(input_lag=0.1)
    assert Spec.from_dict(spec.to_dict()) == spec
    assert compile_problem(spec).nx == 5 and compile_problem(Spec()).nx == 3


def test_scalar_weights_are_multiples_of_identity_everywhere():
    """A scalar weight ``s`` is ``s I``: stored as the diagonal, same TOML, same controller."""
    scalar = Spec(formulation="gmpc", Q=2000.0, R=0.3, Qf=5)
    diag = Spec(formulation="gmpc", Q=(2000.0,) * 3, R=(0.3, 0.3), Qf=(5.0,) * 3)
    assert scalar == diag and scalar.R == (0.3, 0.3) and scalar.Qf == (5.0, 5.0, 5.0)
    Qk, Rk, Qf = scalar.weights()
    np.testing.assert_array_equal(Rk, 0.3 * np.eye(2))
    np.testing.assert_array_equal(Qk, 2000.0 * np.eye(3))
    np.testing.assert_array_equal(Qf, 5.0 * np.eye(3))
    from_toml = Spec.from_toml("R = 30.0\nQ = 7\n")
    assert from_toml.R == (30.0, 30.0) and from_toml.Q == (7.0, 7.0, 7.0)
    assert Spec.from_toml(from_toml.to_toml()) == from_toml
    matrix = Spec(R=[[0.3, 0.0], [0.0, 0.3]])
    np.testing.assert_array_equal(matrix.weights()[1], Rk)


@pytest.mark.parametrize("kwargs, field, text", [
    ({"R": -0.3}, "R", "positive semidefinite"),
    ({"Q": (1.0, 2.0)}, "Q", "a scalar (a multiple of I), 3 diagonal entries or a 3x3"),
    ({"Qf": [[[1.0]]]}, "Qf", "got shape (1, 1, 1)"),
    ({"R": "0.3"}, "R", "expected numbers"),
    ({"R": True}, "R", "expected numbers"),
    ({"R": [[1.0, 2.0], [3.0, 4.0]]}, "R", "symmetric"),
])
def test_bad_weights_raise_one_clear_error_naming_the_field(kwargs, field, text):
    with pytest.raises(ValidationError) as info:
        Spec(**kwargs)
    assert info.value.field == field and text in str(info.value)
    assert "\n" not in str(info.value)


def test_formulation_default_solver_options_are_merged_under_the_specs_own():
    # the Euler NMPC iterates its fused RTI to a step tolerance by default; the spec's
    # own options win key by key, other solvers and formulations get nothing extra
    euler = Spec(formulation="nmpc_euler", solver="rti")
    assert euler.resolved().solver_options == {"tol": 5e-3, "iterations": 8}
    mine = Spec(formulation="nmpc_euler", solver="rti", solver_options={"iterations": 3})
    assert mine.resolved().solver_options == {"tol": 5e-3, "iterations": 3}
    assert mine.resolved().resolved() == mine.resolved()  # idempotent
    assert Spec(formulation="nmpc_euler", solver="ipopt").resolved().solver_options == {}
    assert Spec(formulation="nmpc_lie", solver="rti").resolved().solver_options == {}
    from gmpc.compile import compile_problem

    P = compile_problem(euler)
    assert (P.iterations, P.tol) == (8, 5e-3)
