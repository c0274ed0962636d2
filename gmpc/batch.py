"""Batch Monte Carlo: many independent closed loops stepped together.

:func:`batch_closed_loop` runs ``B`` closed loops of one convex spec (or of any formulation
with the fused real-time iteration, solver ``rti``, :mod:`gmpc.backends.rti`) on the same
reference from ``B`` start poses. Per control step it makes ONE call of the compiled
CasADi step mapped over the batch (``Function.map``, threads; serial for the step
compiled to C) and ONE batched numpy update of all plants, so the per-step Python
overhead is paid once for the batch instead of once per run. The batch is shared by
``workers`` processes (both cores by default), forked after the problem is compiled.

What differs from :func:`gmpc.closed_loop`: a mapped CasADi function does not expose the
per-instance solver statistics, so each solution is checked a posteriori — finite and
within the input bounds (to 1e-9) — and a solution failing the check is recorded as
``numerical_error`` and replaced by the reference input clipped to the input bounds (the
fallback of :class:`~gmpc.controllers.MPC` without a stored plan; a batch has no rate
limit). Inputs and trajectories equal the
one-by-one closed loops (tested to 1e-6).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

import problems
from gmpc import metrics
from gmpc.backends.buffers import bind
from gmpc.backends.casadi_backend import CasadiProblem, quiet_stdout
from gmpc.backends.rti import RTIProblem
from gmpc.compile import compile_problem
from gmpc.controllers.window import ReferenceWindows
from gmpc.errors import ValidationError, check_positive
from gmpc.lie import se2
from gmpc.lie._ops import NUMPY, one_minus_cos_over_sq, sinc
from gmpc.references import Reference, as_pose
from gmpc.robots import get_robot
from gmpc.spec import Spec

__all__ = ["BatchResult", "batch_closed_loop"]


@dataclass
class BatchResult:
    """Arrays of a batch of closed loops (``B`` runs x ``T`` steps).

    Attributes:
        pose: Measured ``(x, y, θ)`` before each control, ``(B, T, 3)``.
        u: Applied inputs ``(B, T, 2)``.
        e_p: Position errors (m), ``(B, T)``.
        e_R: Heading errors (rad), ``(B, T)``.
        failed: Solutions rejected by the a-posteriori check, ``(B, T)`` bool.
        wall_s: Wall time of the whole batch (s).
        dt: Control period (s).
    """

    pose: np.ndarray
    u: np.ndarray
    e_p: np.ndarray
    e_R: np.ndarray
    failed: np.ndarray
    wall_s: float
    dt: float

    def summary(self, ss_last: float = 2.0) -> dict[str, Any]:
        """Per-run metrics as arrays of length B, plus runs per second."""
        return {
            "e_p_rmse": metrics.rmse(self.e_p), "e_R_rmse": metrics.rmse(self.e_R),
            "e_p_ss": metrics.steady_state(self.e_p, self.dt, ss_last),
            "e_R_ss": metrics.steady_state(self.e_R, self.dt, ss_last),
            "failures": self.failed.sum(axis=1),
            "runs_per_s": self.pose.shape[0] / self.wall_s,
        }


def batch_closed_loop(spec: Spec, reference: Reference, starts: Any, steps: int | None = None,
                      threads: int = 1, workers: int | None = None) -> BatchResult:
    """Run ``len(starts)`` GMPC-type closed loops on the exact kinematic plant at once.

    Args:
        spec: A convex spec on the CasADi backend with a condensed QP solver.
        reference: The shared reference.
        starts: Start poses ``(B, 3)`` ``(x, y, θ)``.
        steps: Steps per run (default the reference length).
        threads: Threads of the mapped solver call within one worker.
        workers: Processes sharing the batch (default: the CPU count, at most 2 and at
            most B). The problem is compiled once, before the workers are forked, so
            none rebuilds it; each steps its share of the runs and sends its arrays back.
            ``1`` (or a platform without ``fork``, or a daemonic process such as a
            process-pool worker) runs in this process.

    Returns:
        The :class:`BatchResult`; ``wall_s`` covers the whole batch, workers included.
    """
    r = spec.resolved()
    if r.backend != "casadi" or not (spec.is_convex or r.solver == "rti"):
        raise ValidationError("spec", "batch_closed_loop needs a convex spec on the casadi "
                                      "backend, or the solver 'rti', got "
                                      f"{r.formulation}/{r.backend}/{r.solver}")
    if r.record_predictions:
        raise ValidationError("record_predictions", "batch_closed_loop keeps no predicted "
                                                    "horizons; use closed_loop")
    if r.input_lag > 0:
        raise ValidationError("input_lag", "batch_closed_loop runs lag-free models only; "
                                           "use closed_loop for a spec with an input lag")
    check_positive("threads", threads, integer=True)
    if workers is not None:
        check_positive("workers", workers, integer=True)
    starts = np.atleast_2d(np.asarray(starts, dtype=float))
    poses = np.stack([as_pose(s, "starts") for s in starts])
    B = len(poses)
    T = reference.steps if steps is None else check_positive("steps", steps, integer=True)
    if T > reference.steps:
        raise ValidationError("steps", f"{T} exceeds the reference length {reference.steps}")
    # the same compiled problem and fused step as MPC: the formulation's initial state,
    # the QP data and the solve in one function, here mapped over the batch
    if r.constraints or r.costs:
        raise ValidationError("constraints", "batch_closed_loop runs specs without "
                                             "constraints; use closed_loop")
    form = problems.get(r.formulation)
    P = compile_problem(r)
    P.bind_initial_state(lambda X, Ri: form.initial_state(X, None, Ri))
    if isinstance(P, RTIProblem):
        def job(chunk: np.ndarray) -> BatchResult:
            return _batch_rti(P, form, r, reference, chunk, T, threads)
    else:
        fs = P.fused_step if isinstance(P, CasadiProblem) else None
        if fs is None or not isinstance(P, CasadiProblem):
            raise ValidationError("solver", f"{r.solver!r} has no fused QP step; use a CasADi "
                                            "QP solver, e.g. daqp, qpoases or osqp")
        if P.ocp.needs_u_prev:
            raise ValidationError("spec", "batch_closed_loop runs OCPs without input-rate "
                                          "terms")

        def job(chunk: np.ndarray) -> BatchResult:
            return _batch_fused(P, fs, form, r, reference, chunk, T, threads)
    n = min(B, workers if workers is not None else min(2, os.cpu_count() or 1))
    # a daemonic process (a worker of a process pool) may not start children: run here
    if n > 1 and "fork" in mp.get_all_start_methods() and not mp.current_process().daemon:
        return _in_workers(job, poses, n)
    return job(poses)


def _unicycle_step(poses: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """``poses @ Exp([μ, 0, ω] dt)`` for a batch: poses ``(B, 3, 3)``, inputs ``(B, 2)``.

    :func:`gmpc.lie.se2.exp` written out for a twist without lateral velocity: the same
    operations in the same order (so the same numbers to the last bit, as the one-by-one
    plant's), without the general function's dispatch; about 40 us less per batch step.
    """
    th, d = u[:, 1] * dt, u[:, 0] * dt
    a, b = sinc(NUMPY, th), th * one_minus_cos_over_sq(NUMPY, th)  # se2.exp's V(θ) entries
    c, s = np.cos(th), np.sin(th)
    E = np.zeros_like(poses)
    # the translation V(θ) [d, 0] as se2.exp writes it (the zero lateral terms included:
    # ``+ a * 0.0`` turns a -0.0 into 0.0 there too)
    E[:, 0, 0], E[:, 0, 1], E[:, 0, 2] = c, -s, a * d - b * 0.0
    E[:, 1, 0], E[:, 1, 1], E[:, 1, 2] = s, c, b * d + a * 0.0
    E[:, 2, 2] = 1.0
    return poses @ E


def _worker(job: Callable[[np.ndarray], BatchResult], chunk: np.ndarray, conn: Any) -> None:
    try:
        conn.send(job(chunk))
    except BaseException as exc:  # noqa: BLE001 (sent back and raised in the parent)
        conn.send(RuntimeError(f"batch worker failed: {type(exc).__name__}: {exc}"))
    finally:
        conn.close()


def _in_workers(job: Callable[[np.ndarray], BatchResult], poses: np.ndarray,
                n: int) -> BatchResult:
    """``job`` over ``n`` contiguous shares of ``poses``: n - 1 forked processes and this one.

    The children inherit the compiled problem (fork); their results come back through
    pipes and are stacked in the order of ``poses``. A child that fails or dies raises
    here, naming it; no partial batch is returned.
    """
    t0 = time.perf_counter()
    shares = np.array_split(poses, n)
    ctx = mp.get_context("fork")
    children = []
    for share in shares[1:]:
        recv, send = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_worker, args=(job, share, send), daemon=True)
        proc.start()
        send.close()
        children.append((proc, recv))
    parts: list[BatchResult] = []
    try:
        parts.append(job(shares[0]))
        for proc, recv in children:
            try:
                out = recv.recv()
            except EOFError as exc:
                proc.join()
                raise RuntimeError(f"batch worker {proc.pid} died (exit code "
                                   f"{proc.exitcode})") from exc
            if isinstance(out, BaseException):
                raise out
            parts.append(out)
    finally:
        for proc, recv in children:
            recv.close()
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()
    return BatchResult(
        pose=np.concatenate([p.pose for p in parts]), u=np.concatenate([p.u for p in parts]),
        e_p=np.concatenate([p.e_p for p in parts]), e_R=np.concatenate([p.e_R for p in parts]),
        failed=np.concatenate([p.failed for p in parts]), wall_s=time.perf_counter() - t0,
        dt=parts[0].dt)


def _batch_fused(P: CasadiProblem, fs: Any, form: Any, r: Spec, reference: Reference,
                 poses: np.ndarray, T: int, threads: int) -> BatchResult:
    """:func:`batch_closed_loop` of a convex spec: the fused QP step mapped over the batch."""
    B = len(poses)
    robot = get_robot(r.robot)
    N, nu = r.horizon, P.nu
    ref = ReferenceWindows(form, reference, N)
    # generated C is mapped serially (its memory checkout is not thread-safe)
    Fm = (fs.F.map(B, "thread", threads) if threads > 1 and not fs.compiled
          else fs.F.map(B, "serial"))
    ins = [np.zeros((B, Fm.size1_in(i))) for i in range(Fm.n_in())]
    outs = [np.zeros((B, Fm.size1_out(i))) for i in range(Fm.n_out())]
    pose_in, ref_in, par_in, w0_in = ins[:4]
    for i, name in enumerate(Fm.name_in()):  # the problem's data: the same for every run
        if name in ("theta", "lbx", "ubx"):
            ins[i][:] = getattr(fs, name)
    w_out = outs[0]
    with quiet_stdout():
        buf, ev = bind(Fm, ins, outs)
    lo, hi = P.u_min, P.u_max
    core, block = P.nw_core, fs.block
    pose_hist = np.empty((B, T, 3, 3))  # converted to (x, y, θ) once, after the loop
    u_log = np.empty((B, T, 2))
    failed = np.zeros((B, T), dtype=bool)
    first = True
    t0 = time.perf_counter()
    for k in range(T):
        pose_hist[:, k] = poses
        pose_in[:] = poses.reshape(B, 9)
        ref_in[:] = ref.ref_inv[k].ravel()
        par_in[:] = ref.params[k:k + N + 1].ravel()
        if first:  # cold start: the reference inputs and the formulation's state guess
            u_cold = ref.u_d[k:k + N]
            for b in range(B):
                x0 = fs.x_init(poses[b], ref.ref_inv[k])
                w0_in[b] = P._pack(form.initial_guess(x0, ref.params[k:k + N + 1]), u_cold)
            with quiet_stdout():
                ev()
            first = False
        else:
            ev()
        w = w_out[:, :core]
        u = w[:, :block][:, -nu:].copy()  # u_0: the first block's inputs
        bad = ~np.all(np.isfinite(w), axis=1)
        bad |= np.any((u < lo - 1e-9) | (u > hi + 1e-9), axis=1)
        u[bad] = np.clip(ref.u_d[k], lo, hi)  # the fallback keeps the spec's bounds
        failed[:, k] = bad
        # warm start: the shifted plan (as FusedStep.shift_guess)
        w0_in[:, :core - block] = w_out[:, block:core]
        w0_in[:, core - block:core] = w_out[:, core - block:core]
        u = np.clip(u, robot.u_min, robot.u_max)
        u_log[:, k] = u
        poses = _unicycle_step(poses, u, reference.dt)
    pose_log = se2.to_xytheta(pose_hist)
    wall = time.perf_counter() - t0
    ref_xyt = reference.xytheta[:T]
    return BatchResult(
        pose=pose_log, u=u_log, e_p=metrics.position_error(pose_log, ref_xyt[None]),
        e_R=metrics.heading_error(pose_log, ref_xyt[None]), failed=failed, wall_s=wall,
        dt=reference.dt)



def _batch_rti(P: RTIProblem, form: Any, r: Spec, reference: Reference, poses: np.ndarray,
               T: int, threads: int) -> BatchResult:
    """:func:`batch_closed_loop` of the fused real-time iteration (solver ``rti``).

    The warm and the cold step of :class:`~gmpc.backends.rti.RTIStep` mapped over the
    batch; each run's trajectory is shifted inside the call (``shift = 1``) as in
    :class:`~gmpc.controllers.MPC`. A run whose step fails the a-posteriori check gets
    the reference input and is restarted cold at its next step.
    """
    fs = P.fused_step
    if fs is None:
        raise ValidationError("solver", "the rti step could not be fused for this formulation")
    if P.ocp.needs_u_prev:
        raise ValidationError("spec", "batch_closed_loop runs OCPs without input-rate terms")
    B = len(poses)
    robot = get_robot(r.robot)
    N, nx, nu = r.horizon, P.nx, P.nu
    ref = ReferenceWindows(form, reference, N)
    warm_fn, cold_fn, is_c = fs.batch_functions()
    # Interpreted: one map over the batch with CasADi's threads. Compiled to C: the
    # generated code's memory checkout is not thread-safe, so the batch is cut into
    # ``threads`` chunks, each a serial map of its own copy of the library, run in
    # Python threads (the call releases the GIL).
    n_chunks = max(1, min(threads, B)) if is_c else 1
    cuts = np.linspace(0, B, n_chunks + 1).astype(int)
    chunks = [(int(a), int(b)) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
    fns = [(warm_fn, cold_fn)] + [fs.batch_functions(i)[:2] for i in range(1, n_chunks)]

    def mapped(fn: Any, n: int) -> Any:
        return fn.map(n, "serial") if is_c else fn.map(n, "thread", threads)

    maps = {"warm": [mapped(f[0], b - a) for f, (a, b) in zip(fns, chunks, strict=True)],
            "cold": [mapped(f[1], b - a) for f, (a, b) in zip(fns, chunks, strict=True)]}
    Fw = maps["warm"][0]
    ins = [np.zeros((B, Fw.size1_in(i))) for i in range(Fw.n_in())]
    outs = [np.zeros((B, Fw.size1_out(i))) for i in range(Fw.n_out())]
    pose_in, ref_in, par_in, z0_in, shift_in = ins[:5]
    ins[Fw.name_in().index("theta")][:] = fs.theta  # the weights: the same for every run
    z_out = outs[0]
    # one set of bound buffers at a time: two live buffers of threaded maps that share
    # inner functions crashed CasADi 3.8 here; a cold step (rare) rebinds
    bound: dict[str, list[Any]] = {}
    pool = ThreadPoolExecutor(n_chunks - 1) if n_chunks > 1 else None

    def evaluate(which: str) -> None:
        if which not in bound:
            bound.clear()
            with quiet_stdout():
                bound[which] = [bind(F, [x[a:b] for x in ins], [o[a:b] for o in outs])
                                for F, (a, b) in zip(maps[which], chunks, strict=True)]
        bufs = bound[which]
        z_out[:] = np.nan  # an instance the call did not finish stays NaN
        futures = [pool.submit(ev) for _, ev in bufs[1:]] if pool is not None else []
        bufs[0][1]()
        for fut in futures:
            fut.result()
        if fs.structured:  # the Riccati step: unsettled instances by the QP, as one by one
            unsettled = outs[3][:, 0] != 1.0 if P.unsettled != "clip" else False
            for b in np.flatnonzero(unsettled | ~np.isfinite(outs[2][:, 0])):
                res = fs.qp_step(poses[b], ref.ref_inv[k], window, ins[3][b],
                                 bool(ins[4][b, 0]), which == "cold", ins[6][b])
                z_out[b] = np.concatenate([res.x.ravel(), res.u.ravel()])
        if is_c and any(buf.ret() != 0 for buf, _ in bufs):
            # the C map stops at a failed QP (and its return code is not reliable for
            # the instances it finished): re-run the unfinished ones one by one
            one = warm_fn if which == "warm" else cold_fn
            for b in np.flatnonzero(~np.all(np.isfinite(z_out), axis=1)):
                _, ev_b = bind(one, [a[b] for a in ins], [o[b] for o in outs])
                ev_b()
            bound.clear()

    lo, hi = P.u_min, P.u_max
    iu = (N + 1) * nx  # u_0 in the trajectory z = [x_0..x_N, u_0..u_{N-1}]
    pose_hist = np.empty((B, T, 3, 3))  # converted to (x, y, θ) once, after the loop
    u_log = np.empty((B, T, 2))
    failed = np.zeros((B, T), dtype=bool)
    cold = np.ones(B, dtype=bool)
    t0 = time.perf_counter()
    for k in range(T):
        pose_hist[:, k] = poses
        pose_in[:] = poses.reshape(B, 9)
        ref_in[:] = ref.ref_inv[k].ravel()
        window = ref.params[k:k + N + 1]
        par_in[:] = window.ravel()
        if cold.any():  # the first step (and runs after a failure): cold guess, cold step
            for b in np.flatnonzero(cold):
                x0 = fs.x_init(poses[b], ref.ref_inv[k])
                z0_in[b, :iu] = form.initial_guess(x0, window).ravel()
                z0_in[b, iu:] = ref.u_d[k:k + N].ravel()
                shift_in[b] = 0.0
            with quiet_stdout():
                evaluate("cold" if cold.all() else "warm")
        else:
            evaluate("warm")
        z = z_out
        u = z[:, iu:iu + nu].copy()
        bad = ~np.all(np.isfinite(z), axis=1)
        bad |= np.any((u < lo - 1e-9) | (u > hi + 1e-9), axis=1)
        u[bad] = np.clip(ref.u_d[k], lo, hi)  # the fallback keeps the spec's bounds
        failed[:, k] = bad
        cold = bad
        z0_in[:] = z
        if fs.structured:  # the Riccati step's active sets, as RTIStep.shift_guess
            ins[7][:] = outs[5]
        shift_in[:] = 1.0
        u = np.clip(u, robot.u_min, robot.u_max)
        u_log[:, k] = u
        poses = _unicycle_step(poses, u, reference.dt)
    pose_log = se2.to_xytheta(pose_hist)
    wall = time.perf_counter() - t0
    if pool is not None:
        pool.shutdown()
    ref_xyt = reference.xytheta[:T]
    return BatchResult(
        pose=pose_log, u=u_log, e_p=metrics.position_error(pose_log, ref_xyt[None]),
        e_R=metrics.heading_error(pose_log, ref_xyt[None]), failed=failed, wall_s=wall,
        dt=reference.dt)
