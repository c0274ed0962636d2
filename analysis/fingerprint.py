"""The code fingerprint of a run: its import closure and the versions of what it imports.

A stored run is reused on resume only when its task hash matches, and the hash includes
:func:`code_fingerprint`. So that *any* change of the code a run executes makes resume
run it again, the fingerprint is computed, never kept by hand:

* **sources** — the SHA-256 of every module of the run's import closure: starting from
  :data:`RUN_ROOTS` (the module that executes a task), each module's source is parsed
  (:mod:`ast`) and every ``import`` / ``from … import`` it contains — at the top or inside
  a function (the lazy imports of optional backends and plants) — of the packages
  :data:`PACKAGES` is followed, with the ``__init__.py`` of every package on the way. A
  module added to the closure by a new import is in the fingerprint the moment that
  import is written.
* **dependencies** — the SHA-256 of the installed versions of the third-party
  distributions the closure imports (numpy, casadi, cvxpy, scipy, pandas, the solver
  packages clarabel, osqp, scs, MuJoCo and dm_control when installed, ...) and of the
  distributions those always require (the solvers cvxpy ships with), with the Python
  version and the machine type. Upgrading a solver re-runs.
* **version** — ``gmpc.__version__``.

The closure is wider than one run strictly needs (the runner's module imports the plots,
for instance, so a figure change re-runs too): re-running too often costs time, reusing a
stale run would give wrong tables.

Example:
    >>> from analysis.fingerprint import code_fingerprint, import_closure
    >>> "gmpc.kinds.obstacle" in import_closure()
    True
    >>> sorted(code_fingerprint())
    ['dependencies', 'sources', 'version']

"""

from __future__ import annotations

import ast
import functools
import hashlib
import platform
import re
import sys
from collections.abc import Callable, Iterable, Mapping
from importlib import metadata
from pathlib import Path

import gmpc

__all__ = ["PACKAGES", "RUN_ROOTS", "SOURCE_ROOT", "import_closure", "imported_modules",
           "dependency_versions", "compute_fingerprint", "code_fingerprint"]

#: The project's packages: imports of these are followed; others are dependencies.
PACKAGES = ("gmpc", "problems", "dm_tasks", "analysis")

#: Where the closure starts: the module that executes a task (:func:`analysis.runner.execute`).
RUN_ROOTS = ("analysis.runner",)

#: The folder holding :data:`PACKAGES` (the repository root of an editable install).
SOURCE_ROOT = Path(gmpc.__file__).resolve().parent.parent

#: Reads a module's source (a test hook: a test substitutes a changed source).
Reader = Callable[[Path], bytes]


def _read(path: Path) -> bytes:
    return path.read_bytes()


def _module_file(name: str, root: Path) -> Path | None:
    """The source file of module ``name`` under ``root`` (a package's ``__init__.py``)."""
    base = root.joinpath(*name.split("."))
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    return None


#: Where an import statement can start: a line's start, or after ``;`` / ``:`` on one line
#: (``try: import x``). Matches in docstrings are parsed too (harmless: they only widen
#: the closure).
_IMPORT_START = re.compile(rb"(?:^|[;:])[ \t]*(?:from[ \t]+[\w.]+[ \t]+import\b|import[ \t]+\w)",
                           re.M)


def _statements(source: bytes) -> Iterable[str]:
    """The text of each import statement of ``source`` (a parenthesised list joined)."""
    for m in _IMPORT_START.finditer(source):
        start = m.start() + (1 if source[m.start():m.start() + 1] in (b";", b":") else 0)
        end = source.find(b"\n", start)
        end = len(source) if end < 0 else end
        line = source[start:end]
        if b"(" in line and b")" not in line:  # from a import (\n b,\n c)
            close = source.find(b")", end)
            line = source[start:close + 1] if close > 0 else line
        while line.endswith(b"\\"):  # a backslash continuation
            nxt = source.find(b"\n", end + 1)
            nxt = len(source) if nxt < 0 else nxt
            line, end = line[:-1] + source[end + 1:nxt], nxt
        yield line.decode("utf-8", "replace").strip().split(";")[0]


@functools.lru_cache(maxsize=1024)
def _imports(name: str, source: bytes, is_package: bool) -> frozenset[str]:
    """:func:`imported_modules`, memoized on the source (a walk re-parses changed files only)."""
    return frozenset(imported_modules(name, source, is_package=is_package))


def imported_modules(name: str, source: bytes, *, is_package: bool) -> set[str]:
    """Every module name an ``import`` statement of ``source`` may load.

    ``from a import b`` gives both ``a`` and ``a.b`` (``b`` may be a submodule); relative
    imports are resolved against ``name``. Statements inside functions, classes and
    ``if`` / ``try`` blocks count as well as those at the top. (Each statement is found
    by its first words and parsed alone, which is much faster than parsing whole
    modules; a test checks that this finds what :mod:`ast` finds in every module.)

    Args:
        name: Dotted name of the module the source is of.
        source: Its source.
        is_package: Whether it is a package's ``__init__.py``.

    """
    out: set[str] = set()
    for text in _statements(source):
        try:
            tree = ast.parse(text)
        except SyntaxError:
            continue  # a sentence of a docstring that starts like an import
        for node in tree.body:
            if isinstance(node, ast.Import):
                out.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    parts = name.split(".") if is_package else name.split(".")[:-1]
                    parts = parts[:len(parts) - node.level + 1]
                    mod = ".".join([*parts, *([node.module] if node.module else [])])
                else:
                    mod = node.module or ""
                out.add(mod)
                out.update(f"{mod}.{a.name}" for a in node.names if a.name != "*")
    return {m for m in out if m}


def import_closure(roots: Iterable[str] = RUN_ROOTS, *, root: Path = SOURCE_ROOT,
                   read: Reader = _read) -> dict[str, Path]:
    """The modules of :data:`PACKAGES` that ``roots`` import, directly or not.

    Args:
        roots: Dotted module names to start from.
        root: The folder holding the packages.
        read: Reads a source file.

    Returns:
        Module name -> source file, sorted by name.

    """
    return dict(sorted(_walk(tuple(roots), root, read)[0].items()))


def _walk(roots: tuple[str, ...], root: Path, read: Reader
          ) -> tuple[dict[str, Path], set[str], dict[str, bytes]]:
    """(closure, external top-level modules imported, sources read)."""
    seen: dict[str, Path] = {}
    sources: dict[str, bytes] = {}
    external: set[str] = set()
    todo = list(roots)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        top = name.split(".")[0]
        if top not in PACKAGES:
            external.add(top)
            continue
        path = _module_file(name, root)
        if path is None:  # ``from pkg import attribute``: not a module
            continue
        seen[name] = path
        sources[name] = read(path)
        parts = name.split(".")
        todo += [".".join(parts[:i]) for i in range(1, len(parts))]  # parents run first
        todo += _imports(name, sources[name], path.name == "__init__.py")
    return seen, external, sources


def _requirement_names(dist: str) -> list[str]:
    """Names of the distributions ``dist`` always requires (not those of its extras)."""
    try:
        reqs = metadata.requires(dist) or []
    except metadata.PackageNotFoundError:
        return []
    return [m.group(0) for r in reqs if "extra ==" not in r
            and (m := re.match(r"[A-Za-z0-9][A-Za-z0-9._-]*", r))]


def _canonical(dist: str) -> str:
    return re.sub(r"[-_.]+", "-", dist).lower()


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _distributions(modules: Iterable[str]) -> set[str]:
    """The installed distributions providing the top-level ``modules`` (stdlib left out)."""
    out, unknown = set(), []
    for m in modules:
        if m in sys.stdlib_module_names:
            continue
        if _version(m) is not None:  # most import names are their distribution's name
            out.add(m)
        else:
            unknown.append(m)
    if unknown:  # e.g. an import name that is not the distribution's (slower lookup)
        by_module = metadata.packages_distributions()
        out |= {d for m in unknown for d in by_module.get(m, [])}
    return out


def dependency_versions(modules: Iterable[str]) -> dict[str, str]:
    """Installed versions of the distributions behind ``modules`` and their requirements.

    Args:
        modules: Top-level names of imported modules; the standard library's and those
            of no installed distribution (the project's own) are left out.

    Returns:
        Canonical distribution name -> version, sorted, for each installed distribution
        among them and among what they always require (cvxpy's solver packages); plus
        ``python`` and ``machine``.

    """
    dists = _distributions(modules)
    dists |= {r for d in list(dists) for r in _requirement_names(d)}
    versions: dict[str, str] = {}
    for d in dists:
        v = _version(d)
        if v is not None:
            versions[_canonical(d)] = v
    versions.pop("gmpc", None)  # its sources are hashed themselves
    versions["python"] = platform.python_version()
    versions["machine"] = platform.machine()
    return dict(sorted(versions.items()))


def _digest(items: Mapping[str, bytes | str]) -> str:
    h = hashlib.sha256()
    for key, value in items.items():
        body = value.encode() if isinstance(value, str) else value
        h.update(f"{key}\0{len(body)}\0".encode())
        h.update(body)
    return h.hexdigest()[:16]


def compute_fingerprint(roots: Iterable[str] = RUN_ROOTS, *, root: Path = SOURCE_ROOT,
                        read: Reader = _read) -> dict[str, str]:
    """:func:`code_fingerprint` computed now (nothing cached), from any sources.

    Args:
        roots: Where the import closure starts.
        root: The folder holding the packages.
        read: Reads a source file (a test passes one that changes a module).

    Returns:
        ``{"version": gmpc.__version__, "sources": sha256[:16], "dependencies":
        sha256[:16]}``.

    """
    _, external, sources = _walk(tuple(roots), root, read)
    return {"version": gmpc.__version__,
            "sources": _digest(dict(sorted(sources.items()))),
            "dependencies": _dependency_digest(frozenset(external))}


@functools.lru_cache(maxsize=8)
def _dependency_digest(external: frozenset[str]) -> str:
    """Digest of :func:`dependency_versions` (the installed set does not change in a process)."""
    return _digest(dependency_versions(sorted(external)))


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> dict[str, str]:
    """The fingerprint of the code every run executes (module docstring); once per process.

    Returns:
        ``{"version", "sources", "dependencies"}`` (short SHA-256 hex digests).

    """
    return compute_fingerprint(read=_read)  # looked up now: a test may substitute it
