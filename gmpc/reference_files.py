r"""References read from (and written to) CSV or parquet files.

Two layouts, told apart by their columns (one row per sample, ``t`` in seconds, uniformly
spaced; other columns are ignored):

* **poses** — ``t, x, y, theta`` (m, m, rad): ``K + 1`` rows are the ``K + 1`` reference
  poses ``X_d[k]``, kept as given. The feed-forward inputs are derived from consecutive
  poses by the SE(2) logarithm,

  .. math::

      \xi_k = \operatorname{Log}(X_{d,k}^{-1} X_{d,k+1}) / \Delta t, \qquad
      u_{d,k} = (\mu_{d,k}, \omega_{d,k}) = (\xi_{k,x}, \xi_{k,\theta}),

  the constant body twist that moves ``X_d[k]`` to ``X_d[k+1]`` in one step (exact for
  poses written from :func:`gmpc.references.from_inputs`: ``Log(Exp(C u Δt)) = C u Δt``).
  A wheeled robot cannot move sideways, so the lateral part ``ξ_{k,y}`` is dropped; when it
  exceeds :data:`LATERAL_TOL` (m/s) a warning names the largest one (the poses are then not
  drivable exactly).
* **inputs** — ``t, mu, omega`` (m/s, rad/s): ``K`` rows are the inputs ``u_d[k]``, and
  the poses are integrated on the group from a start pose
  (:func:`gmpc.references.from_inputs`): ``start`` when given, else the first row's
  ``x, y, theta`` when the file has those columns, else the origin. When a file has both
  sets of columns the inputs define the reference (a warning is raised if the file's
  other poses differ from the integrated ones by more than 1e-6).

The sample period ``dt`` is the spacing of ``t`` (``(t[-1] - t[0]) / (rows - 1)``); every
step must agree with it to 1e-9 relative, and a ``dt`` passed in must equal it (or is
taken from it when ``None``). Parquet needs the ``parquet`` extra (pyarrow).

Example:
    >>> import tempfile, pathlib
    >>> from gmpc.references import circle
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "circle.csv"
    >>> write_reference(circle(steps=50), path)  # doctest: +ELLIPSIS
    PosixPath(...)
    >>> read_reference(path).steps
    50

"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gmpc.errors import ValidationError, check_positive, require_extra, unknown_name
from gmpc.fsio import write_file
from gmpc.lie import se2
from gmpc.references import Reference, as_pose, from_inputs

__all__ = ["POSE_COLUMNS", "INPUT_COLUMNS", "SUFFIXES", "LATERAL_TOL", "read_reference",
           "inputs_from_poses", "reference_frame", "write_reference"]

#: Columns of a pose file (after ``t``).
POSE_COLUMNS = ("x", "y", "theta")
#: Columns of an input file (after ``t``).
INPUT_COLUMNS = ("mu", "omega")
#: File suffixes read: CSV and parquet.
SUFFIXES = (".csv", ".parquet", ".pq")
#: Largest lateral body velocity (m/s) of a pose file accepted without a warning.
LATERAL_TOL = 1e-6


def _table(path: Path) -> pd.DataFrame:
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise unknown_name("reference file suffix", suffix or "(none)", SUFFIXES)
    if not path.is_file():
        raise ValidationError("reference", f"{str(path)!r} does not exist")
    try:
        if suffix == ".csv":
            return pd.read_csv(path)
        require_extra("parquet", "parquet reference files")
        return pd.read_parquet(path)
    except (ValueError, OSError, pd.errors.ParserError) as exc:
        if isinstance(exc, ValidationError):
            raise
        raise ValidationError("reference", f"cannot read {str(path)!r}: {exc}") from exc


def _column(df: pd.DataFrame, name: str, where: str) -> np.ndarray:
    try:
        col = pd.to_numeric(df[name], errors="raise").to_numpy(dtype=float)
    except (ValueError, TypeError) as exc:
        raise ValidationError(name, f"column {name!r} of {where} holds a non-number") from exc
    bad = np.flatnonzero(~np.isfinite(col))
    if bad.size:
        raise ValidationError(name, f"column {name!r} of {where} is not finite at row "
                                    f"{int(bad[0])} ({col[bad[0]]!r})")
    return col


def _spacing(t: np.ndarray, where: str) -> float:
    """The uniform spacing of ``t`` (s); an error names the column and the first bad row."""
    if t.size < 2:
        raise ValidationError("t", f"column 't' of {where} needs at least 2 rows, got {t.size}")
    dt = float(t[-1] - t[0]) / (t.size - 1)
    if not dt > 0:
        raise ValidationError("t", f"column 't' of {where} must increase")
    steps = np.diff(t)
    bad = np.flatnonzero(np.abs(steps - dt) > 1e-9 * max(1.0, float(np.max(np.abs(t)))))
    if bad.size:
        i = int(bad[0])
        raise ValidationError("t", f"column 't' of {where} is not uniformly spaced: rows "
                                   f"{i}..{i + 1} step {float(steps[i])!r} s, the mean step is "
                                   f"{dt!r} s")
    return dt


def inputs_from_poses(poses: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Feed-forward inputs of consecutive poses: ``Log(X_k⁻¹ X_{k+1}) / dt``.

    Args:
        poses: Poses ``(K + 1, 3, 3)``.
        dt: Sample period (s).

    Returns:
        ``u_d`` ``(K, 2)`` (m/s, rad/s) and the dropped lateral velocity ``(K,)`` (m/s).

    """
    xi = se2.log(se2.inverse(poses[:-1]) @ poses[1:]) / dt
    return xi[:, [0, 2]].copy(), xi[:, 1].copy()


def read_reference(path: str | Path, dt: float | None = None, start: Any = None) -> Reference:
    """A :class:`~gmpc.references.Reference` from a CSV or parquet file (module docstring).

    Args:
        path: ``.csv``, ``.parquet`` or ``.pq`` file.
        dt: Expected sample period (s); ``None`` = the spacing of ``t``.
        start: Start pose ``(x, y, θ)`` of an input file (ignored for a pose file, whose
            first row is its start); ``None`` = the file's first pose or the origin.

    Returns:
        The reference, named ``file`` with ``params`` ``path``, ``columns`` (``poses`` or
        ``inputs``), ``dt`` and ``steps``.

    Raises:
        ValidationError: A missing file or column, a non-number, a ``t`` that is not
            uniformly spaced (field ``t``), or a ``dt`` that differs from it (field
            ``dt``).

    """
    path = Path(path)
    where = repr(str(path))
    df = _table(path)
    cols = set(df.columns)
    has_poses, has_inputs = set(POSE_COLUMNS) <= cols, set(INPUT_COLUMNS) <= cols
    if "t" not in cols or not (has_poses or has_inputs):
        raise ValidationError("reference", f"{where} needs the columns t, x, y, theta (poses) "
                                           f"or t, mu, omega (inputs); it has "
                                           f"{', '.join(map(str, df.columns)) or 'none'}")
    t = _column(df, "t", where)
    dt_file = _spacing(t, where)
    if dt is not None:
        dt = check_positive("dt", dt)
        if not np.isclose(dt, dt_file, rtol=1e-9, atol=0):
            raise ValidationError("dt", f"{dt!r} s differs from the spacing of column 't' "
                                        f"of {where} ({dt_file!r} s); leave dt unset to "
                                        "take the file's")
    dt = dt_file
    xyt = np.column_stack([_column(df, c, where) for c in POSE_COLUMNS]) if has_poses \
        else None
    params: dict[str, Any] = {"path": str(path), "dt": dt}
    if has_inputs:
        u = np.column_stack([_column(df, c, where) for c in INPUT_COLUMNS])
        x0 = start if start is not None else (xyt[0] if xyt is not None else (0.0, 0.0, 0.0))
        params.update(columns="inputs", steps=len(u))
        ref = from_inputs(u, dt, as_pose(x0, "start"), name="file", params=params)
        if xyt is not None and start is None:
            dev = np.abs(se2.to_xytheta(se2.inverse(ref.poses[:-1]) @ se2.from_xytheta(xyt)))
            if dev.max() > 1e-6:
                warnings.warn(f"{where}: the poses differ from those integrated from its "
                              f"inputs by up to {dev.max():.3g}; the inputs define the "
                              "reference", stacklevel=2)
        return ref
    assert xyt is not None
    poses = se2.from_xytheta(xyt)
    u, lateral = inputs_from_poses(poses, dt)
    if np.max(np.abs(lateral)) > LATERAL_TOL:
        k = int(np.argmax(np.abs(lateral)))
        warnings.warn(f"{where}: the poses move sideways (lateral velocity up to "
                      f"{lateral[k]:.3g} m/s at row {k}); a wheeled robot cannot, so the "
                      "feed-forward drops it", stacklevel=2)
    params.update(columns="poses", steps=len(u))
    return Reference(poses, u, dt, name="file", params=params)


def reference_frame(reference: Reference, columns: str = "poses") -> pd.DataFrame:
    """A reference as the table :func:`read_reference` reads.

    Args:
        reference: Any reference.
        columns: ``poses`` (``t, x, y, theta``, ``K + 1`` rows) or ``inputs``
            (``t, mu, omega``, ``K`` rows; the start pose is not in it).

    """
    if columns == "poses":
        xyt = reference.xytheta
        return pd.DataFrame({"t": reference.t, "x": xyt[:, 0], "y": xyt[:, 1],
                             "theta": xyt[:, 2]})
    if columns == "inputs":
        return pd.DataFrame({"t": reference.t[:-1], "mu": reference.u_d[:, 0],
                             "omega": reference.u_d[:, 1]})
    raise unknown_name("columns", columns, ("poses", "inputs"))


def write_reference(reference: Reference, path: str | Path, columns: str = "poses") -> Path:
    """Write :func:`reference_frame` to ``path`` (CSV with 17 digits, or parquet), atomically."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise unknown_name("reference file suffix", suffix or "(none)", SUFFIXES)
    df = reference_frame(reference, columns)
    if suffix == ".csv":
        return write_file(path, df.to_csv(index=False, float_format="%.17g"))
    require_extra("parquet", "parquet reference files")
    return write_file(path, df.to_parquet(index=False))
