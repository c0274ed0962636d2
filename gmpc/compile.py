"""Spec → OCP → compiled problem: where the assembly meets the backends.

:func:`compile_problem` asks the spec's formulation for its OCP
(:meth:`problems.base.Formulation.ocp`) and compiles it with the spec's backend, solver,
options and transcription (:func:`gmpc.backends.compile_ocp`).
"""

from __future__ import annotations

import problems
from gmpc.backends import CompiledProblem, compile_ocp
from gmpc.ocp import OCP
from gmpc.spec import Spec

__all__ = ["compile_problem", "ocp_of"]


def ocp_of(spec: Spec) -> OCP:
    """The OCP of a spec (resolved first)."""
    r = spec.resolved()
    return problems.get(r.formulation).ocp(r)


def compile_problem(spec: Spec, ocp: OCP | None = None, *, backend: str | None = None
                    ) -> CompiledProblem:
    """Build the solver problem of ``spec`` once.

    Args:
        spec: The controller spec.
        ocp: The OCP to compile instead of the formulation's own (e.g. one with more
            terms, :meth:`gmpc.ocp.OCP.add`); ``None`` = :func:`ocp_of` ``(spec)``.
        backend: Override of ``spec.backend`` (e.g. ``casadi-opti-rebuild``).

    """
    r = spec.resolved()
    assert r.solver is not None  # resolved() names one
    problem = ocp if ocp is not None else ocp_of(r)
    be = backend or r.backend
    return compile_ocp(problem, be, r.solver, r.solver_options,
                       r.transcription if be == "casadi" else None)
