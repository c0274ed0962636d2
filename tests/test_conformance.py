"""Formulation x backend x solver conformance, generated from the registries.

Every registered formulation is compiled on every backend and solver the registries say
accept it (and both CasADi transcriptions where the solver allows them); each solves the
same pinned first step and must agree with the formulation's default solver. Where the
registry says a backend does not accept a formulation, the spec and the compiler refuse it
with one error. A formulation added to the registry is tested here without editing a list.
"""

from __future__ import annotations

import numpy as np
import pytest

import problems
from gmpc import KinematicPlant, Spec, closed_loop
from gmpc.backends.base import SolveResult
from gmpc.backends.casadi_backend import STRUCTURED
from gmpc.backends.registry import BACKENDS, CASADI_QP_SOLVERS, solvers_for
from gmpc.compile import compile_problem, ocp_of
from gmpc.controllers import MPC
from gmpc.errors import NotConvexError, ValidationError
from gmpc.lie import se2
from gmpc.references import butterfly
from gmpc.status import Status

REF = butterfly(0.2, 0.02, 1000)
#: Real-time iterations: a fixed number of SQP iterations per step by design, so they are
#: compared with the converged NLP in closed loop, not on one cold step.
REAL_TIME = ("sqp_rti", "rti")
K, OFFSET = 300, (0.02, -0.03, -0.2)


def _combos() -> tuple[list[tuple[str, str, str, str | None]], list[tuple[str, str]]]:
    ok, refused = [], []
    for name in problems.names():
        form = problems.get(name)
        for backend in BACKENDS:
            try:
                solvers = solvers_for(backend, form.convex, name)
            except NotConvexError:
                refused.append((name, backend))
                continue
            for solver in solvers:
                if backend != "casadi":
                    ok.append((name, backend, solver, None))
                    continue
                allowed = ["multiple"] if solver in STRUCTURED else ["multiple", "condensed"]
                if solver not in CASADI_QP_SOLVERS and not form.convex:
                    allowed = ["multiple"]  # NLP defaults; condensed NLPs are below
                ok.extend((name, backend, solver, t) for t in allowed)
    return ok, refused


COMBOS, REFUSED = _combos()


def first_step(spec: Spec) -> SolveResult:
    form = problems.get(spec.formulation)
    X = REF.poses[K] @ se2.from_xytheta(np.array(OFFSET))
    params = form.reference_params(REF)[K:K + spec.horizon + 1]
    x_init = form.initial_state(X, REF.poses[K])
    guess = SolveResult(Status.NOT_SOLVED, REF.u_d[K:K + spec.horizon].copy(),
                        form.initial_guess(x_init, params), 0.0, 0.0)
    res = compile_problem(spec).solve(x_init, params, guess)
    assert res.status.ok, (spec.formulation, spec.solver, res.native_status)
    assert np.all(np.isfinite(res.u)) and np.all(np.isfinite(res.x))
    return res


_REFERENCE: dict[str, SolveResult] = {}


def reference(name: str) -> SolveResult:
    if name not in _REFERENCE:
        _REFERENCE[name] = first_step(Spec(formulation=name))
    return _REFERENCE[name]


def test_the_registries_give_combinations_for_every_formulation():
    assert {c[0] for c in COMBOS} == set(problems.names())
    assert len(COMBOS) >= 3 * len(problems.names())


@pytest.mark.parametrize("name, backend, solver, transcription", COMBOS,
                         ids=[f"{n}-{b}-{s}-{t}" for n, b, s, t in COMBOS])
def test_every_accepted_combination_agrees_with_the_default(name, backend, solver,
                                                             transcription):
    spec = Spec(formulation=name, backend=backend, solver=solver, transcription=transcription)
    if solver in REAL_TIME and not problems.get(name).convex:
        # one SQP iteration per step by design: compared in closed loop with the NLP
        ref = REF
        a = closed_loop(MPC(spec, ref), KinematicPlant("turtlebot3"), ref, steps=100,
                        start=(0.02, -0.03, 0.3))
        b = closed_loop(MPC(Spec(formulation=name), ref), KinematicPlant("turtlebot3"), ref,
                        steps=100, start=(0.02, -0.03, 0.3))
        assert a.failures == 0
        # (its accuracy against the converged NLP is the RTI benchmark's business). The
        # Gauss-Newton RTI takes one iteration from a saturated start: measured 0.0280 vs
        # 0.0229 m for nmpc_lie here; sqp_rti stays within 5 % (the Lie NMPC's default,
        # the eigen-clipped Hessian: 0.0235 m, 2.4 %; the exact, indefinite Hessian was
        # within 2 % here but chaotic on the obstacle problems, see issue #24).
        rtol = 0.05 if solver == "sqp_rti" else 0.25
        np.testing.assert_allclose(a.summary()["e_p_rmse"], b.summary()["e_p_rmse"], rtol=rtol)
        return
    res = first_step(spec)
    ref = reference(name)
    np.testing.assert_allclose(res.u[0], ref.u[0], atol=1e-5)
    np.testing.assert_allclose(res.x[1], ref.x[1], atol=1e-6)


@pytest.mark.parametrize("name", [n for n in problems.names() if not problems.get(n).convex])
def test_nlps_also_take_the_condensed_transcription(name):
    res = first_step(Spec(formulation=name, solver="ipopt", transcription="condensed"))
    np.testing.assert_allclose(res.u[0], reference(name).u[0], atol=1e-5)


@pytest.mark.parametrize("name, backend", REFUSED, ids=[f"{n}-{b}" for n, b in REFUSED])
def test_refused_combinations_raise_one_error(name, backend):
    with pytest.raises(NotConvexError, match=backend):
        Spec(formulation=name, backend=backend)
    with pytest.raises(NotConvexError):
        from gmpc.backends import compile_ocp

        compile_ocp(ocp_of(Spec(formulation=name)), backend, solvers_for(backend, True)[0])


@pytest.mark.parametrize("name", [n for n in problems.names() if not problems.get(n).convex])
def test_qp_solvers_are_refused_for_nlps(name):
    for solver in CASADI_QP_SOLVERS:
        with pytest.raises(ValidationError, match=solver):
            Spec(formulation=name, solver=solver)
