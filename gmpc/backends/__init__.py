"""Backends: generate a solver problem from a formulation's symbolic stage model, once.

* :class:`~gmpc.backends.casadi_backend.CasadiProblem` — CasADi qpsol/nlpsol;
* :class:`~gmpc.backends.cvxpy_backend.CvxpyProblem` — CVXPY, convex specs only.

:func:`compile_problem` picks the backend named by a :class:`~gmpc.spec.Spec`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

import problems
from gmpc.backends.base import CompiledProblem as CompiledProblem
from gmpc.backends.base import SolveResult as SolveResult
from gmpc.backends.registry import BACKENDS as BACKENDS
from gmpc.backends.registry import solvers_for as solvers_for
from gmpc.errors import unknown_name

if TYPE_CHECKING:
    from gmpc.spec import Spec

__all__ = ["compile_problem", "CompiledProblem", "SolveResult", "BACKENDS", "solvers_for"]


def compile_problem(spec: Spec) -> CompiledProblem:
    """Build the solver problem of ``spec`` (resolved) once."""
    r = spec.resolved()
    form = problems.get(r.formulation)
    if r.backend == "casadi":
        from gmpc.backends.casadi_backend import CasadiProblem as Cls
    elif r.backend == "cvxpy":
        from gmpc.backends.cvxpy_backend import CvxpyProblem as Cls  # type: ignore[assignment]
    else:
        raise unknown_name("backend", r.backend, BACKENDS)
    assert r.solver is not None  # resolved() names one
    Q, R, Qf = r.weights()
    model = form.model(r)
    if r.input_lag > 0:
        model = problems.with_input_lag(model, r.input_lag, r.dt)
    extra = {"transcription": r.transcription} if r.backend == "casadi" else {}
    return Cls(model, r.horizon, Q, R, Qf, np.array(r.u_min), np.array(r.u_max),
               r.solver, r.solver_options, convex=form.convex, name=r.formulation, **extra)
