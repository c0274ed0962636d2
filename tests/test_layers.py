"""The house's import rules: the layer contract, no cycles, no function-local imports.

The layers (``[tool.importlinter]`` in ``pyproject.toml``, docs page "Architecture") follow
the data flow; ``lint-imports`` checks them. Two rules it does not check are checked here:
no import cycles between project modules, and no project module imported inside a
function (the usual way to hide a cycle) — except :mod:`dm_tasks`, which needs the optional
MuJoCo extra and is therefore imported where a MuJoCo plant is asked for.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import grimp

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("gmpc", "problems", "dm_tasks", "analysis")
#: Project packages that may be imported lazily: they need an optional extra.
LAZY_OK = ("dm_tasks",)


def test_the_layer_contract_holds():
    exe = Path(sys.executable).with_name("lint-imports")
    out = subprocess.run([str(exe)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert "Contracts: 1 kept, 0 broken." in out.stdout


def _cycles(graph: grimp.ImportGraph) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.find_modules_directly_imported_by(v):
            if w not in graph.modules:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in sorted(graph.modules):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles():
    graph = grimp.build_graph(*PACKAGES, exclude_type_checking_imports=True)
    # a package's __init__ re-exporting its submodules is not a cycle of the data flow
    for pkg in [m for m in graph.modules if graph.find_children(m)]:
        for child in graph.find_children(pkg):
            if graph.direct_import_exists(importer=pkg, imported=child):
                graph.remove_import(importer=pkg, imported=child)
    assert _cycles(graph) == []


def test_no_function_local_imports_of_project_modules():
    # One exception: a package's __init__ may load its own submodules on first use (PEP 562,
    # gmpc.backends: CVXPY and the CasADi backends are not imported by a process that only
    # validates a spec); such an import stays inside the package, so it cannot hide a layer
    # crossing, and grimp still sees it.
    found = []
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            own = ".".join(f.relative_to(ROOT).parent.parts) + "." if f.name == "__init__.py" \
                else None
            tree = ast.parse(f.read_text())
            for node in ast.walk(tree):
                if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    continue
                for sub in ast.walk(node):
                    if isinstance(sub, ast.ImportFrom) and sub.level == 0 and sub.module:
                        mods = [sub.module]
                        if own is not None and sub.module + "." == own:  # from pkg import sub
                            mods = [own + a.name for a in sub.names]
                    elif isinstance(sub, ast.Import):
                        mods = [a.name for a in sub.names]
                    else:
                        continue
                    for mod in mods:
                        top = mod.split(".")[0]
                        if own is not None and mod.startswith(own):
                            continue
                        if top in PACKAGES and top not in LAZY_OK:
                            found.append(f"{f.relative_to(ROOT)}:{sub.lineno} imports {mod}")
    assert found == []


def test_every_module_is_in_a_layer():
    import tomllib

    layers = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"][
        "contracts"][0]["layers"]
    named = {m.strip() for layer in layers for m in layer.replace("|", ":").split(":")}
    graph = grimp.build_graph(*PACKAGES, exclude_type_checking_imports=True)
    loose = sorted(m for m in graph.modules
                   if m not in PACKAGES and not any(m == n or m.startswith(n + ".")
                                                    for n in named))
    assert loose == []
