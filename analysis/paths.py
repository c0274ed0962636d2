"""Dotted paths into an experiment: ``reference.mu``, ``start.pose.1``, ``Q.0``.

A sweep axis or a ``--set`` names any key of an experiment by its *dotted path*, in the
spelling of Hydra's override grammar: tables by key, lists by index (``start.pose.1``;
``start.pose[1]`` is read the same). The first part says what the path sets:

* :data:`EXPERIMENT_ROOTS` — the experiment's own tables, the same for every controller
  (``reference.mu``, ``reference.omega``, ``start.pose.1``, ``start.x.uniform.1``,
  ``plant.kinematic.delay``): a grid point with such an axis gets its own reference,
  start or plant;
* a :class:`~gmpc.spec.Spec` field — every MPC controller's spec, as a whole (``horizon``,
  ``Q``) or inside (``Q.0``, ``constraints.2.radius``: applied to the *resolved* spec, so
  the formulation's default weights can be indexed).

:func:`split_path` parses and :func:`set_path` applies a path; the tables that receive
it are then validated as a whole by :mod:`analysis.schema`, so a wrong key is reported
with the valid ones and the nearest ("did you mean").
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import re
from collections.abc import Iterable, Mapping, MutableMapping
from typing import Any

from gmpc.errors import ValidationError
from gmpc.spec import Spec

__all__ = ["EXPERIMENT_ROOTS", "SPEC_FIELDS", "split_path", "normalize", "root_of",
           "is_spec_path", "check_root", "set_path", "get_path"]

#: Spec fields: the roots of paths into every MPC controller's spec.
SPEC_FIELDS = tuple(f.name for f in dataclasses.fields(Spec))
#: Roots of paths into the experiment's own tables.
EXPERIMENT_ROOTS = ("reference", "start", "plant")

_PART = re.compile(r"[A-Za-z_][A-Za-z0-9_]*|\d+")


def split_path(path: str, where: str = "path") -> tuple[str | int, ...]:
    """The parts of a dotted path; list indices as ints.

    Args:
        path: ``a.b.0.c`` or ``a.b[0].c`` (Hydra's override spelling).
        where: Field named by an error.

    Returns:
        ``("a", "b", 0, "c")``.

    Raises:
        ValidationError: An empty part, a bracket that is not ``[integer]``, a
            character other than letters, digits, ``_``, ``.`` and ``[]``.

    """
    if not isinstance(path, str) or not path.strip():
        raise ValidationError(where, f"expected a dotted path such as reference.mu, got "
                                     f"{path!r}")
    text = re.sub(r"\[(\d+)\]", r".\1", path.strip())
    parts: list[str | int] = []
    for p in text.split("."):
        if not _PART.fullmatch(p):
            raise ValidationError(where, f"cannot read {path!r} as a dotted path (keys and "
                                         "list indices: start.pose.1 or start.pose[1])")
        parts.append(int(p) if p.isdigit() else p)
    if isinstance(parts[0], int):
        raise ValidationError(where, f"{path!r} starts with an index; start with a key")
    return tuple(parts)


def normalize(path: str, where: str = "path") -> str:
    """A path in its one spelling: ``start.pose[1]`` -> ``start.pose.1``."""
    return ".".join(str(p) for p in split_path(path, where))


def root_of(path: str) -> str:
    """The first key of a path."""
    return str(split_path(path)[0])


def is_spec_path(path: str) -> bool:
    """Whether a path sets a spec field (its root is a :data:`SPEC_FIELDS` name)."""
    return root_of(path) in SPEC_FIELDS


def check_root(where: str, path: str, known: Iterable[str] = ()) -> str:
    """The normalized path if its root is a spec field or an experiment table.

    Args:
        where: Field named by an error.
        path: The path.
        known: Full paths offered as "did you mean" candidates besides the roots.

    Raises:
        ValidationError: Another root, with the valid roots and the nearest path.

    """
    parts = split_path(path, where)
    if parts[0] in SPEC_FIELDS or parts[0] in EXPERIMENT_ROOTS:
        return ".".join(str(p) for p in parts)
    roots = list(EXPERIMENT_ROOTS) + list(SPEC_FIELDS)
    close = difflib.get_close_matches(str(parts[0]), roots, n=1)
    tail = "".join(f".{p}" for p in parts[1:])
    guess = [f"{close[0]}{tail}"] if close else difflib.get_close_matches(path, list(known),
                                                                          n=1)
    hint = f" Did you mean {guess[0]!r}?" if guess else ""
    extra = f"; e.g. {', '.join(known)}" if known else ""
    raise ValidationError(where, f"unknown path {path!r}: it must start with an experiment "
                                 f"table ({', '.join(EXPERIMENT_ROOTS)}) or a spec field "
                                 f"({', '.join(SPEC_FIELDS)}){extra}.{hint}")


def get_path(data: Any, parts: tuple[str | int, ...]) -> Any:
    """The value at ``parts`` (``KeyError``/``IndexError``/``TypeError`` if absent)."""
    node = data
    for p in parts:
        node = node[p]
    return node


def _show(parts: tuple[str | int, ...]) -> str:
    return ".".join(str(p) for p in parts)


def set_path(data: MutableMapping[str, Any], path: str | tuple[str | int, ...], value: Any,
             *, where: str | None = None, create: bool = True,
             what: str = "the experiment") -> None:
    """Set ``value`` at a dotted path of nested tables and lists, in place.

    Missing tables on the way are created (when ``create``) so that ``plant.kinematic.delay``
    works on an experiment without a ``[plant]`` table; the table that receives the value
    is validated afterwards by its owner. A list index must exist.

    Args:
        data: Nested dicts and lists.
        path: Dotted path or its parts.
        value: New value (deep-copied).
        where: Field named by an error (default: the path).
        create: Create missing tables.
        what: What ``data`` is, for errors at its top level.

    Raises:
        ValidationError: An index into a value that is not a list, an index out of range,
            a key into a value that is not a table, a missing table when not ``create``.

    """
    parts = split_path(path, where or "path") if isinstance(path, str) else tuple(path)
    where = where or _show(parts)
    node: Any = data
    for i, p in enumerate(parts):
        last = i == len(parts) - 1
        at = _show(parts[:i]) or what
        if isinstance(p, int):
            if not isinstance(node, list):
                raise ValidationError(where, f"{at} is {_kind(node)}, not a list: it has no "
                                             f"index {p}")
            if not 0 <= p < len(node):
                valid = f"0..{len(node) - 1}" if node else "none (it is empty)"
                raise ValidationError(where, f"{at} has {len(node)} entries: index {p} is out "
                                             f"of range (valid: {valid})")
        else:
            if not isinstance(node, MutableMapping):
                raise ValidationError(where, f"{at} is {_kind(node)}, not a table: it has no "
                                             f"key {p!r}")
            if p not in node:
                if not last and not create:
                    raise ValidationError(where, f"{at} has no key {p!r}; valid: "
                                                 f"{', '.join(map(str, node)) or 'none'}")
                if not last:
                    if isinstance(parts[i + 1], int):
                        have = [str(k) for k in node]
                        close = difflib.get_close_matches(p, have, n=1)
                        hint = f" Did you mean {close[0]!r}?" if close else ""
                        raise ValidationError(where, f"{_show(parts[:i + 1])} is not set in "
                                                     f"{what}: there is no list to index "
                                                     f"(set {_show(parts[:i + 1])} itself); "
                                                     f"{at} has: {', '.join(have) or 'none'}."
                                                     f"{hint}")
                    node[p] = {}
        if last:
            node[p] = copy.deepcopy(value)
        else:
            if isinstance(node[p], tuple):  # a Python-built experiment's tuple
                node[p] = list(node[p])
            node = node[p]


def _kind(value: Any) -> str:
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, (list, tuple)):
        return "a list"
    return f"the value {value!r}"
