"""One error hierarchy for gmpc.

Every user-facing error says what went wrong (the field, the value) and what is
allowed, in one line, so the CLI can print it and exit with status 2.
"""

from __future__ import annotations

import difflib
import importlib.util
import math
from collections.abc import Iterable
from typing import Any

import numpy as np

__all__ = [
    "GMPCError",
    "ValidationError",
    "UnknownNameError",
    "NotConvexError",
    "SolverError",
    "MissingExtraError",
    "EXTRAS",
    "require_extra",
    "check_finite",
    "check_shape",
    "check_positive",
    "check_time_constant",
    "unknown_name",
]


class GMPCError(Exception):
    """Base class of every gmpc error."""


class ValidationError(GMPCError, ValueError):
    """A user input is invalid; the message names the field and the allowed values."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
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


class SolverError(GMPCError):
    """A solver failed in a way the caller asked to be fatal (``strict``)."""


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
}


def require_extra(extra: str, feature: str) -> None:
    """Check that the modules of an extra are installed (found, not imported).

    Args:
        extra: A key of :data:`EXTRAS` (``"mujoco"``, ``"dask"``, ``"parquet"``).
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


def check_finite(field: str, value: Any) -> np.ndarray:
    """Return ``value`` as a float64 array, raising if it holds NaN or inf."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValidationError(field, f"expected numbers, got {value!r}") from exc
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
    """Return ``value`` if it is a finite number > 0 (an int > 0 if ``integer``)."""
    if integer:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValidationError(field, f"must be an integer >= 1, got {value!r}")
        return int(value)
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValidationError(field, f"must be a positive number, got {value!r}") from exc
    if not np.isfinite(v) or v <= 0:
        raise ValidationError(field, f"must be a finite number > 0, got {value!r}")
    return v


def check_time_constant(field: str, value: Any) -> float:
    """Return ``value`` as a float if it is a finite time constant >= 0 s (0 = none)."""
    if (isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer))
            or not np.isfinite(value) or value < 0):
        raise ValidationError(field, f"must be a time constant >= 0 s, got {value!r}")
    return float(value)
