r"""A structured QP step for long horizons: Riccati recursions inside an active-set loop.

The real-time iteration's QP (:mod:`gmpc.backends.rti`) of a stage-separable OCP (stage and
terminal costs, the dynamics, the input box: :attr:`gmpc.ocp.OCP.stage_separable`) is a
linear-quadratic control problem in the deviations ``(δx_k, δu_k)`` from the
linearization point ``(x̄, ū)``:

.. math::

    \min \sum_{k<N} \left( δz_kᵀ H_k δz_k + 2 h_kᵀ δz_k + c_k \right)
      + δx_Nᵀ Q_N δx_N + 2 q_Nᵀ δx_N + c_N
    \quad \text{s.t.} \quad δx_{k+1} = A_k δx_k + B_k δu_k + d_k,\ δx_0 = 0,\
    u_{lo} - ū_k \le δu_k \le u_{hi} - ū_k,

with ``δz = [δx; δu]``, the Gauss–Newton ``H_k = Σ J_kᵀ W J_k``, ``h_k = Σ J_kᵀ W r̄_k``,
``c_k = Σ r̄_kᵀ W r̄_k`` of the residual terms and the gaps ``d_k = f(x̄_k, ū_k) - x̄_{k+1}``.
For a fixed set of inputs held at a bound the problem is an equality-constrained LQR,
solved exactly in ``O(N)`` by one backward Riccati sweep and one forward sweep (the dense
condensed QP costs ``O(N³)`` to factorize: about 0.3 ms for DAQP at N = 50 here). The box
is handled by the primal–dual active-set method (semismooth Newton for a box-constrained
QP): after each solve an input component at a bound stays there while its gradient (from
one adjoint sweep) pushes outward, a free component that leaves the box is fixed at that
bound. The set that no longer changes satisfies the KKT conditions, so the result is the
QP's exact minimizer, the same as an active-set QP solver's up to rounding. The loop starts
from a set the caller gives (:meth:`RiccatiQP.step`: the RTI step passes the same SQP
iteration's final set of the previous control step, shifted by one stage) or from the
inputs at a bound in the linearization point (the shifted previous plan), so in
tracking it usually stops after one solve; the next sweeps run only while the set changes
(``casadi.Function.conditional``), up to a cap the caller sets (the RTI step: 15 for a warm
step, 30 for a cold one). If the set is still changing then, the call reports
``converged = 0`` and the caller solves the same QP with a general solver instead
(:class:`~gmpc.backends.rti.RTIStep` does, by :meth:`RiccatiQP.sparse_qp`: the same stage
data in multiple-shooting form). The primal–dual active-set method is not
globally convergent: it can cycle when the reduced Hessian is far from an M-matrix, which
happens on the Lie NMPC's saturated transients (measured on the bench's Fig. 5 start at
N = 50: 34 of 300 steps started from the plan's bounds, 10 from the previous step's sets);
GMPC and the Euler NMPC settled on every step measured.

Every sweep is one small SX function of a stage, run over the horizon by
``casadi.Function.mapaccum``, so the graph is built from a handful of stage functions (the
whole RTI controller builds in 50–60 ms of CPU at N = 50, its OCP included). Interpreted,
the sweeps are expanded into flat SX functions (about 500 operations per stage each, the
fastest to evaluate); for C (:mod:`gmpc.backends.codegen`) they stay chains of calls of the
stage functions, so the generated source stays small (about 1–2 s of ``cc -O2`` at N = 50).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from gmpc.ocp import OCP, StageCost, TerminalCost

__all__ = ["RiccatiQP", "unsupported_reason", "MAX_ACTIVE_SET_ITERATIONS", "KKT_TOL"]

#: Default cap of active-set sweeps (each one Riccati solve) before the call gives up and
#: reports ``converged = 0`` (:meth:`RiccatiQP.step`).
MAX_ACTIVE_SET_ITERATIONS = 10
#: Tolerance of the active-set tests: a bound violation (in the input's units) and the
#: sign of a bound's multiplier.
KKT_TOL = 1e-10
#: An input of the linearization point this close to a bound starts at the bound (a plan
#: from an interior-point fallback sits about 1e-9 inside).
WARM_TOL = 1e-6
#: Stand-in for an infinite input bound (inside the graph bounds are finite numbers).
_BIG = 1e20


def unsupported_reason(ocp: OCP) -> str | None:
    """Why the Riccati step cannot take ``ocp`` (``None`` when it can)."""
    if not ocp.stage_separable:
        return "it has terms that couple stages or general constraints"
    if any(not isinstance(t, (StageCost, TerminalCost)) for t in ocp.costs):
        return "it has cost terms other than stage and terminal residuals"
    return None


class RiccatiQP:
    """The Gauss–Newton QP of a stage-separable OCP solved by Riccati sweeps (MX graphs).

    Args:
        ocp: A stage-separable OCP (:func:`unsupported_reason` is ``None``).
        expand: Expand the sweeps over the horizon into flat SX functions (fastest
            interpreted; about 500 operations per stage each). ``False`` keeps them as
            chains of calls of the stage functions: the form to generate C from (a few
            kB of code instead of megabytes).
        clip: Also build the clipped end of an unsettled QP (:meth:`qp_function`'s
            ``clip``; a few ms of build at N = 50, so only when asked).

    Attributes:
        lo, hi: The input box ``(nu,)`` (``±1e20`` for no bound).

    """

    def __init__(self, ocp: OCP, expand: bool = True, clip: bool = False) -> None:
        why = unsupported_reason(ocp)
        if why is not None:
            raise ValueError(f"the Riccati QP step cannot take {ocp.name!r}: {why}")
        self.ocp = ocp
        m = ocp.model
        nx, nu = m.nx, m.nu
        self.N, self.nx, self.nu = ocp.horizon, nx, nu
        lo, hi = ocp.input_box
        self.lo = np.clip(np.asarray(lo, dtype=float), -_BIG, _BIG)
        self.hi = np.clip(np.asarray(hi, dtype=float), -_BIG, _BIG)
        z = ca.vertcat(m.x, m.u)
        nz = nx + nu
        # --- the linearization of one stage and of the terminal stage
        xn = ca.SX.sym("x_next", nx)
        H: Any = ca.SX(nz, nz)
        h: Any = ca.SX(nz, 1)
        c: Any = ca.SX(1, 1)
        for t in ocp.costs:
            if isinstance(t, StageCost):
                W = ocp.weight_at(t, m.p)
                J = ca.jacobian(t.residual, z)
                H, h = H + ca.mtimes([J.T, W, J]), h + ca.mtimes([J.T, W, t.residual])
                c = c + ca.bilin(W, t.residual, t.residual)
        Fz = ca.jacobian(m.f, z)
        self.lin = ca.Function(
            "rti_stage", [m.x, m.u, m.p, xn],
            [Fz[:, :nx], Fz[:, nx:], m.f - xn, H[:nx, :nx], H[:nx, nx:], H[nx:, nx:],
             h[:nx], h[nx:], c])
        Q: Any = ca.SX(nx, nx)
        q: Any = ca.SX(nx, 1)
        cN: Any = ca.SX(1, 1)
        for t in ocp.costs:
            if isinstance(t, TerminalCost):
                W = ocp.weight_at(t, m.p)
                J = ca.jacobian(t.residual, m.x)
                Q, q = Q + ca.mtimes([J.T, W, J]), q + ca.mtimes([J.T, W, t.residual])
                cN = cN + ca.bilin(W, t.residual, t.residual)
        self.lin_N = ca.Function("rti_terminal", [m.x, m.p], [Q, q, cN])
        # --- the sweeps (one stage each; mapped over the horizon)
        P, p = ca.SX.sym("P", nx, nx), ca.SX.sym("p", nx)
        A, B, d = ca.SX.sym("A", nx, nx), ca.SX.sym("B", nx, nu), ca.SX.sym("d", nx)
        Hxx, Hxu, Huu = ca.SX.sym("Hxx", nx, nx), ca.SX.sym("Hxu", nx, nu), ca.SX.sym("Huu", nu, nu)
        hx, hu = ca.SX.sym("hx", nx), ca.SX.sym("hu", nu)
        free, fix = ca.SX.sym("free", nu), ca.SX.sym("fix", nu)  # δu = free ⊙ v + fix
        Mf = ca.diag(free)
        Bf = ca.mtimes(B, Mf)
        dd = d + ca.mtimes(B, fix)
        Puu = ca.mtimes([Mf, Huu, Mf]) + ca.diag(1 - free) + ca.mtimes([Bf.T, P, Bf])
        Pd = ca.mtimes(P, dd) + p
        Qux = ca.mtimes(Mf, Hxu.T) + ca.mtimes([Bf.T, P, A])
        qu = free * (ca.mtimes(Huu, fix) + hu) + ca.mtimes(Bf.T, Pd)
        sol = ca.solve(Puu, ca.horzcat(Qux, qu))
        K, kff = -sol[:, :nx], -sol[:, nx]
        Pn = Hxx + ca.mtimes([A.T, P, A]) + ca.mtimes(Qux.T, K)
        pn = hx + ca.mtimes(Hxu, fix) + ca.mtimes(A.T, Pd) + ca.mtimes(Qux.T, kff)
        back = ca.Function("riccati_back", [P, p, A, B, d, Hxx, Hxu, Huu, hx, hu, free, fix],
                           [0.5 * (Pn + Pn.T), pn, K, kff])
        self._back = back.mapaccum("riccati_back_N", self.N, [0, 1], [0, 1])
        dx = ca.SX.sym("dx", nx)
        Ks, ks = ca.SX.sym("K", nu, nx), ca.SX.sym("k", nu)
        du = free * (ca.mtimes(Ks, dx) + ks) + fix
        fwd = ca.Function("riccati_fwd", [dx, Ks, ks, A, B, d, free, fix],
                          [ca.mtimes(A, dx) + ca.mtimes(B, du) + d, dx, du])
        self._fwd = fwd.mapaccum("riccati_fwd_N", self.N, [0], [0])
        self._fwd_clip: ca.Function | None = None
        if clip:
            lo_k, hi_k = ca.SX.sym("lo", nu), ca.SX.sym("hi", nu)
            du_c = ca.fmin(ca.fmax(du, lo_k), hi_k)  # the feedback law, kept in the box
            fwd_clip = ca.Function("riccati_fwd_clipped",
                                   [dx, Ks, ks, A, B, d, free, fix, lo_k, hi_k],
                                   [ca.mtimes(A, dx) + ca.mtimes(B, du_c) + d, dx, du_c])
            self._fwd_clip = fwd_clip.mapaccum("riccati_fwd_clipped_N", self.N, [0], [0])
        lam, dxs, dus = ca.SX.sym("lam", nx), ca.SX.sym("dx_k", nx), ca.SX.sym("du_k", nu)
        lam_n = ca.mtimes(Hxx, dxs) + ca.mtimes(Hxu, dus) + hx + ca.mtimes(A.T, lam)
        grad = ca.mtimes(Huu, dus) + ca.mtimes(Hxu.T, dxs) + hu + ca.mtimes(B.T, lam)
        cost = (ca.bilin(Hxx, dxs, dxs) + 2 * ca.bilin(Hxu, dxs, dus) + ca.bilin(Huu, dus, dus)
                + 2 * (ca.dot(hx, dxs) + ca.dot(hu, dus)))
        adj = ca.Function("riccati_adjoint", [lam, dxs, dus, A, B, Hxx, Hxu, Huu, hx, hu],
                          [lam_n, grad, cost])
        self._adj = adj.mapaccum("riccati_adjoint_N", self.N, [0], [0])
        if expand:
            self._back, self._fwd, self._adj = (f.expand() for f in
                                                (self._back, self._fwd, self._adj))
            if self._fwd_clip is not None:
                self._fwd_clip = self._fwd_clip.expand()
        self._build_iteration()

    # ------------------------------------------------------------------ graph pieces
    def _rev(self, M: Any, block: int) -> Any:
        """Column blocks of width ``block`` in reverse order (one indexing node)."""
        idx = [j for k in range(self.N - 1, -1, -1) for j in range(k * block, (k + 1) * block)]
        return M[:, idx]

    def _build_iteration(self) -> None:
        """One active-set iteration as an MX function, and its conditional repeat."""
        N, nx, nu = self.N, self.nx, self.nu
        S = ca.MX.sym
        data = [S("A", nx, nx * N), S("B", nx, nu * N), S("d", nx, N), S("Hxx", nx, nx * N),
                S("Hxu", nx, nu * N), S("Huu", nu, nu * N), S("hx", nx, N), S("hu", nu, N),
                S("QN", nx, nx), S("qN", nx), S("lo", nu, N), S("hi", nu, N)]
        A, B, d, Hxx, Hxu, Huu, hx, hu, QN, qN, lo, hi = data
        at_lo, at_hi = S("at_lo", nu, N), S("at_hi", nu, N)
        du_in, dx_in, conv_in = S("du", nu, N), S("dx", nx, N + 1), S("conv")
        cost_in, sweeps_in = S("cost"), S("sweeps")
        rv = self._rev

        def solve(clip: bool) -> tuple[Any, Any, Any, Any]:
            """One solve with the set ``(at_lo, at_hi)``: ``(δx, δu, cost, gradient)``.

            ``clip``: the forward sweep applies the feedback law kept in the box, a
            feasible point of the QP (the objective is that point's).
            """
            free = 1 - at_lo - at_hi
            fix = ca.if_else(at_lo, lo, 0) + ca.if_else(at_hi, hi, 0)
            out = self._back(QN, qN, rv(A, nx), rv(B, nu), rv(d, 1), rv(Hxx, nx), rv(Hxu, nu),
                             rv(Huu, nu), rv(hx, 1), rv(hu, 1), rv(free, 1), rv(fix, 1))
            K, kff = rv(out[2], nx), rv(out[3], 1)
            if clip:
                assert self._fwd_clip is not None
                xN, dxs, dus = self._fwd_clip(ca.MX.zeros(nx), K, kff, A, B, d, free, fix, lo,
                                              hi)
            else:
                xN, dxs, dus = self._fwd(ca.MX.zeros(nx), K, kff, A, B, d, free, fix)
            lamN = ca.mtimes(QN, xN[:, -1]) + qN
            _, g_rev, costs = self._adj(lamN, rv(dxs, 1), rv(dus, 1), rv(A, nx), rv(B, nu),
                                        rv(Hxx, nx), rv(Hxu, nu), rv(Huu, nu), rv(hx, 1),
                                        rv(hu, 1))
            # the objective of this solve (the stage terms from the same sweep)
            dxN = xN[:, -1]
            cost = ca.sum2(costs) + ca.bilin(QN, dxN, dxN) + 2 * ca.dot(qN, dxN)
            return ca.horzcat(dxs, dxN), dus, cost, rv(g_rev, 1)

        dx, dus, cost, g = solve(False)
        tol = KKT_TOL
        new_lo = ca.logic_or(at_lo * (g >= -tol), (1 - at_lo - at_hi) * (dus < lo - tol))
        new_hi = ca.logic_or(at_hi * (g <= tol), (1 - at_lo - at_hi) * (dus > hi + tol))
        conv = ca.mmin(ca.vec((new_lo == at_lo) * (new_hi == at_hi)))
        ins = [at_lo, at_hi, du_in, dx_in, conv_in, cost_in, sweeps_in, *data]
        names = ["at_lo", "at_hi", "du", "dx", "conv", "cost", "sweeps", "A", "B", "d", "Hxx",
                 "Hxu", "Huu", "hx", "hu", "QN", "qN", "lo", "hi"]
        outs = ["at_lo_out", "at_hi_out", "du_out", "dx_out", "conv_out", "cost_out",
                "sweeps_out"]
        it = ca.Function("active_set_iteration", ins,
                         [new_lo, new_hi, dus, dx, conv, cost, sweeps_in + 1], names, outs)
        keep = ca.Function("active_set_keep", ins,
                           [at_lo, at_hi, du_in, dx_in, conv_in, cost_in, sweeps_in], names,
                           outs)
        self._iterate = it
        # conv = 0: iterate once more; conv = 1: the set is final, pass it through
        self._repeat = ca.Function.conditional("active_set_repeat", [it], keep)
        # after the last sweep, a set still changing (conv = 0) can instead end in the
        # feasible point of one more solve with the feedback law kept in the box
        self._finish: ca.Function | None = None
        if self._fwd_clip is not None:
            dx_c, du_c, cost_c, _ = solve(True)
            clipped = ca.Function("active_set_clipped", ins,
                                  [at_lo, at_hi, du_c, dx_c, conv_in, cost_c, sweeps_in + 1],
                                  names, outs)
            self._finish = ca.Function.conditional("active_set_finish", [clipped], keep)

        self._data, self._names = data, names
        self._qp_functions: dict[tuple[int, bool], ca.Function] = {}
        self._lin_fn: ca.Function | None = None
        self._lin_map = self.lin.map(N)

    def qp_function(self, max_iterations: int, clip: bool = False) -> ca.Function:
        """The whole QP solve from a given active set, cached.

        ``(A, B, d, …, lo, hi, at_lo0, at_hi0) -> (δu, δx, cost, conv, at_lo, at_hi,
        sweeps)``. Starts from the given active set (``at_lo0`` / ``at_hi0``: 1 where an
        input is held at its lower / upper bound, ``(nu, N)``) and repeats the active-set
        iteration while the set changes, at most ``max_iterations`` times; returns the last
        set. ``clip``: when the set is still changing after them (``conv = 0``), one more
        solve whose forward sweep keeps the feedback law in the box returns a feasible
        point of the QP instead of the last (possibly infeasible) iterate (``conv`` stays
        0; it is not the minimizer).
        """
        key = (max_iterations, clip)
        if key in self._qp_functions:
            return self._qp_functions[key]
        N, nu = self.N, self.nu
        data = self._data
        at_lo0, at_hi0 = ca.MX.sym("at_lo0", nu, N), ca.MX.sym("at_hi0", nu, N)
        state = self._iterate(at_lo0, at_hi0, ca.MX.zeros(nu, N), ca.MX.zeros(self.nx, N + 1),
                              0, 0, 0, *data)
        for _ in range(max_iterations - 1):
            state = self._repeat(state[4], *state, *data)
        if clip:
            if self._finish is None:
                raise ValueError("this RiccatiQP was built without clip=True")
            state = self._finish(state[4], *state, *data)
        at_lo, at_hi, du, dx, conv, cost, sweeps = state
        tag = f"{max_iterations}_clipped" if clip else f"{max_iterations}"
        F = ca.Function(f"riccati_qp_{tag}", [*data, at_lo0, at_hi0],
                        [du, dx, cost, conv, at_lo, at_hi, sweeps],
                        [*self._names[7:], "at_lo0", "at_hi0"],
                        ["du", "dx", "cost", "conv", "at_lo", "at_hi", "sweeps"])
        self._qp_functions[key] = F
        return F

    # ------------------------------------------------------------------ the general QP
    def linearization(self) -> ca.Function:
        """``(x_init, X, U, Pm) -> (A, …, hi, c)``: the QP data of :meth:`step`, cached.

        The same linearization as :meth:`step` (``x_0`` replaced by ``x_init``, the input
        box shifted by ``U``), as one function: the data of :meth:`sparse_qp` and of the
        step-by-step path; ``c`` is the objective's constant (stage and terminal).
        """
        if self._lin_fn is not None:
            return self._lin_fn
        N, nx, nu = self.N, self.nx, self.nu
        x_init, X = ca.MX.sym("x_init", nx), ca.MX.sym("X", nx, N + 1)
        U, Pm = ca.MX.sym("U", nu, N), ca.MX.sym("Pm", self.ocp.model.np, N + 1)
        _, data, const = self._linearize(x_init, X, U, Pm)
        self._lin_fn = ca.Function("riccati_linearization", [x_init, X, U, Pm],
                                   [*data, const])
        return self._lin_fn

    def _linearize(self, x_init: Any, X: Any, U: Any, Pm: Any) -> tuple[Any, list[Any], Any]:
        """``(X_l, [A, B, d, Hxx, Hxu, Huu, hx, hu, QN, qN, lo, hi], c)`` along ``(X, U)``.

        ``X_l`` is ``X`` with ``x_0`` replaced by ``x_init``; ``lo, hi`` the input box
        shifted by ``U``; ``c`` the objective's constant (stage and terminal).
        """
        N = self.N
        Xl = ca.horzcat(x_init, X[:, 1:])
        A, B, d, Hxx, Hxu, Huu, hx, hu, c = self._lin_map(Xl[:, :N], U, Pm[:, :N], Xl[:, 1:])
        QN, qN, cN = self.lin_N(Xl[:, N], Pm[:, N])
        lo = ca.repmat(ca.DM(self.lo), 1, N) - U
        hi = ca.repmat(ca.DM(self.hi), 1, N) - U
        return Xl, [A, B, d, Hxx, Hxu, Huu, hx, hu, QN, qN, lo, hi], ca.sum2(c) + cN

    def sparse_qp(self, solver: str = "piqp", options: dict[str, Any] | None = None
                  ) -> tuple[Callable[..., dict[str, Any]], ca.Function]:
        """The same QP in multiple-shooting form for a general sparse QP solver.

        Decision vector ``δz = [δx_0; δu_0; …; δx_{N-1}; δu_{N-1}; δx_N]``; objective
        ``½ δzᵀ (2 blockdiag(H_k, Q_N)) δz + 2 [h_k; q_N]ᵀ δz``, rows
        ``A_k δx_k + B_k δu_k - δx_{k+1} = -d_k``, bounds ``δx_0 = 0`` and the shifted
        input box (``±1e20`` becomes no bound). Only the sparsity patterns are symbolic: the
        ``casadi.conic`` builds in a fraction of a millisecond (``casadi.qpsol`` on the
        whole OCP differentiates it and takes tens of ms at N = 50), so the QP of the
        steps whose active set does not settle is ready before the first such step, and
        the numbers are placed with numpy when one comes.

        Returns:
            ``(assemble, conic)``: ``assemble(A, …, hi)`` (the numeric outputs of
            :meth:`linearization`) gives the keyword arguments of ``conic`` (``h, g, a,
            lba, uba, lbx, ubx``), the ``casadi.conic`` of ``solver`` (``options`` its
            plugin options).
        """
        N, nx, nu = self.N, self.nx, self.nu
        w = nx + nu
        nz = N * w + nx
        h_sp = ca.diagcat(*([ca.DM.ones(w, w)] * N), ca.DM.ones(nx, nx)).sparsity()
        rows, cols = [], []
        for k in range(N):  # A_k, B_k in the stage's columns, -I in the next state's
            for r in range(nx):
                rows += [k * nx + r] * (w + 1)
                cols += [k * w + c for c in range(w)] + [(k + 1) * w + r]
        a_sp = ca.Sparsity.triplet(N * nx, nz, rows, cols)
        conic = ca.conic("riccati_sparse_qp", solver, {"h": h_sp, "a": a_sp}, options or {})
        # the nonzeros in the patterns' (column-major) order, gathered from per-stage blocks:
        # the matrices go in as sparse DMs (projecting a dense 260 x 260 matrix at N = 50
        # took milliseconds)
        hr, hc = (np.asarray(v) for v in h_sp.get_triplet())
        hk = hr // w  # stage (N: the terminal block)
        h_idx = (hk, hr - hk * w, hc - hk * w)
        ar, ac = (np.asarray(v) for v in a_sp.get_triplet())
        ak = ar // nx
        a_idx = (ak, ar - ak * nx, ac - ak * w)
        x_idx = np.concatenate([k * w + np.arange(nx) for k in range(N + 1)])
        u_idx = np.concatenate([k * w + nx + np.arange(nu) for k in range(N)])
        minus_eye = np.broadcast_to(-np.eye(nx), (N, nx, nx))

        def stages(M: np.ndarray, cols: int) -> np.ndarray:
            """``(rows, cols N)`` stage blocks side by side -> ``(N, rows, cols)``."""
            return M.reshape(M.shape[0], N, cols).transpose(1, 0, 2)

        def assemble(A: Any, B: Any, d: Any, Hxx: Any, Hxu: Any, Huu: Any, hx: Any, hu: Any,
                     QN: Any, qN: Any, lo: Any, hi: Any) -> dict[str, Any]:
            A, B, d, Hxx, Hxu, Huu, hx, hu, QN, qN, lo, hi = (
                np.asarray(v, dtype=float) for v in (A, B, d, Hxx, Hxu, Huu, hx, hu, QN, qN,
                                                     lo, hi))
            blocks = np.zeros((N + 1, w, w))
            xu = stages(Hxu, nu)
            blocks[:N, :nx, :nx], blocks[:N, :nx, nx:] = stages(Hxx, nx), xu
            blocks[:N, nx:, :nx], blocks[:N, nx:, nx:] = xu.transpose(0, 2, 1), stages(Huu, nu)
            blocks[N, :nx, :nx] = QN
            rows = np.concatenate([stages(A, nx), stages(B, nu), minus_eye], axis=2)
            g = 2 * np.concatenate([np.vstack([hx, hu]).T.ravel(), qN.ravel()])
            lbx, ubx = np.full(nz, -np.inf), np.full(nz, np.inf)
            lbx[x_idx[:nx]] = ubx[x_idx[:nx]] = 0.0  # δx_0 = 0
            lbx[u_idx] = np.where(lo <= -0.1 * _BIG, -np.inf, lo).T.ravel()
            ubx[u_idx] = np.where(hi >= 0.1 * _BIG, np.inf, hi).T.ravel()
            rhs = -d.T.ravel()
            return {"h": ca.DM(h_sp, 2 * blocks[h_idx]), "g": g,
                    "a": ca.DM(a_sp, rows[a_idx]), "lba": rhs, "uba": rhs, "lbx": lbx,
                    "ubx": ubx}

        return assemble, conic

    # ------------------------------------------------------------------ one QP step
    def step(self, x_init: Any, X: Any, U: Any, Pm: Any,
             max_iterations: int = MAX_ACTIVE_SET_ITERATIONS,
             warm: tuple[Any, Any, Any] | None = None, clip: bool = False) -> tuple[Any, ...]:
        """One Gauss–Newton step from ``(X, U)`` (``x_0`` replaced by ``x_init``), as MX.

        Args:
            x_init: ``(nx, 1)``.
            X: Linearization states ``(nx, N + 1)``.
            U: Linearization inputs ``(nu, N)``.
            Pm: Stage parameters ``(np, N + 1)``.
            max_iterations: Active-set iterations at most.
            warm: ``(valid, at_lo, at_hi)``: the active set to start from where ``valid``
                is 1 (e.g. the same SQP iteration's final set of the previous control
                step, shifted by one stage); ``None`` or ``valid = 0``: the inputs ``U``
                holds at a bound.
            clip: A set still changing after ``max_iterations`` ends in a feasible point
                (see :meth:`qp_function`).

        Returns:
            ``(X_new, U_new, cost, converged, at_lo, at_hi, sweeps)``: the QP's minimizer
            as a trajectory (the states of the linearized dynamics), its Gauss–Newton
            objective, 1 when the active set settled (0: the result is not the QP's
            minimizer), the last active set ``(nu, N)`` each and the number of
            active-set sweeps (Riccati solves) it took.

        """
        Xl, data, const = self._linearize(x_init, X, U, Pm)
        lo, hi = data[10], data[11]
        solve = self.qp_function(max_iterations, clip)
        start: tuple[Any, Any] = (lo >= -WARM_TOL, hi <= WARM_TOL)  # U's bounds
        if warm is not None:  # given, where valid: ``warm = (valid, at_lo, at_hi)``
            start = (ca.if_else(warm[0], warm[1], start[0]),
                     ca.if_else(warm[0], warm[2], start[1]))
        du, dx, cost, conv, at_lo, at_hi, sweeps = solve(*data, *start)
        return Xl + dx, U + du, cost + const, conv, at_lo, at_hi, sweeps
