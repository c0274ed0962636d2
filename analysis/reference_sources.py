"""Where an experiment's reference comes from: a generator, a file, or a Python object.

A *resolved reference table* (what a :class:`~analysis.schema.RunTask` carries) has
``kind``, ``dt`` (s), ``steps`` and the kind's parameters:

* ``circle`` / ``butterfly`` / ``pose_regulation`` — the generators of
  :mod:`gmpc.references`, parameters as in :data:`REFERENCE_PARAMS`;
* ``file`` — a CSV or parquet file as ``gmpc run --reference file:PATH`` reads it
  (:mod:`gmpc.reference_files`): ``path`` (absolute), ``sha256`` (of the file's bytes) and
  ``start`` (an inputs file's start pose, optional);
* ``object`` — a :class:`~gmpc.references.Reference` built in Python (or returned by a
  callable of the control period): ``object`` (a :class:`ReferenceSource`), ``name`` and
  ``sha256`` (of its poses, inputs and period);
* ``plan`` — planned through keep-outs (:mod:`analysis.plan_reference`): its keys,
  ``robot`` and ``sha256`` (of the planned reference; planning again must give it).

The content hash is part of the table, hence of the run's identity
(:attr:`~analysis.schema.RunTask.hash`): a run made from other content is never reused.
:func:`build_reference` re-reads a file and refuses it when its hash is no longer the
table's (the file changed after the experiment was loaded). :func:`plain` is the table
as plain data (JSON, hashing, cache keys): the object replaced by its description.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from analysis.plan_reference import planned
from gmpc import references
from gmpc.errors import ValidationError
from gmpc.reference_files import read_reference
from gmpc.references import Reference

__all__ = ["REFERENCE_PARAMS", "GENERATED", "file_sha256", "reference_sha256",
           "ReferenceSource", "build_reference", "plain", "truncate"]

#: Generated reference kinds -> their parameters and defaults.
REFERENCE_PARAMS: dict[str, dict[str, Any]] = {
    "circle": {"mu": 0.15, "omega": 0.2, "start": (0.0, 0.0, 0.0)},
    "butterfly": {"scale": 0.2, "period": 50.0, "start": None, "official_feedforward": False},
    "pose_regulation": {"goal": (0.0, 0.0, 0.0)},
}
#: Kinds made by a generator (the others are ``file`` and ``object``).
GENERATED = tuple(REFERENCE_PARAMS)


def file_sha256(path: str | Path) -> str:
    """SHA-256 (hex) of a file's bytes, read in chunks.

    Raises:
        ValidationError: The file cannot be read (field ``reference.path``).

    """
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    except OSError as exc:
        raise ValidationError("reference.path", f"cannot read {str(path)!r}: "
                                                f"{exc.strerror or exc}") from exc
    return h.hexdigest()


def reference_sha256(ref: Reference) -> str:
    """SHA-256 (hex) of a reference's content: poses, inputs and period (float64 bytes)."""
    h = hashlib.sha256()
    for arr in (ref.poses, ref.u_d, np.array([ref.dt])):
        h.update(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
    return h.hexdigest()


class ReferenceSource:
    """A reference given in Python: a :class:`~gmpc.references.Reference` or a callable.

    A callable takes the control period ``dt`` (s) and returns the reference sampled at
    it; it is called once per period (the experiment's variants may differ in ``dt``).
    Copies of an experiment share the source (it is immutable); its ``str`` is a short
    description (for ``experiment.json``).

    Args:
        source: The reference, or ``dt -> Reference``.
        where: Field named by errors.

    """

    def __init__(self, source: Reference | Callable[[float], Reference],
                 where: str = "reference") -> None:
        if not isinstance(source, Reference) and not callable(source):
            raise ValidationError(where, f"expected a table, a Reference or a callable of dt "
                                         f"returning one, got {type(source).__name__}")
        self.source, self.where = source, where
        self._at: dict[float, Reference] = {}

    def at(self, dt: float) -> Reference:
        """The reference sampled every ``dt`` (s).

        Raises:
            ValidationError: A Reference of another period, or a callable that does not
                return a Reference of period ``dt``.

        """
        dt = float(dt)
        if dt not in self._at:
            if isinstance(self.source, Reference):
                ref = self.source
                if not np.isclose(ref.dt, dt, rtol=1e-9, atol=0):
                    raise ValidationError("dt", f"{dt!r} s differs from the period of the "
                                                f"given Reference ({ref.dt!r} s); pass a "
                                                "callable of dt to sample it at any period")
            else:
                ref = self.source(dt)
                if not isinstance(ref, Reference):
                    raise ValidationError(self.where, f"the callable returned "
                                                      f"{type(ref).__name__}, not a Reference")
                if not np.isclose(ref.dt, dt, rtol=1e-9, atol=0):
                    raise ValidationError(self.where, f"the callable returned a reference of "
                                                      f"period {ref.dt!r} s for dt = {dt!r} s")
            self._at[dt] = ref
        return self._at[dt]

    @property
    def name(self) -> str:
        """The reference's name (a callable's: its ``__name__``)."""
        if isinstance(self.source, Reference):
            return self.source.name
        return str(getattr(self.source, "__name__", "callable"))

    def __deepcopy__(self, memo: dict[int, Any]) -> ReferenceSource:
        return self

    def __str__(self) -> str:
        if isinstance(self.source, Reference):
            r = self.source
            return (f"Reference {r.name!r} ({r.steps} steps, dt {r.dt:g} s, sha256 "
                    f"{reference_sha256(r)[:12]})")
        return f"callable {self.name}(dt)"

    __repr__ = __str__


def truncate(ref: Reference, steps: int) -> Reference:
    """The first ``steps`` steps of ``ref`` (all of it when it is shorter)."""
    steps = min(int(steps), ref.steps)
    if steps == ref.steps:
        return ref
    return Reference(ref.poses[:steps + 1], ref.u_d[:steps], ref.dt, name=ref.name,
                     params={**ref.params, "steps": steps})


def build_reference(ref: Mapping[str, Any]) -> Reference:
    """The :class:`~gmpc.references.Reference` of a resolved reference table.

    Args:
        ref: ``kind``, ``dt`` (s), ``steps`` and the kind's parameters (module docstring).
            A file or object reference shorter than ``steps`` is used whole (an MPC window
            past its end repeats the last pose, :meth:`~gmpc.references.Reference.window`).

    Raises:
        ValidationError: A file whose content hash is not the table's ``sha256``.

    """
    kind, dt, steps = ref["kind"], float(ref["dt"]), int(ref["steps"])
    if kind == "file":
        path = Path(ref["path"])
        before = file_sha256(path)
        out = read_reference(path, dt, start=ref.get("start"))
        after = file_sha256(path)
        if ref.get("sha256") and (before != ref["sha256"] or after != ref["sha256"]):
            raise ValidationError("reference.path", f"{str(path)!r} changed since the "
                                  f"experiment was loaded: sha256 {after}, the experiment "
                                  f"was built with {ref['sha256']}; load it again")
        return truncate(out, steps)
    if kind == "object":
        return truncate(ref["object"].at(dt), steps)
    if kind == "plan":
        out = planned(ref, ref["robot"], dt).reference
        if ref.get("sha256") and reference_sha256(out) != ref["sha256"]:
            raise ValidationError("reference", f"planning again gave another reference "
                                  f"(sha256 {reference_sha256(out)}, the experiment was "
                                  f"loaded with {ref['sha256']}): the planner's time_limit "
                                  "cut it before its iterations; raise time_limit")
        return truncate(out, steps)
    p = {**REFERENCE_PARAMS[kind], **{k: v for k, v in ref.items()
                                     if k not in ("kind", "dt", "steps")}}
    if kind == "circle":
        return references.circle(p["mu"], p["omega"], dt, steps, start=p["start"])
    if kind == "butterfly":
        return references.butterfly(p["scale"], dt, steps, period=p["period"],
                                    start=p["start"],
                                    official_feedforward=p["official_feedforward"])
    return references.pose_regulation(p["goal"], dt, steps)


def plain(ref: Mapping[str, Any]) -> dict[str, Any]:
    """A reference table as plain data: an ``object`` replaced by its description."""
    out = dict(ref)
    if isinstance(out.get("object"), ReferenceSource):
        out["object"] = str(out["object"])
    return out
