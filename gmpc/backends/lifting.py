r"""Cost weights as run-time data of a compiled step: one library per problem structure.

Generated C (:mod:`gmpc.backends.codegen`) is cached by a hash of its source; a weight
that is a constant of the CasADi graph is a number in that source, so every weight of a
sweep would be compiled again. :func:`lift_weights` makes each diagonal weight data: its
diagonal ``θ`` (dt scaling applied) becomes stage parameters appended after the OCP's own
(the same value at every stage), and every backend reads the weight through
:meth:`gmpc.ocp.OCP.weight_at`: the constant matrix with its diagonal entries replaced by
those parameters. The sparsity is the constant's, so the products and sums are the same
operations in the same order, on the same values: the numbers equal those of the
constant weight (the pinned closed loops of ``tests/test_pinned_trajectories.py``). The
compiled step takes ``θ`` as an input bound once (:attr:`Lifted.theta`), and its source
depends on the problem's structure only: the formulation, the horizon, the kinds of
terms and the sizes of their data. A full (non-diagonal) weight and the weight of an
input-rate cost stay constants of the graph.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import casadi as ca
import numpy as np

from gmpc.ocp import OCP, StageCost, TerminalCost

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
        The :class:`Lifted` OCP (:attr:`gmpc.ocp.OCP.weight_params` set); with no
        diagonal weight, ``ocp`` itself and an empty ``theta``.
    """
    m = ocp.model
    syms: list[ca.SX] = []
    values: list[np.ndarray] = []
    names: list[str] = []
    where: list[tuple[str, int]] = []
    for t in ocp.costs:
        if not isinstance(t, (StageCost, TerminalCost)) or not _is_diagonal(t.weight):
            continue
        W = t.weight if isinstance(t, TerminalCost) else ocp.stage_weight(t)
        n = W.shape[0]
        where.append((t.name, m.np + len(names)))
        syms.append(ca.SX.sym(f"{t.name}_weight", n))
        values.append(np.diag(W).astype(float))
        names += [f"{t.name}_weight_{i}" for i in range(n)]
    if not syms:
        return Lifted(ocp, np.zeros(0), m.np)
    model = dataclasses.replace(m, p=ca.vertcat(m.p, *syms),
                                param_names=m.param_names + tuple(names))
    return Lifted(dataclasses.replace(ocp, model=model, weight_params=tuple(where)),
                  np.concatenate(values), m.np)
