"""Backends: compile an optimal control problem (:class:`~gmpc.ocp.OCP`) once.

* :class:`~gmpc.backends.casadi_backend.CasadiProblem` — CasADi qpsol/nlpsol (multiple
  shooting or condensed; the fused one-call step for QP solvers);
* :class:`~gmpc.backends.rti.RTIProblem` — the fused SQP real-time iteration of any OCP
  (solver ``rti``);
* :class:`~gmpc.backends.cvxpy_backend.CvxpyProblem` — CVXPY, convex QPs only;
* :class:`~gmpc.backends.opti_rebuild.OptiRebuildProblem` — the official code's
  rebuild-every-step pattern, for comparisons.

:func:`compile_ocp` picks one by name. Backends import only the base layer (the OCP
object, errors, status); they never see a formulation or a spec
(:func:`gmpc.compile.compile_problem` turns a spec into an OCP and compiles it).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from gmpc.backends.base import CompiledProblem as CompiledProblem
from gmpc.backends.base import SolveResult as SolveResult
from gmpc.backends.registry import BACKENDS as BACKENDS
from gmpc.backends.registry import solvers_for as solvers_for
from gmpc.errors import unknown_name

if TYPE_CHECKING:
    from gmpc.backends.casadi_backend import CasadiProblem
    from gmpc.backends.cvxpy_backend import CvxpyProblem
    from gmpc.backends.opti_rebuild import OptiRebuildProblem
    from gmpc.backends.rti import RTIProblem
    from gmpc.ocp import OCP

__all__ = ["compile_ocp", "CompiledProblem", "SolveResult", "BACKENDS", "solvers_for",
           "CasadiProblem", "CvxpyProblem", "OptiRebuildProblem", "RTIProblem"]


def compile_ocp(ocp: OCP, backend: str, solver: str, options: dict[str, Any] | None = None,
                transcription: str | None = None) -> CompiledProblem:
    """Build the solver problem of ``ocp`` once.

    Args:
        ocp: The optimal control problem.
        backend: ``casadi``, ``cvxpy`` or ``casadi-opti-rebuild`` (the official pattern).
        solver: A solver of that backend (:func:`solvers_for`).
        options: Solver options (merged over the backend's defaults).
        transcription: CasADi only: ``multiple`` or ``condensed`` (``None``: the
            solver's default).

    Raises:
        UnknownNameError: Unknown backend or solver.
        NotConvexError: A QP-only backend or solver for an NLP, or a term the backend
            or solver cannot express (the error names it and who can).

    """
    from gmpc.backends.casadi_backend import CasadiProblem
    from gmpc.backends.cvxpy_backend import CvxpyProblem
    from gmpc.backends.opti_rebuild import OptiRebuildProblem
    from gmpc.backends.rti import RTIProblem

    opts = dict(options or {})
    if backend == "casadi" and solver == "rti":
        return RTIProblem(ocp, solver, opts, transcription=transcription)
    if backend == "casadi":
        return CasadiProblem(ocp, solver, opts, transcription=transcription)
    if backend == "cvxpy":
        return CvxpyProblem(ocp, solver, opts)
    if backend == OptiRebuildProblem.backend:
        return OptiRebuildProblem(ocp, solver, opts)
    raise unknown_name("backend", backend, BACKENDS + (OptiRebuildProblem.backend,))


# The backend classes load on first use (PEP 562): the registry and the spec need names
# only, and CVXPY alone takes a second or more to import.
_LAZY = {"CasadiProblem": "gmpc.backends.casadi_backend",
         "CvxpyProblem": "gmpc.backends.cvxpy_backend",
         "OptiRebuildProblem": "gmpc.backends.opti_rebuild", "RTIProblem": "gmpc.backends.rti"}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'gmpc.backends' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(_LAZY[name]), name)
    globals()[name] = value
    return value
