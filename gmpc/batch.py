"""Batch Monte Carlo: many independent closed loops stepped together.

:func:`batch_closed_loop` runs ``B`` closed loops of one convex spec on the same reference
from ``B`` start poses. Per control step it makes ONE call of the compiled CasADi QP mapped
over the batch (``Function.map``, threads) and ONE batched numpy update of all plants, so
the per-step Python overhead is paid once for the batch instead of once per run.

What differs from :func:`gmpc.closed_loop`: a mapped CasADi function does not expose the
per-instance solver statistics, so each solution is checked a posteriori — finite and
within the input bounds (to 1e-9) — and a solution failing the check is recorded as
``numerical_error`` and replaced by the reference input (the fallback of
:class:`~gmpc.controllers.MPC` without a stored plan). Inputs and trajectories equal the
one-by-one closed loops (tested to 1e-6).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

import problems
from analysis import metrics
from gmpc.backends import compile_problem
from gmpc.backends.buffers import bind
from gmpc.backends.casadi_backend import CasadiProblem, quiet_stdout
from gmpc.errors import ValidationError, check_positive
from gmpc.lie import se2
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
                      threads: int = 2) -> BatchResult:
    """Run ``len(starts)`` GMPC-type closed loops on the exact kinematic plant at once.

    Args:
        spec: A convex spec on the CasADi backend with a condensed QP solver.
        reference: The shared reference.
        starts: Start poses ``(B, 3)`` ``(x, y, θ)``.
        steps: Steps per run (default the reference length).
        threads: Threads of the mapped solver call.

    Returns:
        The :class:`BatchResult`.
    """
    r = spec.resolved()
    if r.backend != "casadi" or not spec.is_convex:
        raise ValidationError("spec", "batch_closed_loop needs a convex spec on the casadi "
                                      f"backend, got {r.formulation}/{r.backend}")
    if r.input_lag > 0:
        raise ValidationError("input_lag", "batch_closed_loop runs lag-free models only; "
                                           "use closed_loop for a spec with an input lag")
    starts = np.atleast_2d(np.asarray(starts, dtype=float))
    poses = np.stack([as_pose(s, "starts") for s in starts])
    B = len(poses)
    T = reference.steps if steps is None else check_positive("steps", steps, integer=True)
    if T > reference.steps:
        raise ValidationError("steps", f"{T} exceeds the reference length {reference.steps}")
    P = compile_problem(r)
    if not isinstance(P, CasadiProblem) or P.transcription != "condensed":
        raise ValidationError("solver", f"{r.solver!r} does not use the condensed QP; use e.g. "
                                        "daqp, qpoases or osqp")
    form = problems.get(r.formulation)
    robot = get_robot(r.robot)
    N, nx, nu = r.horizon, P.nx, P.nu
    params_all = form.reference_params(reference)
    params_all = np.vstack([params_all, np.repeat(params_all[-1:], N, axis=0)])
    u_d_all = np.vstack([reference.u_d, np.repeat(reference.u_d[-1:], N, axis=0)])
    ref_inv = se2.inverse(reference.poses)
    Fm = P.S.map(B, "thread", threads)
    ins = {n: np.zeros((B, Fm.size1_in(i))) for i, n in enumerate(Fm.name_in())}
    outs = {n: np.zeros((B, P.S.size1_out(i))) for i, n in enumerate(Fm.name_out())}
    ins["lbx"][:], ins["ubx"][:] = P._in["lbx"], P._in["ubx"]
    with quiet_stdout():
        buf, ev = bind(Fm, [ins[n] for n in Fm.name_in()], [outs[n] for n in Fm.name_out()])
    lo, hi = np.array(r.u_min), np.array(r.u_max)
    pose_log = np.empty((B, T, 3))
    u_log = np.empty((B, T, 2))
    failed = np.zeros((B, T), dtype=bool)
    first = True
    t0 = time.perf_counter()
    for k in range(T):
        pose_log[:, k] = se2.to_xytheta(poses)
        x_init = se2.log(ref_inv[k] @ poses)  # (B, 3)
        ins["p"][:, :nx] = x_init
        ins["p"][:, nx:] = params_all[k:k + N + 1].ravel()
        if first:
            ins["x0"][:] = u_d_all[k:k + N].ravel()
            with quiet_stdout():
                ev()
            first = False
        else:
            ev()
        w = outs["x"].reshape(B, N, nu)
        u = w[:, 0].copy()
        bad = ~np.all(np.isfinite(w.reshape(B, -1)), axis=1)
        bad |= np.any((u < lo - 1e-9) | (u > hi + 1e-9), axis=1)
        u[bad] = u_d_all[k]
        failed[:, k] = bad
        # warm start: the shifted plan
        ins["x0"][:, :-nu] = outs["x"][:, nu:]
        ins["x0"][:, -nu:] = outs["x"][:, -nu:]
        u = np.clip(u, robot.u_min, robot.u_max)
        u_log[:, k] = u
        zeta = np.stack([u[:, 0], np.zeros(B), u[:, 1]], -1) * reference.dt
        poses = poses @ se2.exp(zeta)
    wall = time.perf_counter() - t0
    ref_xyt = reference.xytheta[:T]
    return BatchResult(
        pose=pose_log, u=u_log, e_p=metrics.position_error(pose_log, ref_xyt[None]),
        e_R=metrics.heading_error(pose_log, ref_xyt[None]), failed=failed, wall_s=wall,
        dt=reference.dt)
