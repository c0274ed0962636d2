"""Which backends and solvers exist, which problem classes they accept, their defaults.

Kept free of heavy imports so :mod:`gmpc.spec` can validate names cheaply.
"""

from __future__ import annotations

from gmpc.errors import NotConvexError, unknown_name

__all__ = [
    "BACKENDS",
    "CASADI_QP_SOLVERS",
    "CASADI_NLP_SOLVERS",
    "CVXPY_SOLVERS",
    "solvers_for",
    "default_solver",
    "default_transcription",
    "LONG_HORIZON",
    "RTI_FROM_HORIZON",
    "available_solvers",
]

#: CasADi conic (QP) plugins usable for a convex formulation.
CASADI_QP_SOLVERS = ("qpoases", "osqp", "daqp", "piqp", "proxqp", "hpipm", "highs")
#: CasADi NLP plugins (also usable on a QP). ``sqp_rti`` is the SQP real-time iteration:
#: ``sqpmethod`` limited to one QP per control step, warm-started from the shifted
#: previous primal-dual solution. ``rti`` is the fused Gauss-Newton real-time iteration
#: (:mod:`gmpc.backends.rti`): one compiled call per step (linearize along the shifted
#: plan, condense, one QP, by default DAQP).
CASADI_NLP_SOLVERS = ("ipopt", "sqpmethod", "fatrop", "sqp_rti", "rti")
#: CVXPY solvers (convex formulations only).
CVXPY_SOLVERS = ("clarabel", "osqp", "scs")

BACKENDS = ("casadi", "cvxpy")


def solvers_for(backend: str, convex: bool, formulation: str = "") -> tuple[str, ...]:
    """Solver names valid for ``backend`` on a convex (QP) or nonconvex (NLP) problem.

    Raises:
        UnknownNameError: Unknown backend.
        NotConvexError: ``cvxpy`` with a nonconvex formulation.

    """
    if backend == "casadi":
        return (CASADI_QP_SOLVERS + CASADI_NLP_SOLVERS) if convex else CASADI_NLP_SOLVERS
    if backend == "cvxpy":
        if not convex:
            raise NotConvexError(
                "backend",
                f"cvxpy accepts convex formulations only; {formulation or 'this formulation'!r} "
                "has nonlinear dynamics (an NLP). Use backend 'casadi' with ipopt, sqpmethod "
                "or fatrop.",
            )
        return CVXPY_SOLVERS
    raise unknown_name("backend", backend, BACKENDS)


def available_solvers() -> dict[str, list[str]]:
    """Solvers whose plugins load on this machine, per backend and problem class."""
    import casadi as ca  # the plugins are probed only when asked
    import cvxpy as cp

    installed = {s.lower() for s in cp.installed_solvers()}
    return {
        "casadi (QP)": [s for s in CASADI_QP_SOLVERS if ca.has_conic(s)],
        "casadi (NLP)": [s for s in CASADI_NLP_SOLVERS
                         if (ca.has_conic("daqp") if s == "rti"  # a QP per step, fused
                             else ca.has_nlpsol("sqpmethod" if s == "sqp_rti" else s))],
        "cvxpy": [s for s in CVXPY_SOLVERS if s in installed],
    }


#: Above this horizon the default CasADi QP is PIQP on the multiple-shooting QP (its time
#: grows linearly with N) instead of DAQP on the dense condensed QP (fastest for short
#: horizons, superlinear): measured 0.50 vs 0.56 ms at N = 50, 1.08 vs 0.74 at N = 70.
LONG_HORIZON = 50


#: From this horizon on (to :data:`LONG_HORIZON`) the default CasADi QP of a stage-separable
#: problem (stage costs and the input box: no ``spec.constraints``) is the fused real-time
#: iteration ``rti``, whose QP is then the Riccati active-set step compiled to C
#: (:data:`gmpc.backends.rti.RICCATI_MIN_HORIZON`): its cost grows linearly with N, the
#: dense condensed QP's with N² to N³ (GMPC, the bench's poses, per step: fused DAQP
#: 0.47 ms at N = 50 interpreted, the compiled Riccati step 0.047 ms). A convex QP's RTI
#: is the QP itself (its linearization is exact): the same closed loops as DAQP's to
#: ~3e-13 (the pinned N = 50 loop).
RTI_FROM_HORIZON = 20


def default_solver(backend: str, convex: bool, horizon: int = 10,
                   separable: bool = True) -> str:
    """The default solver name.

    CasADi QP: daqp; ``rti`` from :data:`RTI_FROM_HORIZON` to :data:`LONG_HORIZON` when
    ``separable`` (stage costs and the input box only); piqp beyond :data:`LONG_HORIZON`.
    CasADi NLP: ipopt; CVXPY: clarabel.
    """
    if backend == "casadi":
        if not convex:
            return "ipopt"
        if horizon > LONG_HORIZON:
            return "piqp"
        return "rti" if separable and horizon >= RTI_FROM_HORIZON else "daqp"
    if backend == "cvxpy":
        return "clarabel"
    raise unknown_name("backend", backend, BACKENDS)


def default_transcription(backend: str, solver: str, horizon: int) -> str | None:
    """The transcription that goes with a defaulted solver (``None``: the backend's own)."""
    if backend == "casadi" and solver == "piqp" and horizon > LONG_HORIZON:
        return "multiple"
    return None
