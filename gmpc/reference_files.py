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
step must agree with it to :data:`SPACING_RTOL` of ``dt`` (plus the rounding of ``t``
itself), and a ``dt`` passed in must equal it (or is taken from it when ``None``). Parquet
needs the ``parquet`` extra (pyarrow).

Columns are taken as they are typed, not coerced: ``t`` and the pose or input columns
must be integer or float columns (a text, true/false, date-time or dictionary-encoded
column is refused, naming it). A file is checked against the step cap before it is read
(:mod:`gmpc.budget`): its size first, then its rows (a parquet file's metadata, a CSV
file's lines counted without parsing); a CSV file must be text with lines of at most
:data:`MAX_LINE_BYTES` bytes.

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

from gmpc.budget import check_file_bytes, check_steps, limits_lifted, max_steps
from gmpc.errors import ValidationError, check_positive, require_extra, unknown_name
from gmpc.fsio import write_file
from gmpc.lie import se2
from gmpc.references import Reference, as_pose, from_inputs

__all__ = ["POSE_COLUMNS", "INPUT_COLUMNS", "SUFFIXES", "LATERAL_TOL", "SPACING_RTOL",
           "MAX_LINE_BYTES", "read_reference", "inputs_from_poses", "reference_frame",
           "write_reference"]

#: Columns of a pose file (after ``t``).
POSE_COLUMNS = ("x", "y", "theta")
#: Columns of an input file (after ``t``).
INPUT_COLUMNS = ("mu", "omega")
#: File suffixes read: CSV and parquet.
SUFFIXES = (".csv", ".parquet", ".pq")
#: Largest lateral body velocity (m/s) of a pose file accepted without a warning.
LATERAL_TOL = 1e-6
#: Tolerance of the uniform spacing of ``t``, relative to the step (:func:`_spacing`).
SPACING_RTOL = 1e-9
#: Longest line of a CSV reference file (bytes).
MAX_LINE_BYTES = 64 * 1024


def _csv_lines(path: Path, where: str) -> int:
    """Lines of a CSV file, counted without parsing it (bounded memory).

    Stops once the count is above what the step cap allows (unless the caps are lifted).

    Raises:
        ValidationError: A NUL byte (not text) or a line longer than
            :data:`MAX_LINE_BYTES` (field ``reference``).

    """
    limit = None if limits_lifted() else max_steps() + 2
    lines, run, offset = 0, 0, 0
    with open(path, "rb") as fh:
        while chunk := fh.read(1 << 20):
            nul = chunk.find(b"\0")
            if nul >= 0:
                raise ValidationError("reference", f"{where} is not a text file (a NUL byte at "
                                                   f"byte {offset + nul}); allowed: CSV text")
            n = chunk.count(b"\n")
            run = run + len(chunk) if n == 0 else len(chunk) - 1 - chunk.rindex(b"\n")
            if run > MAX_LINE_BYTES:
                raise ValidationError("reference", f"{where} has a line longer than "
                                                   f"{MAX_LINE_BYTES} bytes (line {lines + 1}); "
                                                   "allowed: one sample per line")
            lines += n
            offset += len(chunk)
            if limit is not None and lines > limit:
                break
        if run:
            lines += 1  # a last line without a newline
    return lines


def _parquet_rows(path: Path, where: str) -> int:
    """Rows of a parquet file, from its metadata (the data is not read)."""
    import pyarrow.parquet as pq

    try:
        return int(pq.ParquetFile(path).metadata.num_rows)
    except (OSError, ValueError) as exc:  # ArrowInvalid is a ValueError
        raise ValidationError("reference", f"cannot read {where}: {exc}") from exc


def _table(path: Path) -> pd.DataFrame:
    """The table of a reference file, after its size and row count passed the step cap."""
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise unknown_name("reference file suffix", suffix or "(none)", SUFFIXES)
    if not path.is_file():
        raise ValidationError("reference", f"{str(path)!r} does not exist")
    where = repr(str(path))
    check_file_bytes("reference", where, path.stat().st_size)
    if suffix != ".csv":
        require_extra("parquet", "parquet reference files")
    rows = _csv_lines(path, where) - 1 if suffix == ".csv" else _parquet_rows(path, where)
    # poses: rows - 1 steps, inputs: rows steps, so a file holds at least rows - 1 steps
    check_steps("reference", rows - 1, source=where)
    try:
        return pd.read_csv(path) if suffix == ".csv" else pd.read_parquet(path)
    except (ValueError, OSError, pd.errors.ParserError) as exc:
        if isinstance(exc, ValidationError):
            raise
        raise ValidationError("reference", f"cannot read {where}: {exc}") from exc


#: What a column holds, by NumPy dtype kind (the ones that are not numbers).
_KINDS = {"b": "true/false", "M": "date-time", "m": "time-delta", "O": "text",
          "U": "text", "S": "bytes", "c": "complex", "V": "raw"}


def _column(df: pd.DataFrame, name: str, where: str) -> np.ndarray:
    """Column ``name`` as floats: only integer or float columns, no coercion."""
    col = df[name]
    if isinstance(col.dtype, pd.CategoricalDtype):
        raise ValidationError(name, f"column {name!r} of {where} is dictionary-encoded "
                                    "(categorical); allowed: float or integer numbers in a plain "
                                    "column")
    kind = col.dtype.kind
    if kind not in "iuf":
        what = _KINDS.get(kind, str(col.dtype))
        first = ""
        if kind in "OUS":
            bad_rows = np.flatnonzero(pd.to_numeric(col, errors="coerce").isna()
                                      & col.notna())
            if bad_rows.size:
                first = f" (row {int(bad_rows[0])}: {col.iloc[int(bad_rows[0])]!r})"
        raise ValidationError(name, f"column {name!r} of {where} holds a non-number: "
                                    f"{what} values{first}; allowed: float or integer "
                                    "numbers")
    values = col.to_numpy(dtype=float)
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise ValidationError(name, f"column {name!r} of {where} is not finite at row "
                                    f"{int(bad[0])} ({values[bad[0]]!r})")
    return values


def _spacing(t: np.ndarray, where: str) -> float:
    """The uniform spacing of ``t`` (s); an error names the column and the first bad row.

    Each step must equal the mean step ``dt`` to :data:`SPACING_RTOL` ``· dt`` plus the
    rounding of ``t`` itself (4 units in the last place of ``max |t|``: Unix-second
    times at 50 Hz pass, a jump of a tenth of a step does not).
    """
    if t.size < 2:
        raise ValidationError("t", f"column 't' of {where} needs at least 2 rows, got {t.size}")
    dt = float(t[-1] - t[0]) / (t.size - 1)
    if not dt > 0:
        raise ValidationError("t", f"column 't' of {where} must increase")
    resolution = 4 * float(np.spacing(float(np.max(np.abs(t)))))
    if resolution > 1e-3 * dt:
        raise ValidationError("t", f"column 't' of {where} is too large for its step: at "
                                   f"|t| = {float(np.max(np.abs(t))):.6g} s float64 resolves "
                                   f"{resolution:.3g} s, more than 1e-3 of the step {dt!r} s; "
                                   "allowed: times relative to the start")
    steps = np.diff(t)
    bad = np.flatnonzero(np.abs(steps - dt) > SPACING_RTOL * dt + resolution)
    if bad.size:
        i = int(bad[0])
        raise ValidationError("t", f"column 't' of {where} is not uniformly spaced: rows "
                                   f"{i}..{i + 1} step {float(steps[i])!r} s, the mean step is "
                                   f"{dt!r} s (allowed: every step within {SPACING_RTOL:g} dt "
                                   "of it)")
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
        columns: ``poses`` (``t, x, y, theta``, ``K + 1`` rows), ``inputs``
            (``t, mu, omega``, ``K`` rows; the start pose is not in it) or ``both``
            (``t, x, y, theta, mu, omega``, ``K`` rows: each step's pose and input; read
            back, the inputs integrated from the first pose define the reference).

    """
    if columns == "poses":
        xyt = reference.xytheta
        return pd.DataFrame({"t": reference.t, "x": xyt[:, 0], "y": xyt[:, 1],
                             "theta": xyt[:, 2]})
    if columns == "inputs":
        return pd.DataFrame({"t": reference.t[:-1], "mu": reference.u_d[:, 0],
                             "omega": reference.u_d[:, 1]})
    if columns == "both":
        xyt = reference.xytheta[:-1]
        return pd.DataFrame({"t": reference.t[:-1], "x": xyt[:, 0], "y": xyt[:, 1],
                             "theta": xyt[:, 2], "mu": reference.u_d[:, 0],
                             "omega": reference.u_d[:, 1]})
    raise unknown_name("columns", columns, ("poses", "inputs", "both"))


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
