"""RunRecord: the tidy result of one closed loop, with save/reload and a summary."""

from __future__ import annotations

import io
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gmpc import columns, metrics
from gmpc import kinds as constraint_decls
from gmpc.errors import ValidationError
from gmpc.fsio import (
    TornFolderError,
    check_replaceable,
    dumps,
    read_verified,
    write_folder,
)
from gmpc.horizons import FILE as PREDICTIONS_FILE
from gmpc.horizons import Predictions
from gmpc.kinds.measure import evaluate as evaluate_constraints

__all__ = ["RunRecord", "STEP_COLUMNS", "SUMMARY_KEYS"]

#: ``pandas.read_csv`` arguments that read back every float written with ``%.17g``
#: bit-identical: pandas 3 does by default (and deprecates the argument), pandas 2 needs
#: the round-trip parser.
EXACT_FLOATS: dict[str, Any] = (
    {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"})

#: Per-step columns of :meth:`RunRecord.to_frame` / ``steps.csv`` (:data:`gmpc.columns.STEP`).
STEP_COLUMNS = tuple(columns.STEP)
#: Keys of :meth:`RunRecord.summary` without declared constraints (:data:`gmpc.columns.SUMMARY`).
SUMMARY_KEYS = tuple(columns.SUMMARY)


@dataclass
class RunRecord:
    """One closed-loop run, one entry per control step ``k = 0 .. T-1``.

    Arrays (length T unless noted): ``t`` (s), ``pose`` ``(T, 3)`` measured ``(x, y, θ)``
    before the control at ``t``, ``pose_ref`` ``(T, 3)``, ``u`` ``(T, 2)`` applied input
    (after saturation), ``u_cmd`` ``(T, 2)`` controller output, ``u_ref`` ``(T, 2)``,
    ``e_p`` (m), ``e_R`` (rad), ``status`` (str), ``fallback`` (str, ``""`` if none),
    ``saturated`` (bool), ``controller_time_s`` controller wall time, ``solver_time_s``,
    ``iterations``. ``meta`` holds controller, spec, plant, robot, reference, start, seed,
    build time and the final pose.
    """

    t: np.ndarray
    pose: np.ndarray
    pose_ref: np.ndarray
    u: np.ndarray
    u_cmd: np.ndarray
    u_ref: np.ndarray
    status: np.ndarray
    fallback: np.ndarray
    saturated: np.ndarray
    controller_time_s: np.ndarray
    solver_time_s: np.ndarray
    iterations: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)
    #: Largest slack of a soft constraint per step (``(T,)``), or ``None`` (no soft terms).
    slack: np.ndarray | None = None
    #: Every step's plan and predicted poses (:mod:`gmpc.horizons`), or ``None`` (not
    #: recorded; ``Spec(record_predictions=True)`` records them).
    predictions: Predictions | None = None
    #: Scaled KKT residual of every step's solve (``(T,)``, :mod:`gmpc.backends.kkt`), or
    #: ``None`` (not computed: a feedback law, a backend without the check).
    kkt_residual: np.ndarray | None = None

    @property
    def steps(self) -> int:
        """Number of control steps T."""
        return len(self.t)

    @property
    def dt(self) -> float:
        """Control period (s)."""
        return float(self.meta.get("dt", self.t[1] - self.t[0] if len(self.t) > 1 else 0.02))

    @property
    def e_p(self) -> np.ndarray:
        """Position error (m) per step."""
        return metrics.position_error(self.pose, self.pose_ref)

    @property
    def e_R(self) -> np.ndarray:
        """Heading error ``|Log(R_dᵀ R)|`` (rad) per step."""
        return metrics.heading_error(self.pose, self.pose_ref)

    @property
    def failures(self) -> int:
        """Steps whose solve did not return a usable solution."""
        return int(np.sum(self.fallback != ""))

    @property
    def inaccurate(self) -> int:
        """Steps whose solve was applied but reported ``optimal_inaccurate``.

        Counted apart from both success (``optimal``) and :attr:`failures`; a solve
        stopped by an iteration or time cap is a failure (``max_iter`` / ``time_limit``),
        never one of these.
        """
        return int(np.sum(self.status == "optimal_inaccurate"))

    def summary(self, ss_last: float = 2.0) -> dict[str, Any]:
        """Run metrics (``ss`` = mean over the last ``ss_last`` seconds).

        ``failures`` counts steps that fell back, ``inaccurate`` steps whose solution was
        applied with status ``optimal_inaccurate``; the other steps were ``optimal`` (or a
        feedback law's ``ok``).
        """
        e_p, e_R, dt = self.e_p, self.e_R, self.dt
        st = self.controller_time_s
        return {
            "e_p_rmse": float(metrics.rmse(e_p)),
            "e_p_ss": float(metrics.steady_state(e_p, dt, ss_last)),
            "e_p_max": float(metrics.max_error(e_p)),
            "e_R_rmse": float(metrics.rmse(e_R)),
            "e_R_ss": float(metrics.steady_state(e_R, dt, ss_last)),
            "e_R_max": float(metrics.max_error(e_R)),
            "controller_time_median_s": float(np.median(st)),
            "controller_time_p95_s": float(np.percentile(st, 95)),
            "controller_time_max_s": float(np.max(st)),
            "failures": self.failures,
            "inaccurate": self.inaccurate,
            "fallbacks": {str(k): int(v) for k, v in
                          zip(*np.unique(self.fallback[self.fallback != ""], return_counts=True),
                                              strict=True)},
            "saturation_fraction": float(np.mean(self.saturated)),
            "build_time_s": float(self.meta.get("build_time_s", 0.0)),
            "steps": self.steps,
            **self.constraint_summary(),
        }

    @property
    def constraints(self) -> tuple[Any, ...]:
        """The declared constraints of the run (:mod:`gmpc.kinds`).

        The spec's, with its obstacles replaced by the plant's when the plant had some
        (``meta["obstacles"]``: a feedback law or an unconstrained MPC is then measured
        against the same obstacles).
        """
        spec = self.meta.get("spec") or {}
        own = constraint_decls.parse(spec.get("constraints", ())) if isinstance(spec, dict) \
            else ()
        plant = constraint_decls.parse(self.meta.get("obstacles", ()))
        if not plant:
            return own
        return tuple(d for d in own if not d.is_keep_out) + plant

    def constraint_report(self) -> dict[str, np.ndarray] | None:
        """The declared constraints measured on the plant's poses, or ``None`` (none declared).

        See :func:`gmpc.kinds.measure.evaluate` (clearance per obstacle, violation,
        rate-limit activity).
        """
        decls = self.constraints
        if not decls:
            return None
        return evaluate_constraints(decls, self.t, self.pose, self.pose_ref, self.u,
                                         self.dt)

    def constraint_summary(self) -> dict[str, Any]:
        """Constraint metrics of the run (empty when none are declared).

        ``clearance_min`` (m, over obstacles and steps; < 0 = collision),
        ``clearance_min_per_obstacle``, ``collision_steps``, ``stall_steps`` (steps stalled
        in front of a keep-out, :func:`gmpc.kinds.keepout.stalled`), ``constraint_violation_max``
        and ``constraint_violation_count`` (steps over 1e-6), ``slack_max``,
        ``rate_limit_active_fraction`` and ``rate_limit_violation_max`` (units/s).
        """
        rep = self.constraint_report()
        if rep is None:
            return {}
        cl = rep["clearance"]
        out: dict[str, Any] = {}
        if cl.shape[1]:
            out["clearance_min"] = float(cl.min())
            out["clearance_min_per_obstacle"] = [float(v) for v in cl.min(axis=0)]
            out["collision_steps"] = int(np.sum(rep["collided"]))
            out["stall_steps"] = int(np.sum(rep["stalled"]))
        out["constraint_violation_max"] = float(rep["violation"].max())
        out["constraint_violation_count"] = int(np.sum(rep["violation"] > 1e-6))
        out["slack_max"] = float(np.nanmax(self.slack)) if self.slack is not None and \
            self.slack.size else 0.0
        out["rate_limit_active_fraction"] = float(np.mean(rep["rate_active"]))
        out["rate_limit_violation_max"] = float(rep["rate_violation"].max())
        if "contact_steps" in self.meta:  # MuJoCo: steps with a contact with an obstacle
            out["contact_steps"] = int(self.meta["contact_steps"])
        return out

    def to_frame(self) -> pd.DataFrame:
        """Tidy per-step DataFrame with :data:`STEP_COLUMNS`.

        With declared constraints it also has ``clearance_j`` (m, per obstacle),
        ``clearance`` (their minimum), ``violation``, ``rate_limit_active`` and, with soft
        terms, ``slack``.
        """
        df = self._frame()
        rep = self.constraint_report()
        if rep is not None:
            cl = rep["clearance"]
            for j in range(cl.shape[1]):
                df[f"clearance_{j}"] = cl[:, j]
            if cl.shape[1]:
                df["clearance"] = cl.min(axis=1)
            df["violation"] = rep["violation"]
            df["rate_limit_active"] = rep["rate_active"]
        if self.slack is not None:
            df["slack"] = self.slack
        return df

    def _frame(self) -> pd.DataFrame:
        return pd.DataFrame({
            "k": np.arange(self.steps), "t": self.t,
            "x": self.pose[:, 0], "y": self.pose[:, 1], "theta": self.pose[:, 2],
            "x_ref": self.pose_ref[:, 0], "y_ref": self.pose_ref[:, 1],
            "theta_ref": self.pose_ref[:, 2],
            "mu": self.u[:, 0], "omega": self.u[:, 1],
            "mu_cmd": self.u_cmd[:, 0], "omega_cmd": self.u_cmd[:, 1],
            "mu_ref": self.u_ref[:, 0], "omega_ref": self.u_ref[:, 1],
            "e_p": self.e_p, "e_R": self.e_R, "status": self.status,
            "fallback": self.fallback, "saturated": self.saturated,
            "controller_time_s": self.controller_time_s, "solver_time_s": self.solver_time_s,
            "iterations": self.iterations,
            "kkt_residual": (np.full(self.steps, np.nan) if self.kkt_residual is None
                             else self.kkt_residual),
        })

    # ------------------------------------------------------------------ persistence
    def save(self, out: str | Path, extra: Mapping[str, str | bytes] | None = None, *,
             force: bool = False) -> Path:
        """Write the run folder ``out`` as a whole.

        Files: ``steps.csv`` (17 significant digits), ``summary.json``, ``meta.json``
        (strict JSON: a non-finite number is ``null``), ``predictions.npz`` when
        :attr:`predictions` were recorded (:mod:`gmpc.horizons`) and ``manifest.json``.
        They go
        into a hidden temporary sibling that replaces ``out`` in one rename
        (:func:`gmpc.fsio.write_folder`); a failure (a full disk included) leaves the
        previous folder intact and no temporary files.

        Args:
            out: The run folder. An existing folder is replaced only when gmpc wrote it
                whole (:func:`gmpc.fsio.check_replaceable`): a folder holding other files
                (a user's, an experiment's ``runs/``) is refused.
            extra: More files (name -> text or bytes) to write into the same folder.
            force: Replace ``out`` whatever it holds.

        Raises:
            ValidationError: ``out`` holds files gmpc did not write (and not ``force``).

        """
        check_replaceable(out, "out", force=force)
        summary = dict(self.summary(), spec=self.meta.get("spec"),
                       controller=self.meta.get("controller"),
                       schema_version=columns.SCHEMA_VERSION)
        return write_folder(out, {
            "steps.csv": self.to_frame().to_csv(index=False, float_format="%.17g"),
            "summary.json": dumps(summary),
            "meta.json": dumps(self.meta),
            **({PREDICTIONS_FILE: self.predictions.to_bytes()}
               if self.predictions is not None else {}),
            **(extra or {}),
        })

    @classmethod
    def load(cls, path: str | Path) -> RunRecord:
        """Reload a run saved by :meth:`save` (arrays bit-identical, predictions included).

        The files are read through :func:`gmpc.fsio.read_verified`: what is parsed are
        the bytes checked against the folder's manifest, so a save racing this load never
        gives the steps of one run with the metadata of another (the read is retried, then
        refused). Their content is checked before use: a ``meta.json`` that is not a JSON
        object or a ``steps.csv`` without the columns of a run is one error naming the
        file.

        Raises:
            gmpc.fsio.TornFolderError: The folder is incomplete or mixes two saves (its
                files do not match its manifest), or kept changing while it was read.
            ValidationError: ``meta.json`` or ``steps.csv`` is not a gmpc run's (the
                field is the file's path).

        """
        path = Path(path)
        _, files = read_verified(path, ("steps.csv", "meta.json", PREDICTIONS_FILE),
                                 what="run folder")
        for name in ("steps.csv", "meta.json"):
            if name not in files:
                raise TornFolderError(f"run folder {str(path)!r} has no {name} in its "
                                      "manifest: it is not a gmpc run folder")
        meta = _read_meta(path / "meta.json", files["meta.json"])
        df = _read_steps(path / "steps.csv", files["steps.csv"])

        def cols(*names: str) -> np.ndarray:
            return df[list(names)].to_numpy(dtype=float)

        return cls(
            t=df["t"].to_numpy(float), pose=cols("x", "y", "theta"),
            pose_ref=cols("x_ref", "y_ref", "theta_ref"), u=cols("mu", "omega"),
            u_cmd=cols("mu_cmd", "omega_cmd"), u_ref=cols("mu_ref", "omega_ref"),
            status=df["status"].to_numpy(object).astype(str),
            fallback=df["fallback"].to_numpy(object).astype(str),
            saturated=df["saturated"].to_numpy(bool),
            controller_time_s=df["controller_time_s"].to_numpy(float),
            solver_time_s=df["solver_time_s"].to_numpy(float),
            iterations=df["iterations"].to_numpy(int), meta=meta,
            slack=df["slack"].to_numpy(float) if "slack" in df else None,
            kkt_residual=_optional(df, "kkt_residual"),
            predictions=(Predictions.from_file(path / PREDICTIONS_FILE,
                                               files[PREDICTIONS_FILE])
                         if PREDICTIONS_FILE in files else None),
        )


#: ``steps.csv`` columns a reload needs, by kind (the derived ``k``, ``e_p``, ``e_R`` are not).
_FLOAT_COLUMNS = ("t", "x", "y", "theta", "x_ref", "y_ref", "theta_ref", "mu", "omega",
                  "mu_cmd", "omega_cmd", "mu_ref", "omega_ref", "controller_time_s",
                  "solver_time_s")
_TEXT_COLUMNS = ("status", "fallback")


def _optional(df: pd.DataFrame, name: str) -> np.ndarray | None:
    """A float column that runs written before it existed lack (``None``; all NaN too)."""
    if name not in df:
        return None
    values = df[name].to_numpy(float)
    return None if np.isnan(values).all() else values


def _read_meta(where: Path, data: bytes) -> dict[str, Any]:
    """``meta.json``'s object, or one error naming the file."""
    try:
        meta = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ValidationError(str(where), f"is not JSON ({exc}); not a gmpc run's "
                                          "metadata") from exc
    if not isinstance(meta, dict):
        raise ValidationError(str(where), f"holds a JSON {type(meta).__name__}, expected an "
                                          "object (a gmpc run's metadata)")
    return meta


def _read_steps(where: Path, data: bytes) -> pd.DataFrame:
    """``steps.csv``'s table with its columns checked, or one error naming the file."""
    floats = list(_FLOAT_COLUMNS)
    try:
        # strings keep "" (no fallback); float columns read "" / "nan" as NaN
        df = pd.read_csv(io.BytesIO(data), keep_default_na=False, **EXACT_FLOATS,
                         na_values={c: ["", "nan", "NaN"]
                                    for c in floats + ["slack", "kkt_residual"]},
                         dtype={c: str for c in _TEXT_COLUMNS}).rename(
                             columns=columns.RENAMED)
    except pd.errors.EmptyDataError as exc:
        raise ValidationError(str(where), "has no columns; not a gmpc run's step table") \
            from exc
    except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as exc:
        raise ValidationError(str(where), f"is not a readable CSV table ({exc})") from exc
    needed = (*_FLOAT_COLUMNS, *_TEXT_COLUMNS, "saturated", "iterations")
    missing = [c for c in needed if c not in df.columns]
    if missing:
        raise ValidationError(str(where), f"lacks the column(s) {', '.join(missing)}; not a "
                                          "gmpc run's step table (gmpc run --out, an "
                                          "experiment's runs/<id>)")
    for c in (*floats, *(c for c in ("slack", "kkt_residual") if c in df)):
        if not pd.api.types.is_numeric_dtype(df[c]) or pd.api.types.is_bool_dtype(df[c]):
            raise ValidationError(str(where), f"column {c!r} is not numeric")
    if not (pd.api.types.is_bool_dtype(df["saturated"]) or (
            pd.api.types.is_integer_dtype(df["saturated"])
            and df["saturated"].isin([0, 1]).all())):
        raise ValidationError(str(where), "column 'saturated' is not True/False")
    if not pd.api.types.is_integer_dtype(df["iterations"]) or \
            pd.api.types.is_bool_dtype(df["iterations"]):
        raise ValidationError(str(where), "column 'iterations' is not integer")
    return df
