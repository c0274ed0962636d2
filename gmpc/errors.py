"""One error hierarchy for gmpc.

Every user-facing error says what went wrong (the field, the value) and what is
allowed, in one line, so the CLI can print it and exit with status 2.
"""

from __future__ import annotations

import difflib
import importlib.util
import math
import numbers
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "GMPCError",
    "StallWarning",
    "CollisionWarning",
    "ValidationError",
    "UnknownNameError",
    "NotConvexError",
    "SolverError",
    "BoundError",
    "MissingExtraError",
    "EXTRAS",
    "require_extra",
    "check_finite",
    "check_number",
    "check_numbers",
    "check_shape",
    "check_positive",
    "check_time_constant",
    "check_se2",
    "check_output",
    "read_text",
    "SE2_TOL",
    "unknown_name",
]

#: Tolerance of :func:`check_se2` (absolute, on the entries of ``RᵀR - I``, on
#: ``det R - 1`` and on the bottom row ``[0, 0, 1]``).
SE2_TOL = 1e-8


class GMPCError(Exception):
    """Base class of every gmpc error."""


class ValidationError(GMPCError, ValueError):
    """A user input is invalid; the message names the field and the allowed values."""

    def __init__(self, field: str, message: str) -> None:
        self.field, self.message = field, message
        super().__init__(f"{field}: {message}")


class UnknownNameError(ValidationError):
    """A name (formulation, solver, robot, ...) is not registered."""

    def __init__(self, field: str, name: str, valid: Iterable[str]) -> None:
        valid = sorted(valid)
        self.name, self.valid = name, valid
        close = difflib.get_close_matches(str(name), valid, n=1)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        super().__init__(field, f"unknown {name!r}; valid: {', '.join(valid)}.{hint}")


class NotConvexError(ValidationError):
    """A convex-only backend (CVXPY) was given a nonconvex formulation."""


class BoundError(ValidationError):
    """A requested amount of work (memory, time) is above its documented cap."""


class SolverError(GMPCError):
    """A solver failed in a way the caller asked to be fatal (``strict``)."""


class StallWarning(UserWarning):
    """A closed loop stalled in front of a keep-out (the plan did not get round it)."""


class CollisionWarning(UserWarning):
    """A closed loop's robot entered a keep-out's shape (``collision_steps`` > 0)."""


class MissingExtraError(ValidationError, ModuleNotFoundError):
    """A feature needs an optional dependency group (a pip extra) that is not installed.

    Also a :class:`ModuleNotFoundError`, so ``pytest.importorskip`` of a module that needs the
    extra skips with this message.
    """

    def __init__(self, extra: str, feature: str, module: str) -> None:
        self.extra, self.module = extra, module
        super().__init__(feature, f"needs the {extra!r} extra ({module} is not installed): "
                                  f"pip install 'gmpc[{extra}]'")


#: The optional dependency groups of ``pyproject.toml``: extra -> modules it provides.
EXTRAS: dict[str, tuple[str, ...]] = {
    "mujoco": ("mujoco", "dm_control"),
    "dask": ("dask", "distributed"),
    "parquet": ("pyarrow",),
    "video": ("imageio_ffmpeg",),
    "planning": ("ompl",),
}


def require_extra(extra: str, feature: str) -> None:
    """Check that the modules of an extra are installed (found, not imported).

    Args:
        extra: A key of :data:`EXTRAS` (``"mujoco"``, ``"dask"``, ``"parquet"``,
            ``"video"``, ``"planning"``).
        feature: What needs it, for the message (e.g. ``"executor 'dask'"``).

    Raises:
        MissingExtraError: A module of the extra is not installed.
        UnknownNameError: ``extra`` is not one of :data:`EXTRAS`.

    """
    if extra not in EXTRAS:
        raise unknown_name("extra", extra, EXTRAS)
    for module in EXTRAS[extra]:
        # None also where sys.modules[module] is None (how tests hide a package)
        if importlib.util.find_spec(module) is None:
            raise MissingExtraError(extra, feature, module)


def unknown_name(field: str, name: str, valid: Iterable[str]) -> UnknownNameError:
    """Build the standard "unknown name" error (see :class:`UnknownNameError`)."""
    return UnknownNameError(field, name, valid)


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def check_number(field: str, value: Any) -> float:
    """Return ``value`` as a float if it is a finite real number.

    A string, a bool or ``None`` is an error, never converted: ``"0.02"`` is not a number.
    """
    if not _is_number(value):
        raise ValidationError(field, f"expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValidationError(field, f"must be finite, got {value!r}")
    return v


def check_numbers(field: str, value: Any) -> np.ndarray:
    """Return ``value`` as a finite float64 array if it is a (nested) list of numbers.

    Strings, bools, dicts, ``None`` and ragged nestings are errors, never coerced.
    """
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "iuf":
            raise ValidationError(field, f"expected numbers, got an array of {value.dtype}")
        arr = value.astype(float)
    else:
        if isinstance(value, (str, bytes, dict)) or value is None:
            raise ValidationError(field, f"expected numbers, got {value!r}")

        def walk(v: Any) -> None:
            if isinstance(v, (list, tuple)):
                for x in v:
                    walk(x)
            elif not _is_number(v):
                raise ValidationError(field, f"expected numbers, got {v!r} in {value!r}")

        walk(value)
        try:
            arr = np.array(value, dtype=float)
        except ValueError as exc:  # ragged
            raise ValidationError(field, f"expected a regular array of numbers (not ragged), "
                                         f"got {value!r}") from exc
    if not np.all(np.isfinite(arr)):
        raise ValidationError(field, "contains NaN or inf; all entries must be finite")
    return arr


def check_finite(field: str, value: Any) -> np.ndarray:
    """Return ``value`` as a float64 array, raising if it holds NaN or inf.

    Strings (``"0.1"``, ``["1", "2"]``), ``None`` and ragged nestings are errors, not
    converted.
    """
    if type(value) is np.ndarray and value.dtype == np.float64:
        arr = value
    else:
        try:
            raw = np.asarray(value)
        except (TypeError, ValueError) as exc:  # ragged
            raise ValidationError(field, f"expected numbers, got {value!r}") from exc
        if raw.dtype.kind not in "biuf":  # strings, objects (ragged, None): not numbers
            raise ValidationError(field, f"expected numbers, got {value!r}")
        arr = raw.astype(float, copy=False)
    if arr.size < 64 and math.isfinite(arr.sum()):  # fast path for small inputs
        return arr
    if not np.all(np.isfinite(arr)):
        raise ValidationError(field, "contains NaN or inf; all entries must be finite")
    return arr


def check_shape(field: str, value: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    """Return ``value`` as a finite float64 array of ``shape`` (``None`` = any length)."""
    arr = check_finite(field, value)
    ok = arr.ndim == len(shape) and all(
        s is None or s == n for s, n in zip(shape, arr.shape, strict=True)
    )
    if not ok:
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise ValidationError(field, f"expected shape {want}, got {arr.shape}")
    return arr


def check_positive(field: str, value: Any, *, integer: bool = False) -> Any:
    """Return ``value`` if it is a finite number > 0 (an int > 0 if ``integer``).

    Strings and bools are errors, not converted.
    """
    if integer:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValidationError(field, f"must be an integer >= 1, got {value!r}")
        return int(value)
    if not _is_number(value):
        raise ValidationError(field, f"must be a positive number, got {value!r}")
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise ValidationError(field, f"must be a finite number > 0, got {value!r}")
    return v


def check_time_constant(field: str, value: Any) -> float:
    """Return ``value`` as a float if it is a finite time constant >= 0 s (0 = none)."""
    if (isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer))
            or not np.isfinite(value) or value < 0):
        raise ValidationError(field, f"must be a time constant >= 0 s, got {value!r}")
    return float(value)


def check_se2(field: str, value: Any, *, tol: float = SE2_TOL) -> np.ndarray:
    """Return ``value`` as float64 SE(2) matrices ``(..., 3, 3)``, checked for membership.

    A pose is in SE(2) when its rotation block is orthonormal (``|RᵀR - I| <= tol``), not
    a reflection (``|det R - 1| <= tol``) and its bottom row is ``[0, 0, 1]`` (within
    ``tol``); entries must be finite. One pose ``(3, 3)`` takes a scalar fast path (about
    1 µs); a batch is checked at once and the message names the first bad index.

    Raises:
        ValidationError: A wrong shape, NaN/inf, or a matrix that is not in SE(2).

    """
    if type(value) is np.ndarray and value.shape == (3, 3) and value.dtype == np.float64:
        X = value
        (a, b, x), (c, d, y), (p, q, r) = X.tolist()
        if (math.isfinite(a + b + c + d + x + y + p + q + r)
                and abs(a * a + c * c - 1.0) <= tol and abs(b * b + d * d - 1.0) <= tol
                and abs(a * b + c * d) <= tol and abs(a * d - b * c - 1.0) <= tol
                and abs(p) <= tol and abs(q) <= tol and abs(r - 1.0) <= tol):
            return X
    X = check_finite(field, value)
    if X.ndim < 2 or X.shape[-2:] != (3, 3):
        raise ValidationError(field, f"expected SE(2) matrices (..., 3, 3), got shape {X.shape}")
    R = X[..., :2, :2]
    ortho = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(2)).max(axis=(-2, -1))
    det = np.abs(np.linalg.det(R) - 1.0) if R.size else np.zeros(R.shape[:-2])
    bottom = np.abs(X[..., 2, :] - np.array([0.0, 0.0, 1.0])).max(axis=-1)
    checks = (("rotation block not orthonormal", "|RᵀR - I|", ortho),
              ("rotation block not a proper rotation", "|det R - 1|", det),
              ("bottom row is not [0, 0, 1]", "deviation", bottom))
    for what, measure, err in checks:
        err = np.asarray(err)
        if np.any(err > tol):
            idx = tuple(int(i) for i in np.argwhere(err > tol)[0]) if err.ndim else ()
            at = f" at index {idx}" if idx else ""
            raise ValidationError(field, f"not an SE(2) pose{at}: {what} ({measure} = "
                                         f"{float(err[idx]):.3g} > {tol:g})")
    return X


def check_output(field: str, path: Any, *, kind: str = "dir") -> Path:
    """Check an output path before any work; return it as a :class:`~pathlib.Path`.

    ``kind = "dir"``: a folder that is, or can be created as, a writable directory;
    ``kind = "file"``: a file path whose parent folder is, or can be created as, a writable
    directory, and that is not itself a directory. Refused: an empty path, an existing
    file where a folder is wanted (``/dev/null`` included), a path under a file, a
    read-only location and the kernel's virtual file systems (``/proc``, ``/sys``, ``/dev``).
    Nothing is created.

    Raises:
        ValidationError: Naming ``field`` and why the path cannot be written.

    """
    if not isinstance(path, (str, os.PathLike)) or str(path).strip() == "":
        raise ValidationError(field, f"expected a non-empty path, got {path!r}")
    p = Path(path).expanduser()
    resolved = p.resolve()
    for virtual in ("/proc", "/sys", "/dev"):
        if resolved == Path(virtual) or Path(virtual) in resolved.parents:
            raise ValidationError(field, f"{str(p)!r} is on the virtual file system {virtual}; "
                                         "choose a folder on disk")
    if kind == "dir":
        target = resolved
        if target.exists() and not target.is_dir():
            raise ValidationError(field, f"{str(p)!r} exists and is not a folder")
    elif kind == "file":
        if resolved.is_dir():
            raise ValidationError(field, f"{str(p)!r} is a folder; give a file path")
        if resolved.exists() and not os.access(resolved, os.W_OK):
            raise ValidationError(field, f"{str(p)!r} is not writable")
        target = resolved.parent
    else:  # pragma: no cover - programming error
        raise ValueError(kind)
    existing = target
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise ValidationError(field, f"{str(p)!r} is under {str(existing)!r}, which is a file")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ValidationError(field, f"cannot write under {str(existing)!r} (permission "
                                     "denied or read-only)")
    return p


def read_text(field: str, path: str | os.PathLike[str]) -> str:
    """The UTF-8 text of an input file; a missing, unreadable or binary file is one error.

    Raises:
        ValidationError: Naming ``field``, the path and what is wrong with it.

    """
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise ValidationError(field, f"no such file {str(p)!r}") from exc
    except IsADirectoryError as exc:
        raise ValidationError(field, f"{str(p)!r} is a folder, not a file") from exc
    except UnicodeDecodeError as exc:
        raise ValidationError(field, f"{str(p)!r} is not UTF-8 text (byte {exc.start}: "
                                     f"{exc.reason})") from exc
    except OSError as exc:
        raise ValidationError(field, f"cannot read {str(p)!r}: {exc.strerror or exc}") from exc
