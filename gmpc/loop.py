"""The closed loop: controller + plant + reference -> RunRecord."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from gmpc import kinds as constraint_decls
from gmpc.controllers.base import Controller
from gmpc.errors import CollisionWarning, StallWarning, ValidationError, check_positive
from gmpc.horizons import PredictionRecorder, horizon_of
from gmpc.lie import se2
from gmpc.plants import Plant
from gmpc.record import RunRecord
from gmpc.references import Reference, as_pose

__all__ = ["closed_loop"]


def closed_loop(
    controller: Controller,
    plant: Plant,
    reference: Reference,
    steps: int | None = None,
    start: Any = None,
    progress: bool = False,
    meta: dict[str, Any] | None = None,
    predictions: bool | None = None,
) -> RunRecord:
    """Run ``controller`` on ``plant`` along ``reference``.

    At each step ``k``: measure the pose, ask the controller for ``u``, apply it (the
    plant saturates), record. The controller is reset first; the plant is reset to
    ``start`` if given, else it starts where it is.

    Args:
        controller: Any :class:`~gmpc.controllers.Controller`.
        plant: A :class:`~gmpc.plants.Plant`.
        reference: The reference; its ``dt`` must equal the plant's.
        steps: Steps to run (default the reference length; at most that).
        start: Start pose ``(x, y, θ)`` or 3x3, or ``None`` to keep the plant's pose.
        progress: Show a tqdm progress bar.
        meta: Extra metadata stored on the record.
        predictions: Keep every step's plan and predicted poses
            (:attr:`RunRecord.predictions <gmpc.record.RunRecord.predictions>`,
            :mod:`gmpc.horizons`); ``None`` = the controller spec's
            ``record_predictions`` (off for a controller without a spec). A controller
            without a horizon (a feedback law) gives NaN rows with N = 0.

    Returns:
        The :class:`~gmpc.record.RunRecord`.

    """
    T = reference.steps if steps is None else check_positive("steps", steps, integer=True)
    if T > reference.steps:
        raise ValidationError("steps", f"{T} exceeds the reference length {reference.steps}; "
                                       "use a longer reference or fewer steps")
    if not np.isclose(plant.dt, reference.dt, rtol=1e-9, atol=0):
        raise ValidationError("dt", f"plant dt {plant.dt} s != reference dt {reference.dt} s")
    if start is not None:
        as_pose(start, "start")  # (x, y, θ) or an SE(2) matrix: checked before any work
        spec = getattr(controller, "spec", None)
        if spec is not None:  # a start inside a declared obstacle: refused before a step
            spec.check_start(start)
        plant.reset(start)
    controller.reset()
    pose = np.empty((T, 3))
    u, u_cmd = np.empty((T, 2)), np.empty((T, 2))
    status = np.empty(T, dtype=object)
    fallback = np.empty(T, dtype=object)
    saturated = np.zeros(T, dtype=bool)
    solve_t, solver_t = np.empty(T), np.empty(T)
    iters = np.empty(T, dtype=int)
    slack = np.zeros(T)
    kkt = np.full(T, np.nan)
    soft = False
    start_pose = plant.pose.copy()
    if predictions is None:
        predictions = bool(getattr(getattr(controller, "spec", None), "record_predictions",
                                   False))
    recorder = PredictionRecorder(T, horizon_of(controller)) if predictions else None
    predict = getattr(controller, "prediction", None) if predictions else None
    it = range(T)
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(it, desc=getattr(controller, "name", "run"), leave=False)
    for k in it:
        X = plant.pose
        pose[k] = se2.to_xytheta(X)
        cmd = controller(k, X)
        info = controller.info
        plant.step(cmd)
        u_cmd[k], u[k], saturated[k] = cmd, plant.applied, plant.saturated
        status[k], fallback[k] = info.status.value, info.fallback
        solve_t[k], solver_t[k], iters[k] = info.wall_time_s, info.solver_time_s, info.iterations
        if recorder is not None and callable(predict):
            recorder.record(k, predict())
        res = getattr(controller, "last_result", None)
        if res is not None:
            kkt[k] = res.kkt_residual
        if res is not None and res.slack:
            soft = True
            slack[k] = max((float(np.max(s)) for s in res.slack.values() if s.size),
                           default=0.0) if res.status.ok else np.nan
    obstacles = getattr(plant, "obstacles", ())  # a plant that reports clearance
    describe = getattr(controller, "describe", None)
    info_meta = describe() if callable(describe) else {"controller": controller.name}
    record_meta = {
        **info_meta,
        "plant": type(plant).__name__,
        "robot": plant.robot.name,
        "reference": reference.name,
        "reference_params": reference.params,
        "dt": reference.dt,
        "start": se2.to_xytheta(start_pose).tolist(),
        "final_pose": se2.to_xytheta(plant.pose).tolist(),
        "build_time_s": float(getattr(controller, "build_time_s", 0.0)),
        **({"obstacles": constraint_decls.to_dicts(obstacles)} if obstacles else {}),
        **({"contact_steps": int(plant.contact_steps)} if hasattr(plant, "contact_steps")
           and obstacles else {}),
        **(meta or {}),
    }
    t = np.arange(T) * reference.dt
    record = RunRecord(
        t=t, pose=pose, pose_ref=reference.xytheta[:T].copy(),
        u=u, u_cmd=u_cmd, u_ref=reference.u_d[:T].copy(), status=status.astype(str),
        fallback=fallback.astype(str), saturated=saturated, controller_time_s=solve_t,
        solver_time_s=solver_t, iterations=iters, meta=record_meta,
        slack=slack if soft else None,
        kkt_residual=None if np.isnan(kkt).all() else kkt,
        predictions=None if recorder is None else recorder.result(t, status.astype(str)),
    )
    _warn_keep_outs(record)
    return record


def _warn_keep_outs(record: RunRecord) -> None:
    """Warn once per run when the robot entered a keep-out or stalled in front of one.

    What is counted is what the summary reports (``collision_steps``: steps whose pose is
    inside a keep-out's shape, its margin not included; ``stall_steps``), from the same
    measurement (:meth:`RunRecord.constraint_report`): one :class:`CollisionWarning` and
    one :class:`StallWarning` line at most.
    """
    if not constraint_decls.keep_outs_of(record.constraints):
        return
    rep = record.constraint_report()
    assert rep is not None
    hit = rep["collided"]
    if hit.any():
        k = int(np.argmax(hit))
        warnings.warn(f"the robot was inside a keep-out on {int(hit.sum())} of "
                      f"{record.steps} steps (first at t = {record.t[k]:.2f} s, deepest "
                      f"{-float(rep['clearance'].min()):.4g} m): see collision_steps in the "
                      f"summary", CollisionWarning, stacklevel=3)
    stalls = rep["stalled"]
    if stalls.any():
        k = int(np.argmax(stalls))
        warnings.warn(f"the robot stalled in front of a keep-out for {int(stalls.sum())} "
                      f"steps (from t = {record.t[k]:.2f} s): the plan did not get round "
                      f"it; see stall_steps in the summary", StallWarning, stacklevel=3)
