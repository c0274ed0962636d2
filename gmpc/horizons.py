"""Predicted horizons of a run: the plan and the predicted poses of every control step.

An MPC solves for ``N`` inputs and the ``N + 1`` states its model predicts; with
``Spec(record_predictions=True)`` (``gmpc run --record-predictions``, or
``closed_loop(..., predictions=True)``) the closed loop keeps them for every step and the
run folder gets one file beside ``steps.csv``:

``predictions.npz`` (a NumPy ``.npz`` zip, read with ``numpy.load(path)``; no pickles):

* ``t`` ``(K,)`` float64: time of the step (s), the same as ``steps.csv``'s ``t``.
* ``x_pred`` ``(K, N + 1, 3)`` float64: predicted poses ``(x, y, θ)`` (m, m, rad, θ in
  (-π, π]) of the plan solved at step ``k``; ``x_pred[k, 0]`` is the measured pose at
  step ``k`` and ``x_pred[k, j]`` the pose the model predicts ``j`` steps (``j dt``
  seconds) later.
* ``u_pred`` ``(K, N, 2)`` float64: planned inputs ``(μ, ω)`` (m/s, rad/s);
  ``u_pred[k, 0]`` is the input the controller returned at step ``k``.
* ``status`` ``(K,)`` unicode: the solve status of the step (as ``steps.csv``).

Rows without a prediction are NaN: a step that fell back (failed solve, the shifted plan
or the reference input applied), and every step of a controller without a horizon (a
feedback law, for which ``N = 0``: ``x_pred`` is ``(K, 1, 3)``, ``u_pred`` ``(K, 0, 2)``).

The poses come from the formulation's own predicted states, mapped to the plane with its
:meth:`~problems.base.Formulation.relative_pose` about the reference pose of each stage
(``p = p_d + R_d t``, ``θ = θ_d + φ``): for GMPC ``X = X_d Exp(ψ)``, for the Euler NMPC the
state itself. They are what the controller's model expects, not a re-simulation: with the
exact discrete model (``nmpc_lie``, or ``nmpc_euler`` with ``integrator="zoh"``) on the
noise-free kinematic plant ``x_pred[k, 1]`` is the next measured pose up to the solver's
dynamics tolerance; GMPC's linearized model differs at second order in the error.

Load a run's predictions with :func:`load_predictions` or
``RunRecord.load(run_dir).predictions``.
"""

from __future__ import annotations

import io
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from gmpc.errors import GMPCError, ValidationError
from gmpc.fsio import TornFolderError, read_verified
from gmpc.references import Reference

__all__ = ["FILE", "Predictions", "PredictionRecorder", "StatePoses", "horizon_of",
           "load_predictions"]

#: File name of the predictions in a run folder.
FILE = "predictions.npz"

_ARRAYS = ("t", "x_pred", "u_pred", "status")


@dataclass(eq=False)
class Predictions:
    """The predicted horizons of one run (module docstring for the layout).

    Attributes:
        t: Step times (s), ``(K,)``.
        x_pred: Predicted poses ``(x, y, θ)``, ``(K, N + 1, 3)``; NaN rows where none.
        u_pred: Planned inputs ``(μ, ω)`` (m/s, rad/s), ``(K, N, 2)``; NaN rows where none.
        status: Solve status per step, ``(K,)`` str.

    """

    t: np.ndarray
    x_pred: np.ndarray
    u_pred: np.ndarray
    status: np.ndarray

    def __post_init__(self) -> None:
        K = len(self.t)
        if self.x_pred.ndim != 3 or self.x_pred.shape[0] != K or self.x_pred.shape[2] != 3:
            raise ValidationError("x_pred", f"expected shape ({K}, N + 1, 3), got "
                                            f"{self.x_pred.shape}")
        N = self.x_pred.shape[1] - 1
        if self.u_pred.shape != (K, N, 2):
            raise ValidationError("u_pred", f"expected shape ({K}, {N}, 2), got "
                                            f"{self.u_pred.shape}")
        if self.status.shape != (K,):
            raise ValidationError("status", f"expected shape ({K},), got {self.status.shape}")

    @property
    def steps(self) -> int:
        """Number of control steps K."""
        return len(self.t)

    @property
    def horizon(self) -> int:
        """Prediction horizon N (0 for a controller without one)."""
        return int(self.u_pred.shape[1])

    @property
    def available(self) -> np.ndarray:
        """``(K,)`` bool: the steps that have a prediction (not NaN)."""
        return ~np.isnan(self.x_pred[:, :, 0]).any(axis=1) if self.horizon else \
            np.zeros(self.steps, dtype=bool)

    def to_bytes(self) -> bytes:
        """The ``.npz`` file's bytes (deflated members with a fixed date).

        The same arrays always give the same bytes (the zip entries carry a fixed date),
        so a repeated run writes an identical file.
        """
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for name in _ARRAYS:
                arr = np.asarray(getattr(self, name))
                if name == "status":
                    arr = arr.astype(str)
                info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                member = io.BytesIO()
                np.lib.format.write_array(member, np.ascontiguousarray(arr),
                                          allow_pickle=False)
                zf.writestr(info, member.getvalue())
        return buf.getvalue()

    @classmethod
    def from_file(cls, path: str | Path, data: bytes | None = None) -> Predictions:
        """Read a ``predictions.npz`` (no pickles are loaded).

        Args:
            path: The file (named in the messages).
            data: Its bytes when already read (a verified read of a run folder); default:
                read ``path``.

        Raises:
            ValidationError: The file is missing, unreadable or lacks an array.

        """
        path = Path(path)
        try:
            with np.load(path if data is None else io.BytesIO(data), allow_pickle=False) as z:
                missing = [n for n in _ARRAYS if n not in z.files]
                if missing:
                    raise ValidationError("predictions", f"{str(path)!r} lacks "
                                                         f"{', '.join(missing)}")
                arrays = {n: z[n] for n in _ARRAYS}
        except FileNotFoundError as exc:
            raise ValidationError("predictions", f"{str(path)!r} does not exist") from exc
        except (OSError, ValueError, zipfile.BadZipFile) as exc:
            if isinstance(exc, ValidationError):
                raise
            raise ValidationError("predictions", f"cannot read {str(path)!r}: {exc}") from exc
        return cls(t=arrays["t"], x_pred=arrays["x_pred"], u_pred=arrays["u_pred"],
                   status=arrays["status"].astype(str))


def load_predictions(run_dir: str | Path) -> Predictions:
    """The predicted horizons saved in a run folder.

    Args:
        run_dir: A folder written by :meth:`gmpc.record.RunRecord.save`.

    Raises:
        gmpc.fsio.TornFolderError: The folder does not match its manifest.
        ValidationError: The run was recorded without predictions (``field`` names
            ``run_dir``; rerun with ``--record-predictions``).

    """
    run_dir = Path(run_dir)
    if not (run_dir / FILE).is_file():
        if not run_dir.is_dir():
            raise ValidationError("run_dir", f"{str(run_dir)!r} is not a run folder")
        raise ValidationError("run_dir", f"{str(run_dir)!r} has no {FILE}: the run was "
                                         "recorded without predictions; rerun it with "
                                         "--record-predictions (Spec(record_predictions=True))")
    _, files = read_verified(run_dir, (FILE,), what="run folder")  # one write's bytes
    if FILE not in files:
        raise TornFolderError(f"run folder {str(run_dir)!r}: {FILE} is not in its manifest")
    return Predictions.from_file(run_dir / FILE, files[FILE])


class PredictionRecorder:
    """Collects one prediction per step into NaN-initialised arrays.

    Args:
        steps: Number of steps K.
        horizon: Horizon N (0 for a controller without one).

    """

    def __init__(self, steps: int, horizon: int) -> None:
        self.x_pred = np.full((steps, horizon + 1, 3), np.nan)
        self.u_pred = np.full((steps, horizon, 2), np.nan)

    def record(self, k: int, prediction: tuple[np.ndarray, np.ndarray] | None) -> None:
        """Store step ``k``'s ``(u (N, 2), poses (N + 1, 3))``; ``None`` leaves NaN."""
        if prediction is None:
            return
        u, x = prediction
        self.u_pred[k] = u
        self.x_pred[k] = x

    def result(self, t: np.ndarray, status: np.ndarray) -> Predictions:
        """The :class:`Predictions` for step times ``t`` and statuses ``status``."""
        return Predictions(t=np.asarray(t, dtype=float).copy(), x_pred=self.x_pred,
                           u_pred=self.u_pred, status=np.asarray(status).astype(str))


def horizon_of(controller: Any) -> int:
    """The prediction horizon N of ``controller`` (its ``spec.horizon``; 0 without one)."""
    spec = getattr(controller, "spec", None)
    return int(getattr(spec, "horizon", 0) or 0)


class StatePoses:
    """Poses ``(x, y, θ)`` from a formulation's predicted states along a reference.

    Uses the formulation's :meth:`~problems.base.Formulation.relative_pose` (the pose
    relative to the stage's reference pose, ``t`` and ``φ``) compiled once into a CasADi
    function mapped over the ``N + 1`` stages: ``p = p_d + R_d t``, ``θ = θ_d + φ``
    (wrapped to (-π, π]). A formulation without ``relative_pose`` gives NaN poses.

    Args:
        formulation: The formulation object (:func:`problems.get`).
        reference: The reference the controller tracks.
        horizon: N.

    """

    def __init__(self, formulation: Any, reference: Reference, horizon: int) -> None:
        self.horizon = horizon
        xyt = reference.xytheta
        idx = np.minimum(np.arange(reference.steps + 1 + horizon), reference.steps)
        rows = xyt[idx]  # past the end: the last pose held (the padding rule)
        self._ref = np.column_stack([rows[:, 0], rows[:, 1], np.cos(rows[:, 2]),
                                     np.sin(rows[:, 2])])
        x, ref = ca.SX.sym("x", 3), ca.SX.sym("ref", 4)
        try:
            t, phi = formulation.relative_pose(x, ref)
        except GMPCError:
            self._f: ca.Function | None = None
        else:
            c, s = ref[2], ref[3]
            px = ref[0] + c * t[0] - s * t[1]
            py = ref[1] + s * t[0] + c * t[1]
            th = ca.atan2(s, c) + phi
            out = ca.vertcat(px, py, ca.atan2(ca.sin(th), ca.cos(th)))
            self._f = ca.Function("state_poses", [x, ref], [out]).map(horizon + 1)

    def __call__(self, k: int, x: np.ndarray) -> np.ndarray:
        """Poses ``(N + 1, 3)`` of the predicted states ``x`` ``(N + 1, nx)`` at step ``k``.

        Only the first three state components are the pose's (a lag model appends the
        applied input).
        """
        N = self.horizon
        if self._f is None:
            return np.full((N + 1, 3), np.nan)
        ref = self._ref[k:k + N + 1]
        return np.asarray(self._f(np.asarray(x, dtype=float)[:, :3].T, ref.T)).T
