"""Strict value checks of declaration keys: types, not coercion.

Every check takes the field name (for the message) and the value as written, and returns
the value in its stored form or raises one :class:`~gmpc.errors.ValidationError` naming
the field and what is allowed. A string is never read as a number (``"0.6"`` is refused),
a bool is not a number, a scalar is not a point, and every number is finite and bounded.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from gmpc.errors import ValidationError, unknown_name
from gmpc.ocp import Soft

__all__ = ["MAX_COORDINATE", "MAX_SPEED", "number", "point", "pair", "vector", "points",
           "soft", "choice", "Check"]

#: A check: ``(field, value) -> stored value``, raising :class:`ValidationError`.
Check = Callable[[str, Any], Any]

#: Largest position coordinate a declaration takes (m): far beyond any robot's workspace,
#: small enough that positions, distances and their squares stay finite.
MAX_COORDINATE = 1e6
#: Largest speed of a moving keep-out (m/s): its centre after the longest run stays finite.
MAX_SPEED = 1e3


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def number(low: float = 0.0, strict: bool = False, high: float = math.inf,
           high_strict: bool = False) -> Check:
    """A real number in ``[low, high]`` (``(low, ...`` with ``strict``), finite.

    Example:
        >>> number(strict=True)("radius", 0.1)
        0.1
    """

    def check(field: str, value: Any) -> float:
        ok = _is_number(value)
        v = float(value) if ok else math.nan
        lo_ok = v > low if strict else v >= low
        hi_ok = v < high if high_strict else v <= high
        if not (ok and math.isfinite(v) and lo_ok and hi_ok):
            lo = "" if math.isinf(low) else f" {'>' if strict else '>='} {low:g}"
            hi = "" if math.isinf(high) else \
                f"{' and' if lo else ''} {'<' if high_strict else '<='} {high:g}"
            what = "a finite number" if ok or not isinstance(value, str) else \
                "a number (not a string)"
            raise ValidationError(field, f"expected {what}{lo}{hi}, got {value!r}")
        return v

    return check


def _numbers(field: str, value: Any, n: int, what: str) -> tuple[float, ...]:
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if (isinstance(value, (str, bytes, dict)) or not isinstance(value, Sequence)
            or len(value) != n or not all(_is_number(v) for v in value)):
        raise ValidationError(field, f"expected {what} ({n} numbers, e.g. "
                                     f"{[0.0] * n}), got {value!r}")
    out = tuple(float(v) for v in value)
    if not all(math.isfinite(v) for v in out):
        raise ValidationError(field, f"must be finite, got {list(out)}")
    return out


def point(limit: float = MAX_COORDINATE, what: str = "a point [x, y] in m") -> Check:
    """Two finite numbers ``[a, b]`` with ``|a|, |b| <= limit`` (a scalar is refused)."""

    def check(field: str, value: Any) -> tuple[float, float]:
        a, b = _numbers(field, value, 2, what)
        if max(abs(a), abs(b)) > limit:
            raise ValidationError(field, f"must be within ±{limit:g}, got {[a, b]}")
        return a, b

    return check


def pair(low: float = 0.0, strict: bool = False, scalar: bool = False,
         what: str = "one number per input [mu, omega]") -> Check:
    """Two numbers ``>= low`` (``> low`` with ``strict``; ``inf`` allowed).

    With ``scalar`` one number stands for both.
    """

    def check(field: str, value: Any) -> tuple[float, float]:
        if scalar and _is_number(value):
            value = [value, value]
        if isinstance(value, np.ndarray):
            value = value.tolist()
        if (isinstance(value, (str, bytes, dict)) or not isinstance(value, Sequence)
                or len(value) != 2 or not all(_is_number(v) for v in value)):
            raise ValidationError(field, f"expected {what} (2 numbers"
                                         f"{' or one for both' if scalar else ''}), "
                                         f"got {value!r}")
        out = (float(value[0]), float(value[1]))
        if any(math.isnan(v) or not (v > low if strict else v >= low) for v in out):
            raise ValidationError(field, f"must be {'>' if strict else '>='} {low:g} per "
                                         f"entry, got {list(out)}")
        return out

    return check


def vector(n: int, low: float = 0.0, what: str = "weights") -> Check:
    """``n`` finite numbers ``>= low`` (one number stands for all ``n``)."""

    def check(field: str, value: Any) -> tuple[float, ...]:
        if _is_number(value):
            value = [value] * n
        out = _numbers(field, value, n, what)
        if any(v < low for v in out):
            raise ValidationError(field, f"must be >= {low:g} per entry, got {list(out)}")
        return out

    return check


def points(min_count: int = 3, limit: float = MAX_COORDINATE) -> Check:
    """A list of at least ``min_count`` points ``[[x, y], ...]`` (m), each within ``limit``."""
    one = point(limit)

    def check(field: str, value: Any) -> tuple[tuple[float, float], ...]:
        if isinstance(value, np.ndarray):
            value = value.tolist()
        if (isinstance(value, (str, bytes, dict)) or not isinstance(value, Sequence)
                or len(value) < min_count):
            raise ValidationError(field, f"expected a list of at least {min_count} points "
                                         f"[[x, y], ...] (m), got {value!r}")
        return tuple(one(f"{field}[{i}]", v) for i, v in enumerate(value))

    return check


def soft(field: str, value: Any) -> Soft | None:
    """``None``/``false`` (hard), ``true`` (the default exact L1 penalty) or ``{l1, l2}``."""
    if value is None or value is False:
        return None
    if value is True:
        return Soft()
    if isinstance(value, Soft):
        return value
    if isinstance(value, dict):
        bad = sorted(set(value) - {"l1", "l2"})
        if bad:
            raise ValidationError(field, f"unknown keys {bad}; valid: l1, l2")
        args = {k: number()(f"{field}.{k}", v) for k, v in value.items()}
        return Soft(**args)
    raise ValidationError(field, f"must be true/false or {{l1, l2}}, got {value!r}")


def choice(options: Sequence[str]) -> Check:
    """One of the names ``options``."""

    def check(field: str, value: Any) -> str:
        if not isinstance(value, str) or value not in options:
            raise unknown_name(field, str(value), options)
        return value

    return check
