"""The registry in words: ``gmpc list constraints`` / ``gmpc list costs`` and the docs table.

Both are rendered from the registry (:mod:`gmpc.kinds.registry`), so a new kind appears in
them without an edit here; a test checks that the docs page holds today's table.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from gmpc.kinds.registry import CAPABILITIES, CONSTRAINTS, COSTS, plain, supports

__all__ = ["describe", "help_lines", "reference_table", "capabilities_list"]


def describe(role: str = "constraint") -> list[dict[str, Any]]:
    """One row per kind of ``role``: name, summary, keys (default, meaning), needs.

    Example:
        >>> [r["kind"] for r in describe()][:2]
        ['cbf', 'corridor']

    """
    table = CONSTRAINTS if role == "constraint" else COSTS
    rows = []
    for name in sorted(table):
        cls = table[name]
        keys = []
        for k in cls.keys:
            default = "required" if k.required else repr(plain(k.default))
            keys.append({"name": k.name, "default": default, "doc": k.doc,
                         "needs": list(k.needs)})
        rows.append({"kind": name, "summary": cls.summary, "keys": keys,
                     "needs": list(cls.needs)})
    return rows


def help_lines(role: str, formulations: Mapping[str, Iterable[str]]) -> list[str]:
    """``gmpc list constraints`` (or ``costs``): each kind, its keys, who takes it.

    Args:
        role: ``constraint`` or ``cost``.
        formulations: Formulation name → its capabilities.
    """
    table = CONSTRAINTS if role == "constraint" else COSTS
    out = []
    for row in describe(role):
        cls = table[row["kind"]]
        takes = [f for f, caps in formulations.items() if supports(caps, cls)]
        out.append(f"  {row['kind']:12s} {row['summary']}")
        out.append(f"  {'':12s} formulations: {', '.join(takes) or 'none'}")
        for k in row["keys"]:
            only = [f for f, caps in formulations.items() if set(k["needs"]) <= set(caps)]
            note = f" [only {', '.join(only)}]" if k["needs"] else ""
            out.append(f"  {'':14s}{k['name']:11s} {k['default']:12s} {k['doc']}{note}")
    if not out:
        out.append("  (none registered)")
    return out


def reference_table(role: str = "constraint") -> str:
    """The docs' reference table of the kinds of ``role`` (reStructuredText list-table)."""
    lines = [".. list-table::", "   :header-rows: 1", "   :widths: 14 30 56", "",
             "   * - kind", "     - needs", "     - keys (default): meaning"]
    for row in describe(role):
        needs = ", ".join(f"``{n}``" for n in row["needs"]) or "any formulation"
        summary = row["summary"].replace("*", r"\*")
        lines += [f"   * - ``{row['kind']}``", f"     - {needs}", f"     - {summary}", ""]
        for k in row["keys"]:
            extra = f" (needs ``{', '.join(k['needs'])}``)" if k["needs"] else ""
            lines.append(f"       * ``{k['name']}`` ({k['default']}): {k['doc']}{extra}")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def capabilities_list() -> str:
    """The docs' list of formulation capabilities (reStructuredText bullets)."""
    return "\n".join(f"* ``{c}`` — {d}" for c, d in CAPABILITIES.items()) + "\n"
