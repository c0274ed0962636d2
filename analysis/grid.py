"""Grids over experiment keys: axis values from lists, ranges and joint tables, and parsing.

A grid maps an *axis* to its values; the runs are the cartesian product of the axes. An
axis is a :class:`~gmpc.spec.Spec` field (``horizon``, ``integrator``, ``Q``, ...) or a
dotted path into the experiment (``reference.mu``, ``start.pose.1``, ``Q.0``,
``constraints.2.radius``; :mod:`analysis.paths`) whose
values are given as a list (``horizon = [5, 10, 20]``, CLI ``horizon=5,10,20``), a range with
the stop included (``{range = [5, 20, 5]}``, ``horizon=5:20:5``), evenly spaced
(``{linspace = [0.1, 1.0, 4]}``, ``dt=linspace(0.01,0.04,4)``), or a *joint* axis whose
values are tables of fields set together (``backend/solver=casadi/daqp,cvxpy/clarabel``).
Used by the experiment schema (:mod:`analysis.schema`) and by sweeps
(:mod:`analysis.sweep`).
"""

from __future__ import annotations

import ast
import itertools
import math
import operator
import tomllib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from analysis.paths import SPEC_FIELDS as _SPEC_FIELDS
from analysis.paths import check_root, normalize
from gmpc.budget import check_grid_points
from gmpc.errors import ValidationError
from gmpc.spec import MAX_TOML_DEPTH, parse_toml

__all__ = ["SPEC_FIELDS", "axis_values", "expand_grid", "parse_values", "parse_grid",
           "parse_assignment", "number", "display_value"]

#: Spec fields a sweep axis may set (besides dotted paths, :mod:`analysis.paths`).
SPEC_FIELDS = _SPEC_FIELDS

_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
        ast.Div: operator.truediv, ast.Pow: operator.pow}


def number(field: str, value: Any) -> float:
    """A finite number from a number or an arithmetic string such as ``"-pi/6"``.

    Strings may use numbers, ``pi``, ``+ - * / **`` and parentheses.

    Raises:
        ValidationError: Anything else, naming ``field``.

    """
    if isinstance(value, bool):
        raise ValidationError(field, f"expected a number, got {value!r}")
    if isinstance(value, (int, float, np.integer, np.floating)):
        v = float(value)
    elif isinstance(value, str):
        def ev(node: ast.AST) -> float:
            if isinstance(node, ast.Expression):
                return ev(node.body)
            if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
                    and not isinstance(node.value, bool):
                return float(node.value)
            if isinstance(node, ast.Name) and node.id == "pi":
                return math.pi
            if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
                return -ev(node.operand) if isinstance(node.op, ast.USub) else ev(node.operand)
            if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
                return _OPS[type(node.op)](ev(node.left), ev(node.right))
            raise ValueError(ast.dump(node))

        try:
            v = ev(ast.parse(value.strip(), mode="eval"))
        except OverflowError as exc:  # "10**10**10": too large for a float
            raise ValidationError(field, f"{value!r} overflows: the value must be a finite "
                                         "float") from exc
        except (SyntaxError, ValueError, ZeroDivisionError, RecursionError,
                MemoryError) as exc:
            raise ValidationError(field, f"cannot read {value!r} as a number (numbers, pi, "
                                         "+ - * / ** and parentheses)") from exc
    else:
        raise ValidationError(field, f"expected a number, got {value!r}")
    if not math.isfinite(v):
        raise ValidationError(field, f"must be finite, got {value!r}")
    return v


def _inclusive_range(field: str, start: Any, stop: Any, step: Any) -> list[Any]:
    a, b, s = (number(field, v) for v in (start, stop, step))
    if s == 0 or (b - a) * s < 0:
        raise ValidationError(field, f"range {start}:{stop}:{step} is empty or endless")
    span = (b - a) / s
    if not math.isfinite(span):
        raise ValidationError(field, f"range {start}:{stop}:{step} has too many points")
    n = int(math.floor(span + 1e-9)) + 1
    check_grid_points(field, n)  # counted before the values exist
    vals = [a + i * s for i in range(n)]
    if all(float(v).is_integer() for v in (a, b, s)) and not any(
            isinstance(v, float) for v in (start, stop, step)):
        return [int(round(v)) for v in vals]
    return [float(round(v, 12)) for v in vals]


def axis_values(axis: str, spec: Any) -> list[Any]:
    """The values of one sweep axis from its TOML form.

    Args:
        axis: Axis name (a spec field, or any name for a joint axis of tables).
        spec: A list of values, or a table ``{range = [start, stop, step]}`` (stop
            included), ``{linspace = [start, stop, n]}`` or ``{values = [...]}``.

    Returns:
        The values, in order (at least one).

    Raises:
        ValidationError: A malformed axis, an unknown field, or table values setting
            unknown spec fields (with the nearest valid name).

    """
    field = f"sweep.{axis}"
    if isinstance(spec, Mapping):
        keys = list(spec)
        if len(keys) != 1 or keys[0] not in ("range", "linspace", "values"):
            raise ValidationError(field, "expected a list, or a table with one key of "
                                         "range, linspace, values")
        kind, arg = keys[0], spec[keys[0]]
        if not isinstance(arg, (list, tuple)):
            raise ValidationError(f"{field}.{kind}", f"expected a list, got {arg!r}")
        if kind == "values":
            vals = list(arg)
        elif kind == "range":
            if len(arg) != 3:
                raise ValidationError(field, "range = [start, stop, step] (stop included)")
            vals = _inclusive_range(field, *arg)
        else:
            n = arg[2] if len(arg) == 3 else None
            if isinstance(n, bool) or not isinstance(n, (int, float)) or not math.isfinite(
                    n) or not float(n).is_integer() or n < 1:
                raise ValidationError(f"{field}.linspace", "linspace = [start, stop, n] with "
                                      f"n an integer >= 1 (a number, not a string), got "
                                      f"{list(arg)!r}")
            vals = [float(v) for v in np.linspace(number(field, arg[0]),
                                                  number(field, arg[1]),
                                                  check_grid_points(field, int(n)))]
    elif isinstance(spec, (list, tuple)):
        vals = list(spec)
    else:
        raise ValidationError(field, f"expected a list of values or a range table, got "
                                     f"{spec!r}")
    if not vals:
        raise ValidationError(field, "has no values")
    tables = [isinstance(v, Mapping) for v in vals]
    if any(tables) and not all(tables):
        raise ValidationError(field, "mixes tables and plain values")
    if all(tables):
        for v in vals:
            for k in v:
                _check_field(f"{field}.{k}", k)
    else:
        _check_field(field, axis)
    return vals


def _check_field(where: str, name: str) -> None:
    """A spec field or a dotted path into the experiment (:mod:`analysis.paths`).

    Only the path's root is checked here; the experiment checks the rest when it expands
    its grid (the keys of a reference kind, list lengths, ...).
    """
    check_root(where, name)


def display_value(value: Any) -> Any:
    """A sweep value as a table cell: scalars unchanged, tables as ``a/b``, lists as text."""
    if isinstance(value, Mapping):
        return "/".join(str(display_value(v)) for v in value.values())
    if isinstance(value, (list, tuple)):
        return str(list(value))
    return value


def expand_grid(grid: Mapping[str, Any]) -> list[tuple[dict[str, Any], dict[str, Any]]]:
    """The cartesian product of a grid, in axis order (the last axis varies fastest).

    Args:
        grid: Axis -> values in any form :func:`axis_values` reads.

    Returns:
        One ``(fields, params)`` pair per grid point: ``fields`` are the spec fields it
        sets, ``params`` the axis -> :func:`display_value` columns. An empty grid has one
        point ``({}, {})``.

    """
    axes = {a: axis_values(a, v) for a, v in grid.items()}
    check_grid_points("grid", math.prod(len(v) for v in axes.values()))
    out = []
    for combo in itertools.product(*axes.values()):
        fields: dict[str, Any] = {}
        params: dict[str, Any] = {}
        for axis, value in zip(axes, combo, strict=True):
            if isinstance(value, Mapping):
                fields.update({normalize(k): v for k, v in value.items()})
            else:
                fields[normalize(axis)] = value
            params[axis if isinstance(value, Mapping) else normalize(axis)] = \
                display_value(value)
        out.append((fields, params))
    return out


# ---------------------------------------------------------------------- CLI parsing
def _split_top(text: str, sep: str = ",") -> list[str]:
    """Split at ``sep`` outside brackets and quotes."""
    parts: list[str] = []
    cur: list[str] = []
    depth, quote = 0, ""
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[({":
            depth += 1
        elif ch in "])}":
            depth -= 1
        elif ch == sep and depth == 0:
            parts.append("".join(cur))
            cur = []
            continue
        cur.append(ch)
    parts.append("".join(cur))
    return [p.strip() for p in parts if p.strip()]


def _scalar(field: str, text: str) -> Any:
    """A TOML value (number, bool, string, array, inline table), else the bare string.

    The nesting is measured (:func:`gmpc.spec.parse_toml`), not left to the parser's
    recursion limit, which another library may have raised.
    """
    try:
        return parse_toml(f"v = {text}")["v"]
    except ValidationError as exc:
        if isinstance(exc.__cause__, tomllib.TOMLDecodeError):
            if any(c in text for c in "[]{}=\""):
                raise ValidationError(field, f"cannot parse {text!r}") from None
            return text
        raise ValidationError(field, f"{text[:40]!r}... nests too deep; allowed: at most "
                                     f"{MAX_TOML_DEPTH} levels of arrays and tables") from None


def parse_values(field: str, text: str) -> list[Any]:
    """Values of a ``--grid`` axis.

    Forms: ``a,b,c`` (TOML values or bare words), ``start:stop:step`` (stop included) or
    ``linspace(start,stop,n)``.
    """
    text = text.strip()
    if text.startswith("linspace(") and text.endswith(")"):
        args = _split_top(text[len("linspace("):-1])
        if len(args) != 3:
            raise ValidationError(field, "linspace(start,stop,n)")
        n = number(field, args[2])
        if not n.is_integer() or n < 1:
            raise ValidationError(field, "linspace(start,stop,n) with n >= 1")
        return [float(v) for v in np.linspace(number(field, args[0]), number(field, args[1]),
                                              check_grid_points(field, int(n)))]
    if text.count(":") == 2 and not any(c in text for c in "[{\"'"):
        a, b, s = text.split(":")
        ints = all(_scalar(field, x).__class__ is int for x in (a, b, s))
        start, stop, step = ((int(x) for x in (a, b, s)) if ints
                             else (float(number(field, x)) for x in (a, b, s)))
        return _inclusive_range(field, start, stop, step)
    vals = [_scalar(field, p) for p in _split_top(text)]
    if not vals:
        raise ValidationError(field, "no values given")
    return vals


def parse_assignment(text: str, option: str = "--grid") -> tuple[str, str]:
    """Split ``FIELD=VALUES``."""
    name, eq, values = text.partition("=")
    if not eq or not name.strip():
        raise ValidationError(option, f"expected FIELD=VALUES, got {text!r}")
    return name.strip(), values


def parse_grid(items: Sequence[str]) -> dict[str, list[Any]]:
    """A grid from ``--grid`` options.

    ``FIELD=VALUES`` sweeps one spec field (see :func:`parse_values`);
    ``F1/F2=a1/b1,a2/b2`` is a joint axis ``F1_F2`` setting both fields per value (e.g.
    ``backend/solver=casadi/daqp,cvxpy/clarabel``).

    Raises:
        ValidationError: Malformed option or unknown field (with the nearest valid one).

    """
    grid: dict[str, list[Any]] = {}
    for item in items:
        name, values = parse_assignment(item)
        if "/" in name:
            fields = [f.strip() for f in name.split("/")]
            combos = []
            for v in _split_top(values):
                parts = v.split("/")
                if len(parts) != len(fields):
                    raise ValidationError(f"--grid {name}", f"value {v!r} does not have "
                                                            f"{len(fields)} parts")
                combos.append({f: _scalar(f, p) for f, p in zip(fields, parts, strict=True)})
            axis = "_".join(fields)
            grid[axis] = axis_values(axis, combos)
        else:
            grid[name] = axis_values(name, parse_values(f"--grid {name}", values))
    return grid
