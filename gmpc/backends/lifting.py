r"""Cost weights as run-time data of a compiled step: one library per problem structure.

Generated C (:mod:`gmpc.backends.codegen`) is cached by a hash of its source; a weight
that is a constant of the CasADi graph is a number in that source, so every weight of a
sweep would be compiled again. :func:`lift_weights` turns each diagonal weight into data:
a cost term ``r(x, u, p)ᵀ diag(w) r(x, u, p)`` becomes

.. math::

    \big(\sqrt{θ} \circ r(x, u, p)\big)^T \big(\sqrt{θ} \circ r(x, u, p)\big),
    \qquad θ = w,

with ``θ`` new stage parameters appended after the OCP's own (the same value at every
stage). The problem is the same (the Gauss–Newton model of a nonlinear residual too: the
Jacobian of ``√θ ∘ r`` is ``√θ ∘ J``); the numbers differ from the constant weight's by
the rounding of ``√w·√w`` (about 1e-16 relative). The compiled step then takes ``θ`` as
an input (:attr:`Lifted.theta`), and its source depends on the problem's structure only:
the formulation, the horizon, the kinds of terms and the sizes of their data. A full
(non-diagonal) weight and the weight of an input-rate cost stay constants of the graph.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import casadi as ca
import numpy as np

from gmpc.ocp import OCP, CostTerm, StageCost, TerminalCost

__all__ = ["Lifted", "lift_weights"]


@dataclass(frozen=True)
class Lifted:
    """An OCP whose diagonal weights are stage parameters.

    Attributes:
        ocp: The OCP on the extended stage parameters ``[p; θ]``.
        theta: The values of ``θ`` ``(nθ,)``: the weights' diagonals, term by term.
        np_data: Stage parameters before ``θ`` (those of the OCP given).
    """

    ocp: OCP
    theta: np.ndarray
    np_data: int


def _is_diagonal(W: np.ndarray) -> bool:
    return bool(np.array_equal(W, np.diag(np.diag(W))))


def lift_weights(ocp: OCP) -> Lifted:
    """The OCP with every diagonal stage and terminal weight read from stage parameters.

    Args:
        ocp: Any OCP.

    Returns:
        The :class:`Lifted` OCP; with no diagonal weight, ``ocp`` itself and an empty
        ``theta``.
    """
    m = ocp.model
    syms: list[ca.SX] = []
    values: list[np.ndarray] = []
    names: list[str] = []
    costs: list[CostTerm] = []
    for t in ocp.costs:
        W = getattr(t, "weight", None)
        if isinstance(t, (StageCost, TerminalCost)) and W is not None and _is_diagonal(W):
            n = W.shape[0]
            th = ca.SX.sym(f"{t.name}_weight", n)
            costs.append(dataclasses.replace(t, residual=ca.sqrt(th) * t.residual,
                                             weight=np.eye(n)))
            syms.append(th)
            values.append(np.diag(W).astype(float))
            names += [f"{t.name}_weight_{i}" for i in range(n)]
        else:
            costs.append(t)
    if not syms:
        return Lifted(ocp, np.zeros(0), m.np)
    model = dataclasses.replace(m, p=ca.vertcat(m.p, *syms),
                                param_names=m.param_names + tuple(names))
    return Lifted(dataclasses.replace(ocp, model=model, costs=tuple(costs)),
                  np.concatenate(values), m.np)
