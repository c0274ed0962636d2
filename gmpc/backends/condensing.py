r"""Condensing of an affine optimal control problem into a dense QP over the inputs.

For affine dynamics ``x_{k+1} = A_k x_k + B_k u_k + c_k`` (coefficients from the stage
parameters, :meth:`problems.base.StageModel.affine_pieces`) the states are
``x_k = x̄_k + Σ_{j<k} Φ(k, j+1) B_j u_j`` with the free response ``x̄`` (all ``u = 0``)
and ``Φ(k, j) = A_{k-1} ⋯ A_j``. With stage costs ``x_kᵀ W_k x_k + 2 w_kᵀ x_k`` and
``u_kᵀ V_k u_k + 2 v_kᵀ u_k`` (``W = E_xᵀ Q E_x``, ``w = E_xᵀ Q e_x``, likewise for the
input, ``Q_f`` at ``k = N``), the QP ``min ½ Uᵀ H U + gᵀ U + c`` has

.. math::

    P_N = W_N, \quad P_k = W_k + A_kᵀ P_{k+1} A_k, \qquad
    H_{ii} = 2 (V_i + B_iᵀ P_{i+1} B_i), \quad
    H_{ij} = 2 B_iᵀ P_{i+1} Φ(i+1, j+1) B_j \ (j < i),

    λ_N = W_N x̄_N + w_N, \quad λ_k = W_k x̄_k + w_k + A_kᵀ λ_{k+1}, \qquad
    g_j = 2 (B_jᵀ λ_{j+1} + v_j).

The blocks below the diagonal are swept column by column, right to left, carrying the
stacked rows ``Z_j = [Y_i Φ(i+1, j+1)]_{i>j}`` (``Y_i = 2 B_iᵀ P_{i+1}``) with
``Z_j = [Y_{j+1}; Z_{j+1}] A_{j+1}`` and ``H_{·j} = Z_j B_j``: one 3-column product per
block (the graph holds a few products per block of ``H``) and O(N) symbolic calls at
build time. Differentiating the rolled-out cost instead (what ``casadi.qpsol`` does on
the condensed problem) takes 1.7x the operations at N = 10 and 2.6x at N = 50 (3 933 vs
2 317 and 104 593 vs 39 957 instructions). The constant ``c`` is the cost of the free
response.

Terms outside that separable pattern — a stage residual in both ``x`` and ``u``, the
input increment ``Δu_k = u_k - u_{k-1}`` (it couples neighbouring inputs), the slack
penalties of soft constraints — are added exactly by differentiating their rolled-out
expression once at build time (they are quadratic in the decision vector). Affine
constraints are condensed the same way: with the states rolled out, every row
``lb ≤ g(x_k(U), u_k, p_k) ≤ ub`` becomes ``lb - g⁰ ≤ A [U; S] ≤ ub - g⁰``, ``A`` and the
free-response value ``g⁰`` expressions of the parameters. Slacks of soft constraints
extend the decision vector: ``w = [U; S]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca

from gmpc.backends.terms import SlackBlock, TermFunctions
from gmpc.ocp import OCP, InputRateCost, StageCost, TerminalCost

__all__ = ["CondensedQP", "condensed_qp", "rollout", "affine_rollout"]


@dataclass
class CondensedQP:
    """Dense QP ``min ½ wᵀHw + gᵀw + c`` s.t. ``lba ≤ A w ≤ uba``, ``w = [U; S]`` (SX).

    Attributes:
        H: ``(nw, nw)`` dense symmetric.
        g: ``(nw, 1)``.
        c: Constant (1x1).
        A: ``(nrows, nw)`` constraint matrix (0 rows when the OCP has no constraint
            besides the input box).
        lba: Lower row bounds ``(nrows, 1)`` (expressions of the parameters).
        uba: Upper row bounds.
        w: The decision symbols ``[U; S]``.
        slacks: Slack blocks of soft constraints, in their order in ``S``.
        xs: Rolled-out states ``x_0..x_N`` (expressions of ``x_init``, ``U``, ``ps``).
        U: The input symbols ``[u_0; …; u_{N-1}]`` (the head of ``w``).
        dyn: The dynamics' coefficients ``[A_0, B_0, c_0, …, A_{N-1}, B_{N-1}, c_{N-1}]``
            ``(nx, N (nx + nu + 1))``, expressions of ``ps``: with them the states of a
            solution are one cheap recursion (:func:`affine_rollout`), no second
            evaluation of the model.
    """

    H: ca.SX
    g: ca.SX
    c: ca.SX
    A: ca.SX
    lba: ca.SX
    uba: ca.SX
    w: ca.SX
    slacks: list[SlackBlock]
    xs: list[ca.SX]
    U: ca.SX
    dyn: ca.SX


def rollout(ocp: OCP, x_init: Any, us: list[Any], ps: Any) -> list[Any]:
    """States ``x_0 = x_init``, ``x_{k+1} = f(x_k, u_k, p_k)`` as expressions."""
    F = ocp.model.functions()["f"]
    xs = [x_init]
    for k in range(ocp.horizon):
        xs.append(F(xs[k], us[k], ps[:, k]))
    return xs


def affine_rollout(nx: int, nu: int, N: int, sparsity: ca.Sparsity | None = None
                   ) -> ca.Function:
    """``(x_init, U, dyn) -> X``: states of ``x_{k+1} = A_k x_k + B_k u_k + c_k``.

    ``U = [u_0; …; u_{N-1}]``, ``dyn`` the coefficients of :attr:`CondensedQP.dyn` (of
    its ``sparsity``: when every stage has the same pattern, its structural zeros cost
    nothing), ``X = [x_0, …, x_N]`` ``(nx, N + 1)``. At most ``2 nx (nx + nu)`` operations
    per stage: the model (its sines and cosines, for a linearized one) is not evaluated
    again. One stage function accumulated over the horizon (built in about 1 ms at N = 50;
    the same recursion written out stage by stage took 7.5 ms).
    """
    w = nx + nu + 1
    block = ca.Sparsity.dense(nx, w)
    if sparsity is not None:
        first = ca.DM(sparsity)[:, :w].sparsity()
        if ca.horzcat(*([ca.DM(first)] * N)).sparsity() == sparsity:
            block = first
    x, u, blk = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("blk", block)
    stage = ca.Function("affine_stage", [x, u, blk],
                        [ca.mtimes(blk[:, :nx], x) + ca.mtimes(blk[:, nx:nx + nu], u)
                         + blk[:, nx + nu]])
    acc = stage.mapaccum("affine_rollout_N", N)
    x_init, U = ca.SX.sym("x_init", nx), ca.SX.sym("U", N * nu)
    dyn = ca.SX.sym("dyn", ca.horzcat(*([ca.DM(block)] * N)).sparsity())
    X = ca.horzcat(x_init, acc(x_init, ca.reshape(U, nu, N), dyn))
    return ca.Function("affine_rollout", [x_init, U, dyn], [X], ["x_init", "U", "dyn"], ["X"])


def _separable(ocp: OCP) -> tuple[list[StageCost], list[StageCost], list[Any]]:
    """State-only stage terms, input-only stage terms, and every other cost term."""
    m = ocp.model
    state: list[StageCost] = []
    inp: list[StageCost] = []
    other: list[Any] = []
    for t in ocp.costs:
        if isinstance(t, StageCost):
            dx, du = ca.depends_on(t.residual, m.x), ca.depends_on(t.residual, m.u)
            if dx and not du:
                state.append(t)
            elif du and not dx:
                inp.append(t)
            else:
                other.append(t)
        elif isinstance(t, InputRateCost):
            other.append(t)
    return state, inp, other


def condensed_qp(ocp: OCP, x_init: ca.SX, ps: ca.SX, u_prev: ca.SX | None = None,
                 slack_min_l2: float = 0.0) -> CondensedQP:
    """The condensed QP of an affine OCP, as SX expressions.

    Args:
        ocp: A convex-QP OCP (:meth:`gmpc.ocp.OCP.is_qp`).
        x_init: Initial-state symbol ``(nx, 1)``.
        ps: Stage-parameter symbol ``(np, N + 1)``.
        u_prev: The last applied input ``(nu, 1)`` (input-rate terms), or ``None``.
        slack_min_l2: Least quadratic slack weight (see
            :meth:`~gmpc.backends.terms.TermFunctions.slack_penalty`).

    Returns:
        The :class:`CondensedQP`; ``U = [u_0; …; u_{N-1}]`` is the first ``N nu`` of ``w``.

    """
    N, m = ocp.horizon, ocp.model
    nu = m.nu
    state_terms, input_terms, other = _separable(ocp)
    terminal = [t for t in ocp.costs if isinstance(t, TerminalCost)]
    A_, B_, c_ = m.affine(m.f)
    outs = [A_, B_, c_]
    for t in state_terms + terminal:
        Ex, _, ex = m.affine(t.residual)
        outs += [Ex, ex]
    for t in input_terms:
        _, Eu, eu = m.affine(t.residual)
        outs += [Eu, eu]
    fn = ca.Function("pieces", [m.p], outs)
    stage = [fn(ps[:, k]) for k in range(N + 1)]
    ns, nt = len(state_terms), len(terminal)
    lifted = dict(ocp.weight_params)
    constant = {t.name: ocp.weight_at(t, None) for t in ocp.costs if t.name not in lifted}

    def weights(terms: list[Any], k: int) -> list[Any]:
        """The terms' weights at stage ``k`` (constants, or read from ``p_k``)."""
        return [ocp.weight_at(t, ps[:, k]) if t.name in lifted else constant[t.name]
                for t in terms]

    def pieces(k: int, first: int, count: int) -> list[tuple[Any, Any]]:
        return [(stage[k][3 + 2 * (first + i)], stage[k][4 + 2 * (first + i)])
                for i in range(count)]

    def state_cost(k: int) -> tuple[Any, Any]:
        """``(W_k, w_k)`` of the state terms at stage k (terminal terms at N)."""
        terms = (zip(pieces(k, ns, nt), weights(terminal, k), strict=True) if k == N
                 else zip(pieces(k, 0, ns), weights(state_terms, k), strict=True))
        Wk: Any = None
        wk: Any = None
        for (Ex, ex), W in terms:
            a, b = ca.mtimes([Ex.T, W, Ex]), ca.mtimes([Ex.T, W, ex])
            Wk, wk = (a, b) if Wk is None else (Wk + a, wk + b)
        if Wk is None:
            nx = m.nx
            return ca.SX(nx, nx), ca.SX(nx, 1)
        return Wk, wk

    A = [stage[k][0] for k in range(N)]
    B = [stage[k][1] for k in range(N)]
    xbar = [x_init]
    for k in range(N):
        xbar.append(ca.mtimes(A[k], xbar[k]) + stage[k][2])
    Wk = [state_cost(k) for k in range(N + 1)]
    # backward sweeps: the cost-to-go Hessians P_k and the adjoints λ_k of the free response
    P: list[Any] = [None] * (N + 1)
    lam: list[Any] = [None] * (N + 1)
    P[N] = Wk[N][0]
    lam[N] = ca.mtimes(Wk[N][0], xbar[N]) + Wk[N][1]
    for k in range(N - 1, 0, -1):
        P[k] = Wk[k][0] + ca.mtimes([A[k].T, P[k + 1], A[k]])
        lam[k] = ca.mtimes(Wk[k][0], xbar[k]) + Wk[k][1] + ca.mtimes(A[k].T, lam[k + 1])
    first_input = 3 + 2 * (ns + nt)
    diag, g, Y = [], [], []
    for i in range(N):
        V: Any = ca.SX(nu, nu)
        v: Any = ca.SX(nu, 1)
        for j, W in enumerate(weights(input_terms, i)):
            Eu, eu = stage[i][first_input + 2 * j], stage[i][first_input + 2 * j + 1]
            a, b = ca.mtimes([Eu.T, W, Eu]), ca.mtimes([Eu.T, W, eu])
            V, v = (a, b) if j == 0 else (V + a, v + b)
        Y.append(2 * ca.mtimes(B[i].T, P[i + 1]))
        diag.append(2 * V + ca.mtimes(Y[i], B[i]))
        g.append(2 * (ca.mtimes(B[i].T, lam[i + 1]) + v))
    # block column j below the diagonal, swept right to left: Z_j stacks the rows
    # i = j+1..N-1 of 2 B_iᵀ P_{i+1} Φ(i+1, j+1), Z_j = [Y_{j+1}; Z_{j+1}] A_{j+1},
    # and H_ij = (Z_j B_j)_i: one product per block column (the products of a row-by-row
    # sweep, entry for entry), O(N) symbolic calls
    cols: list[Any] = [ca.SX(N * nu, nu)] * N
    Z: Any = ca.SX(0, m.nx)
    for j in range(N - 2, -1, -1):
        Z = ca.mtimes(ca.vertcat(Y[j + 1], Z), A[j + 1])
        cols[j] = ca.vertcat(ca.SX((j + 1) * nu, nu), ca.mtimes(Z, B[j]))
    L = ca.horzcat(*cols)  # the upper triangle is its transpose, taken once
    H = ca.densify(L + L.T + ca.diagcat(*diag))
    c = ca.SX(0)
    for k in range(N + 1):
        terms = (zip(pieces(k, ns, nt), weights(terminal, k), strict=True) if k == N
                 else zip(pieces(k, 0, ns), weights(state_terms, k), strict=True))
        for (Ex, ex), W in terms:
            rx = ca.mtimes(Ex, xbar[k]) + ex
            c += ca.bilin(W, rx, rx)
    for k in range(N):
        for j, W in enumerate(weights(input_terms, k)):
            ru = stage[k][first_input + 2 * j + 1]
            c += ca.bilin(W, ru, ru)
    gvec = ca.vertcat(*g)

    # everything outside the separable pattern: differentiated once, exactly (quadratic)
    us = [ca.SX.sym(f"u{k}", nu) for k in range(N)]
    U = ca.vertcat(*us)
    xs = rollout(ocp, x_init, us, ps)
    tf = TermFunctions(ocp)
    rows = tf.constraint_rows(xs, us, ps, u_prev, _slack_maker())
    slack_syms = [blk.sym for blk in rows.slacks]
    w = ca.vertcat(U, *slack_syms) if slack_syms else U
    nw = int(w.numel())
    extra: Any = tf.slack_penalty(rows.slacks, slack_min_l2)
    if other:
        extra = extra + _other_cost(ocp, other, xs, us, ps, u_prev)
    if not isinstance(extra, int):
        He, ge = ca.hessian(extra, w)
        zero = ca.DM.zeros(nw)
        H = ca.densify(ca.diagcat(H, ca.SX(nw - N * nu, nw - N * nu)) + He)
        gvec = ca.vertcat(gvec, ca.SX(nw - N * nu, 1)) + ca.substitute(ge, w, zero)
        c = c + ca.substitute(extra, w, zero)
    G, lb, ub = rows.stacked()
    if G.numel():
        Amat = ca.densify(ca.jacobian(G, w))
        g0 = ca.substitute(G, w, ca.DM.zeros(nw))
        lba, uba = ca.DM(lb) - g0, ca.DM(ub) - g0
    else:
        Amat, lba, uba = ca.SX(0, nw), ca.SX(0, 1), ca.SX(0, 1)
    dyn = ca.horzcat(*[ca.horzcat(A[k], B[k], stage[k][2]) for k in range(N)])
    return CondensedQP(H, gvec, c, Amat, lba, uba, w, rows.slacks, xs, U, dyn)


def _slack_maker() -> Any:
    """``make_slack(n, stage)`` creating numbered SX slack symbols."""
    count = [0]

    def make(n: int, k: int) -> ca.SX:
        count[0] += 1
        return ca.SX.sym(f"s{k}_{count[0]}", n)

    return make


def _other_cost(ocp: OCP, other: list[Any], xs: list[Any], us: list[Any], ps: Any,
                u_prev: Any) -> Any:
    """The non-separable stage terms (cross residuals, input increments) summed."""
    sub = OCP(ocp.model, ocp.horizon, ocp.dt, costs=tuple(other), name=ocp.name)
    terms = TermFunctions(sub)
    total: Any = 0
    for k in range(ocp.horizon):
        total = total + terms.stage_cost(k, xs[k], us[k], ps[:, k], us[k - 1] if k else u_prev)
    return total
