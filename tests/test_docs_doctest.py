"""Doctests without Sphinx: the ``>>>`` examples of the library and of the theory pages.

The same examples run under ``sphinx-build -b doctest`` (``sphinx.ext.doctest`` is on in
``docs/conf.py``); this test needs neither Sphinx nor ``make``. Modules are found by
scanning the sources for ``>>>``, so a new example is picked up without editing this file.
The theory pages (``docs/theory/*.rst``) pin every formula they derive to the code.
"""

from __future__ import annotations

import doctest
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("gmpc", "problems", "dm_tasks", "analysis")
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
_GENERATED = {"_build", "auto_examples", "_generated"}


def _modules_with_examples() -> list[str]:
    names = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            if ">>>" not in path.read_text(encoding="utf-8"):
                continue
            parts = path.relative_to(ROOT).with_suffix("").parts
            names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def _pages_with_examples() -> list[Path]:
    docs = ROOT / "docs"
    if not docs.is_dir():
        return []
    return sorted(
        p
        for p in docs.rglob("*.rst")
        if not _GENERATED & set(p.relative_to(docs).parts)
        and ">>>" in p.read_text(encoding="utf-8")
    )


MODULES = _modules_with_examples()
PAGES = _pages_with_examples()


def _run(tests: list[doctest.DocTest]) -> tuple[doctest.TestResults, str]:
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    out: list[str] = []
    for test in tests:
        runner.run(test, out=out.append)
    return runner.summarize(verbose=False), "".join(out)


def test_examples_are_found() -> None:
    assert {"gmpc.spec", "gmpc.lie._se2_type"} <= set(MODULES)
    assert any(p.parent.name == "theory" for p in PAGES)


@pytest.mark.parametrize("name", MODULES)
def test_module_examples(name: str) -> None:
    module = importlib.import_module(name)
    tests = doctest.DocTestFinder().find(module, name)
    collected = sum(len(t.examples) for t in tests)
    assert collected > 0, f"{name} mentions '>>>' but no example was collected"
    result, report = _run(tests)
    assert result.failed == 0, report


@pytest.mark.parametrize("name", ["gmpc.spec", "gmpc.lie._se2_type"])
def test_examples_actually_run(name: str) -> None:
    result, report = _run(doctest.DocTestFinder().find(importlib.import_module(name), name))
    assert result.attempted > 0 and result.failed == 0, report


@pytest.mark.parametrize("page", [  # a page whose examples use dm_tasks needs the mujoco extra
    pytest.param(p, marks=pytest.mark.extra("mujoco") if "dm_tasks" in p.read_text() else ())
    for p in PAGES], ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_page_examples(page: Path) -> None:
    text = page.read_text(encoding="utf-8")
    test = doctest.DocTestParser().get_doctest(text, {}, page.name, str(page), 0)
    result, report = _run([test])
    assert result.attempted > 0
    assert result.failed == 0, report
