"""The registry of declaration kinds: constraints and costs, one class per kind.

A kind is a frozen dataclass subclassing :class:`Declaration`, in its own module,
registered with :func:`register`. Its class declares everything the rest of the library
needs to know about it:

* ``kind`` — its name in a spec (``{"kind": "obstacle", ...}`` / a TOML table);
* ``keys`` — its keys (:class:`Key`): name, check (type, range, message), default,
  documentation, and the formulation capabilities a non-default value needs;
* ``needs`` — the formulation capabilities the kind needs at all
  (:data:`CAPABILITIES`; a formulation declares its own in one place,
  :attr:`problems.base.Formulation.capabilities`);
* its stage parameters, its symbolic terms (through the OCP object, so both backends
  take them) and how it is measured on a run (:mod:`gmpc.kinds.terms`).

Spec validation, TOML loading, the "valid: …" messages, ``gmpc list constraints`` and
``gmpc list costs`` and the formulation support checks all read this registry; there is
no other list of kinds.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

from gmpc.errors import GMPCError, ValidationError, unknown_name
from gmpc.kinds.values import Check, soft
from gmpc.ocp import Soft

if TYPE_CHECKING:
    import numpy as np

    from gmpc.kinds.measure import Measured
    from gmpc.kinds.terms import Layout, TermContext
    from gmpc.references import Reference

__all__ = ["Key", "REQUIRED", "Declaration", "register", "CONSTRAINTS", "COSTS", "CAPABILITIES",
           "get_kind", "parse", "to_dicts", "check_formulation", "supports", "Capable",
           "plain"]

#: Formulation capabilities a kind or key may need:
#: ``geometry`` — the formulation gives the robot's pose relative to the reference
#: (:meth:`problems.base.Formulation.relative_pose`): corridors and keep-outs;
#: ``linearized`` — its geometric constraints are expanded to first order about a guess
#: each step (a convex formulation, GMPC): half-plane options such as ``normal`` and
#: ``detour``.
CAPABILITIES = {
    "geometry": "gives the pose relative to the reference (corridors, keep-outs)",
    "linearized": "a convex QP whose geometric constraints are linearized about a guess "
                  "(half-plane options)",
}


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: Default of a key that must be given.
REQUIRED: Any = _Required()


@dataclass(frozen=True)
class Key:
    """One key of a kind: how it is checked, its default, what it means.

    Attributes:
        name: The key (a dataclass field of the kind of the same name).
        check: ``(field, value) -> stored value``; raises a ValidationError naming the
            field (:mod:`gmpc.kinds.values`).
        doc: One line: meaning and units.
        default: The default, or :data:`REQUIRED`.
        needs: Formulation capabilities a value other than the default needs
            (:data:`CAPABILITIES`); a formulation without them refuses it.
    """

    name: str
    check: Check
    doc: str
    default: Any = REQUIRED
    needs: tuple[str, ...] = ()

    @property
    def required(self) -> bool:
        """Whether the key must be given."""
        return self.default is REQUIRED


class Capable(Protocol):
    """What the support check needs of a formulation."""

    name: ClassVar[str]
    capabilities: ClassVar[frozenset[str]]


class Declaration:
    """Base of every constraint and cost kind (subclasses are frozen dataclasses).

    Attributes:
        kind: Registry name.
        role: ``constraint`` or ``cost``.
        keys: The kind's keys, in their TOML order.
        needs: Formulation capabilities the kind needs.
        unique: At most one declaration of this kind in a spec.
        summary: One line for ``gmpc list`` and the docs.
        is_keep_out: Whether it is a keep-out (a shape the robot must stay out of): the
            plants, plots, MuJoCo scenes, start check and fallbacks then ask its
            :meth:`shape_at`.
    """

    kind: ClassVar[str]
    role: ClassVar[str] = "constraint"
    keys: ClassVar[tuple[Key, ...]] = ()
    needs: ClassVar[tuple[str, ...]] = ()
    unique: ClassVar[bool] = False
    summary: ClassVar[str] = ""
    is_keep_out: ClassVar[bool] = False
    #: Whether its terms read the next stage's parameters (a CBF).
    reads_next_stage: ClassVar[bool] = False

    def __post_init__(self) -> None:
        for key in self.keys:
            v = getattr(self, key.name)
            if v is None and key.default is None:
                continue
            object.__setattr__(self, key.name, key.check(f"{self.role}s.{self.kind}.{key.name}",
                                                         v))
        self.validate()

    def validate(self) -> None:
        """Checks across keys (after each key's own); raise a ValidationError."""

    # ---------------------------------------------------------------- stage data and terms
    def param_width(self, layout: Layout) -> int:
        """Number of stage parameters the declaration adds per stage (default 0)."""
        return 0

    def params(self, reference: Reference, t: np.ndarray, layout: Layout) -> np.ndarray:
        """Its stage-parameter columns ``(K + 1, param_width)`` at the times ``t`` (s)."""
        raise GMPCError(f"kind {self.kind!r} declares parameters but gives none")

    def terms(self, ctx: TermContext) -> list[Any]:
        """Its OCP terms (:mod:`gmpc.ocp`: costs and constraints), built once."""
        return []

    def guidance_terms(self, ctx: TermContext) -> list[Any]:
        """Terms appended after every declaration's own (soft guidance, e.g. a detour)."""
        return []

    def measure(self, run: Measured) -> dict[str, Any]:
        """What it measures on a run (:func:`gmpc.kinds.measure.evaluate`).

        Any of ``violation`` ``(T,)`` (the largest excess, combined by max),
        ``rate_active`` and ``rate_violation``.
        """
        return {}

    # ---------------------------------------------------------------- plain data
    def to_dict(self) -> dict[str, Any]:
        """Plain-data table (TOML-writable; ``None`` values omitted); :func:`parse` inverts it."""
        row: dict[str, Any] = {"kind": self.kind}
        for key in self.keys:
            v = getattr(self, key.name)
            if v is None:
                continue
            row[key.name] = plain(v)
        return row


def plain(v: Any) -> Any:
    """A key's value as plain data (lists for tuples, ``{l1, l2}`` for a penalty)."""
    if isinstance(v, Soft):
        return {"l1": v.l1, "l2": v.l2}
    if isinstance(v, tuple):
        return [plain(x) for x in v]
    return v


#: Constraint kinds by name (filled by :func:`register`).
CONSTRAINTS: dict[str, type[Declaration]] = {}
#: Cost kinds by name (filled by :func:`register`).
COSTS: dict[str, type[Declaration]] = {}


def register(cls: type[Declaration]) -> type[Declaration]:
    """Class decorator adding a kind to its registry; a duplicate name is an error.

    The class must be a dataclass whose fields are its keys.
    """
    table = CONSTRAINTS if cls.role == "constraint" else COSTS
    if cls.kind in CONSTRAINTS or cls.kind in COSTS:
        raise GMPCError(f"kind {cls.kind!r} is already registered")
    fields = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    missing = [k.name for k in cls.keys if k.name not in fields]
    if missing:
        raise GMPCError(f"kind {cls.kind!r}: keys {missing} are not fields of {cls.__name__}")
    for cap in {*cls.needs, *(c for k in cls.keys for c in k.needs)}:
        if cap not in CAPABILITIES:
            raise unknown_name(f"kind {cls.kind!r} needs", cap, CAPABILITIES)
    table[cls.kind] = cls
    return cls


def get_kind(name: str, role: str = "constraint", field: str = "kind") -> type[Declaration]:
    """The registered kind ``name`` of ``role``; an unknown name lists the valid ones."""
    table = CONSTRAINTS if role == "constraint" else COSTS
    if name not in table:
        raise unknown_name(field, str(name), table)
    return table[name]


def _from_dict(field: str, d: dict[str, Any], role: str) -> Declaration:
    for k in d:
        if not isinstance(k, str):
            raise ValidationError(field, f"keys must be names, got {k!r}")
    kind = d.get("kind")
    if not isinstance(kind, str):
        table = CONSTRAINTS if role == "constraint" else COSTS
        raise ValidationError(f"{field}.kind", f"expected a kind name, got {kind!r}; valid: "
                                               f"{', '.join(sorted(table))}")
    cls = get_kind(kind, role, f"{field}.kind")
    names = [k.name for k in cls.keys]
    bad = sorted(set(d) - set(names) - {"kind"})
    if bad:
        close = difflib.get_close_matches(bad[0], names, n=1)
        hint = f" Did you mean {close[0]!r}?" if close else ""
        raise ValidationError(field, f"unknown keys {bad} for kind {kind!r}; valid: "
                                     f"{', '.join(names)}.{hint}")
    missing = [k.name for k in cls.keys if k.required and k.name not in d]
    if missing:
        raise ValidationError(f"{field}.{missing[0]}",
                              f"kind {kind!r} needs {', '.join(missing)} "
                              f"({cls.keys[names.index(missing[0])].doc})")
    args = {k: v for k, v in d.items() if k != "kind"}
    if "soft" in args and "soft" in names:  # a shared key: named by the table's position
        args["soft"] = soft(f"{field}.soft", args["soft"])
    return cls(**args)


def parse(value: Any, role: str = "constraint",
          field: str | None = None) -> tuple[Declaration, ...]:
    """Declarations from a sequence of declarations and/or tables with a ``kind`` key.

    Args:
        value: The declarations (``None`` = none).
        role: ``constraint`` or ``cost``: which registry the kinds come from.
        field: The spec field for messages (default: ``constraints`` or ``costs``).

    Raises:
        ValidationError: An unknown kind or key, a missing or bad value (naming the
            field), more than one of a ``unique`` kind.

    Example:
        >>> parse([{"kind": "obstacle", "centre": [1, 0], "radius": 0.1}])[0].kind
        'obstacle'

    """
    field = field or ("constraints" if role == "constraint" else "costs")
    table = CONSTRAINTS if role == "constraint" else COSTS
    if value is None:
        return ()
    if isinstance(value, (dict, str, bytes)) or not isinstance(value, Sequence):
        raise ValidationError(field, f"expected a list of {role} tables, got "
                                     f"{type(value).__name__}")
    out: list[Declaration] = []
    for i, d in enumerate(value):
        if isinstance(d, Declaration) and d.role == role:
            out.append(d)
        elif isinstance(d, dict):
            out.append(_from_dict(f"{field}[{i}]", d, role))
        else:
            raise ValidationError(f"{field}[{i}]", f"expected a table with a kind "
                                                   f"({', '.join(sorted(table))}), got {d!r}")
    for name, cls in table.items():
        if cls.unique and sum(d.kind == name for d in out) > 1:
            raise ValidationError(field, f"at most one {name!r}")
    return tuple(out)


def to_dicts(decls: Iterable[Declaration]) -> list[dict[str, Any]]:
    """Plain-data tables (TOML-writable) of declarations; :func:`parse` inverts it."""
    return [d.to_dict() for d in decls]


def supports(capabilities: Iterable[str], cls: type[Declaration]) -> bool:
    """Whether a formulation with ``capabilities`` has every one kind ``cls`` needs."""
    return set(cls.needs) <= set(capabilities)


def check_formulation(decls: Sequence[Declaration], formulation: Capable,
                      field: str = "constraints") -> None:
    """Raise one ValidationError if ``formulation`` cannot take a declaration or an option.

    An option is a key set to a value other than its default; one that needs a capability
    the formulation lacks is refused, naming the formulation and the keys it takes:
    nothing is ignored.
    """
    caps = set(formulation.capabilities)
    for i, d in enumerate(decls):
        cls = type(d)
        if not supports(caps, cls):
            table = CONSTRAINTS if d.role == "constraint" else COSTS
            takes = sorted(k for k, c in table.items() if supports(caps, c))
            raise ValidationError(
                f"{field}[{i}].kind", f"formulation {formulation.name!r} cannot express "
                f"{d.kind!r}; it takes {', '.join(takes)}")
        for key in cls.keys:
            if key.needs and not set(key.needs) <= caps and getattr(d, key.name) != key.default:
                takes = [k.name for k in cls.keys if set(k.needs) <= caps]
                need = "; ".join(CAPABILITIES[c] for c in key.needs if c not in caps)
                raise ValidationError(
                    f"{field}[{i}].{key.name}",
                    f"formulation {formulation.name!r} does not take {key.name!r} on "
                    f"{d.kind!r} (it needs a formulation that {need}); {d.kind!r} keys it "
                    f"takes: {', '.join(takes)}")
