"""Docs that cannot rot: every dotted project name in the README, the docs and the
docstrings resolves, and the data-flow diagrams write calls a user can type.

A name is a dotted path that starts with one of the project's packages (``gmpc.``,
``problems.``, ``analysis.``, ``dm_tasks.``), such as ``gmpc.backends.compile_ocp`` or
``analysis.tables.load_tables``, or with one of ``gmpc``'s subpackages, which the docs
often write without the prefix (``backends.compile_ocp``): it resolves when importing its
longest module prefix and taking the rest as attributes works (a dataclass field or an
annotated attribute of a class counts). Paths of files (``problems/gmpc.py``) are not names.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import re
import sys
from functools import cache
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("gmpc", "problems", "analysis", "dm_tasks")
_GENERATED = {"_build", "auto_examples", "_generated"}
#: A project name: not part of a path or of a longer word.
_DOTTED = r"(?<![\w./\-])((?:{})(?:\.[A-Za-z_]\w*)+)(?![\w/-])"
NAME = re.compile(_DOTTED.format("|".join(PACKAGES)))
#: Endings that make a dotted word a file name (``gmpc.gif``), not a project name.
FILE_ENDINGS = {"py", "md", "rst", "toml", "json", "csv", "parquet", "npz", "png", "svg",
                "gif", "mp4", "txt", "html"}


#: ``gmpc``'s subpackages, which the docs also name without the ``gmpc.`` prefix
#: (``backends.compile_ocp``, ``lie.se2.exp``): such a name is read as ``gmpc.`` + name.
SUBPACKAGES = ("backends", "controllers", "lie", "plants")
SHORT = re.compile(_DOTTED.format("|".join(SUBPACKAGES)))


def names_in(text: str) -> set[str]:
    """The project names written in ``text`` (short ones completed with ``gmpc.``)."""
    found = set(NAME.findall(text)) | {f"gmpc.{n}" for n in SHORT.findall(text)}
    return {n for n in found if n.rsplit(".", 1)[1] not in FILE_ENDINGS}


#: A placeholder standing for a module or object in a dotted call, e.g.
#: ``problems.<formulation>.ocp(spec)``: no one can type it.
PLACEHOLDER = re.compile(r"\b(?:{})(?:\.\w+)*\.<\w+>".format("|".join(PACKAGES)))


def _doc_files() -> list[Path]:
    docs = ROOT / "docs"
    files = [ROOT / "README.md"]
    for pattern in ("*.rst", "*.md", "*.py"):
        files += [p for p in sorted(docs.rglob(pattern))
                  if not _GENERATED & set(p.relative_to(docs).parts)]
    return files


def _docstrings(path: Path) -> str:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    nodes = [tree, *(n for n in ast.walk(tree)
                     if isinstance(n, ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef))]
    return "\n".join(d for n in nodes if (d := ast.get_docstring(n, clean=False)))


def _sources() -> dict[str, str]:
    """Text to check: the README and docs pages whole, the library's docstrings."""
    out = {str(p.relative_to(ROOT)): p.read_text(encoding="utf-8") for p in _doc_files()}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            out[f"{path.relative_to(ROOT)} (docstrings)"] = _docstrings(path)
    return out


def _class_has(cls: type, attr: str) -> bool:
    if hasattr(cls, attr):
        return True
    if dataclasses.is_dataclass(cls) and attr in {f.name for f in dataclasses.fields(cls)}:
        return True
    return any(attr in getattr(k, "__annotations__", {}) for k in cls.__mro__)


@cache
def resolves(name: str) -> bool:
    """Whether the dotted ``name`` imports (longest module prefix, then attributes)."""
    parts = name.split(".")
    obj: Any = None
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        rest = parts[i:]
        break
    else:
        return False
    for attr in rest:
        if hasattr(obj, attr):
            obj = getattr(obj, attr)
        elif isinstance(obj, type) and _class_has(obj, attr):
            return True  # a field or annotated attribute: there is no object to descend into
        else:
            return False
    return True


SOURCES = _sources()


def test_sources_are_found() -> None:
    assert "README.md" in SOURCES and "gmpc/__init__.py (docstrings)" in SOURCES
    assert any(k.startswith("docs/theory/") for k in SOURCES)
    found = set().union(*(names_in(text) for text in SOURCES.values()))
    assert {"gmpc.ocp", "analysis.decay.decay_rate"} <= found


def test_the_resolver_tells_names_that_exist_from_names_that_do_not() -> None:
    assert resolves("gmpc.backends.compile_ocp") and resolves("gmpc.lie.se2.exp")
    assert resolves("gmpc.record.RunRecord.to_frame") and resolves("gmpc.spec.Spec.horizon")
    assert resolves("problems.get") and resolves("analysis.experiment.code_fingerprint")
    # the names the issue found in the docs: neither exists
    assert not resolves("gmpc.backends.compile_problem")
    assert not resolves("problems.gmpc.ocp")
    assert names_in("see problems/gmpc.py, `gmpc.lie.se2`, :func:`~gmpc.ocp.OCP`, "
                    "runs/gmpc.gif, 'gmpc.gif', gmpc.lie.se2.exp(x).") == {
        "gmpc.lie.se2", "gmpc.ocp.OCP", "gmpc.lie.se2.exp"}
    assert names_in("StageModel -> backends.compile_problem(spec)") == {
        "gmpc.backends.compile_problem"}
    assert PLACEHOLDER.search("problems.<formulation>.ocp(spec)")


@pytest.mark.parametrize("source", sorted(SOURCES))
def test_every_dotted_name_resolves(source: str) -> None:
    names = sorted(names_in(SOURCES[source]))
    missing = [n for n in names if not resolves(n)]
    assert not missing, f"{source}: names that do not resolve: {missing}"


@pytest.mark.parametrize("source", sorted(SOURCES))
def test_diagrams_write_callable_forms(source: str) -> None:
    bad = PLACEHOLDER.findall(SOURCES[source])
    assert not bad, f"{source}: write a call a user can type, not {bad}"


def test_the_pipeline_runs_as_the_diagrams_write_it() -> None:
    """README, docs index and architecture page, ``gmpc`` docstring: the same calls."""
    import problems
    from gmpc.backends import compile_ocp
    from gmpc.spec import Spec

    spec = Spec(formulation="gmpc", scheme="naive").resolved()
    ocp = problems.get(spec.formulation).ocp(spec)
    compiled = compile_ocp(ocp, spec.backend, spec.solver)
    assert compiled is not None
    with pytest.raises(AttributeError):
        problems.gmpc.ocp(spec)  # the module of the formulation is not the formulation
    diagrams = {k: v for k, v in SOURCES.items()
                if k in ("README.md", "docs/index.rst", "docs/architecture.rst",
                         "gmpc/__init__.py (docstrings)")}
    assert len(diagrams) == 4
    for source, text in diagrams.items():
        assert "problems.get(" in text and ".ocp(" in text, source
    assert "gmpc" in sys.modules
