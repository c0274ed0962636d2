"""The KKT residual checked after every solve: a solver's "optimal" is verified, not trusted.

For ``min f(w)`` subject to ``lbg ≤ g(w) ≤ ubg`` and ``lbx ≤ w ≤ ubx`` with the solver's
multipliers ``λ_g``, ``λ_x`` (CasADi's sign convention: positive on an active upper bound,
negative on an active lower bound), the residual is the largest of

* **stationarity** ``‖∇f + ∇gᵀλ_g + λ_x‖∞ / d`` with the dual scale
  ``d = max(1, ‖∇f‖∞, ‖∇gᵀλ_g‖∞, ‖λ_x‖∞)`` (for a QP ``∇f = Hw + g`` and ``‖Hw‖∞``,
  ``‖g‖∞`` enter ``d`` apart; ``∇g = A``), as OSQP scales its dual residual;
* **primal** feasibility, the largest bound violation of ``w`` and ``g(w)``, divided by
  the primal scale ``s = max(1, ‖w‖∞, ‖g(w)‖∞)``;
* **complementarity** ``max_i min(λ⁺_i / d, (ub_i − v_i) / s)`` and
  ``min(λ⁻_i / d, (v_i − lb_i) / s)`` over the rows ``v = (w, g(w))``: a multiplier on
  a bound that is not active (or is infinite) counts as much as the smaller of it and
  the bound's distance. A multiplier of the wrong sign is caught by stationarity or by
  this term.

A solve its solver calls optimal whose residual exceeds the tolerance (``kkt_tol`` in
``solver_options``, default :data:`KKT_TOL`) is :attr:`~gmpc.status.Status.OPTIMAL_INACCURATE`
(see :func:`checked`): still applied, counted apart in the run summary, and the residual
is recorded (the ``kkt_residual`` column of the step table).

The residual is built once as part of the solver's CasADi graph (generated C where the
step is compiled), so it costs a few matrix-vector products per step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import casadi as ca

from gmpc.errors import ValidationError
from gmpc.status import Status

__all__ = ["KKT_TOL", "KKT_TOL_OPTION", "kkt_residual", "nlp_residual_function", "checked",
           "tolerance"]

#: Default tolerance of the scaled KKT residual.
KKT_TOL = 1e-6
#: The ``solver_options`` key of the tolerance (taken out before the plugin sees them).
KKT_TOL_OPTION = "kkt_tol"


def kkt_residual(grad_f: Sequence[Any], jt_lam_g: Any, lam_x: Any, lam_g: Any, w: Any, gw: Any,
                 lbx: Any, ubx: Any, lbg: Any, ubg: Any) -> Any:
    """The scaled KKT residual (a scalar expression; CasADi SX, MX or DM).

    Args:
        grad_f: The objective gradient at ``w`` as a sum of parts, each ``(nw,)`` (for a
            QP ``[Hw, g]``; the parts' sizes scale the dual residual).
        jt_lam_g: ``∇g(w)ᵀ λ_g`` ``(nw,)``.
        lam_x: Multipliers of the box ``(nw,)``.
        lam_g: Multipliers of the constraint rows ``(ng,)``.
        w: The solution ``(nw,)``.
        gw: The constraint rows at ``w`` ``(ng,)``.
        lbx: Lower bounds of ``w`` ``(nw,)`` (``-inf`` for none).
        ubx: Upper bounds of ``w`` ``(nw,)`` (``inf`` for none).
        lbg: Lower bounds of the rows ``(ng,)``.
        ubg: Upper bounds of the rows ``(ng,)``.

    Returns:
        ``max(stationarity, primal, complementarity)``, each scaled as the module says.

    """
    grad = grad_f[0]
    for part in grad_f[1:]:
        grad = grad + part
    dual_scale = ca.DM(1.0)
    for v in (*grad_f, jt_lam_g, lam_x):
        dual_scale = ca.fmax(dual_scale, _norm(v))
    primal_scale = ca.fmax(1.0, ca.fmax(_norm(w), _norm(gw)))
    stat = _norm(grad + jt_lam_g + lam_x) / dual_scale
    prim = ca.fmax(_violation(w, lbx, ubx), _violation(gw, lbg, ubg)) / primal_scale
    comp = ca.fmax(_complementarity(w / primal_scale, lam_x / dual_scale, lbx / primal_scale,
                                    ubx / primal_scale),
                   _complementarity(gw / primal_scale, lam_g / dual_scale, lbg / primal_scale,
                                    ubg / primal_scale))
    return ca.fmax(stat, ca.fmax(prim, comp))


def _norm(v: Any) -> Any:
    return ca.norm_inf(v) if v.numel() else ca.DM(0.0)


def _violation(v: Any, lb: Any, ub: Any) -> Any:
    if not v.numel():
        return ca.DM(0.0)
    return ca.fmax(ca.mmax(ca.fmax(lb - v, 0.0)), ca.mmax(ca.fmax(v - ub, 0.0)))


def _complementarity(v: Any, lam: Any, lb: Any, ub: Any) -> Any:
    if not v.numel():
        return ca.DM(0.0)
    upper = ca.fmin(ca.fmax(lam, 0.0), ca.fmax(ub - v, 0.0))
    lower = ca.fmin(ca.fmax(-lam, 0.0), ca.fmax(v - lb, 0.0))
    return ca.fmax(ca.mmax(upper), ca.mmax(lower))


def nlp_residual_function(prob: dict[str, Any]) -> ca.Function:
    """``(w, p, lam_x, lam_g, lbx, ubx, lbg, ubg) -> residual`` of a CasADi problem dict.

    ``prob`` is the ``{"x", "p", "f", "g"}`` dict given to ``qpsol``/``nlpsol``; for an
    NLP the residual is that of the NLP at the returned iterate.
    """
    w, p, f, g = prob["x"], prob["p"], prob["f"], prob["g"]
    sym: Any = ca.SX if isinstance(w, ca.SX) else ca.MX
    lam_x, lam_g = sym.sym("lam_x", w.numel()), sym.sym("lam_g", g.numel())
    lbx, ubx = sym.sym("lbx", w.numel()), sym.sym("ubx", w.numel())
    lbg, ubg = sym.sym("lbg", g.numel()), sym.sym("ubg", g.numel())
    jt = ca.jtimes(g, w, lam_g, True) if g.numel() else sym.zeros(w.numel())
    r = kkt_residual([ca.gradient(f, w)], jt, lam_x, lam_g, w, g, lbx, ubx, lbg, ubg)
    return ca.Function("kkt_residual", [w, p, lam_x, lam_g, lbx, ubx, lbg, ubg], [r],
                       ["x", "p", "lam_x", "lam_g", "lbx", "ubx", "lbg", "ubg"], ["kkt"])


def checked(status: Status, residual: float, tol: float) -> Status:
    """``status``, or ``OPTIMAL_INACCURATE`` for an ``OPTIMAL`` outside the tolerance.

    A residual that is NaN (not finite) with an ``OPTIMAL`` status is outside it too.
    """
    if status is Status.OPTIMAL and not residual <= tol:
        return Status.OPTIMAL_INACCURATE
    return status


def tolerance(options: dict[str, Any]) -> tuple[float, dict[str, Any]]:
    """``(kkt_tol, the other options)``: the library's option taken out of a plugin's.

    Raises:
        ValidationError: ``kkt_tol`` is not a positive finite number.
    """
    rest = {k: v for k, v in options.items() if k != KKT_TOL_OPTION}
    value = options.get(KKT_TOL_OPTION, KKT_TOL)
    if (isinstance(value, bool) or not isinstance(value, (int, float))
            or not math.isfinite(value) or value <= 0):
        raise ValidationError(f"solver_options.{KKT_TOL_OPTION}",
                              f"{value!r} is not a positive finite number (the tolerance of "
                              f"the scaled KKT residual; default {KKT_TOL:g})")
    return float(value), rest
