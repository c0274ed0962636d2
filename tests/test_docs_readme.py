"""The README cannot rot: its ``python`` blocks run, in order, as one script; it stays short.

The blocks are joined in the order they appear (a later block may use the names of an
earlier one, as a reader who pastes them one after the other would) and executed in a
fresh namespace with the working directory in a temporary folder, so a block that writes
files leaves nothing in the repository.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)
#: What a newcomer reads before the docs take over.
MAX_LINES = 200


def python_blocks(text: str) -> list[str]:
    """The ``python`` fenced blocks of a Markdown text, in order."""
    return BLOCK.findall(text)


def test_the_block_finder_finds_fenced_python_only() -> None:
    text = ("a\n```python\nx = 1\n```\n    indented = 0\n```console\n$ ls\n```\n"
            "```python\ny = x\n```\n")
    assert python_blocks(text) == ["x = 1\n", "y = x\n"]


def test_readme_is_short() -> None:
    n = len(README.read_text(encoding="utf-8").splitlines())
    assert n <= MAX_LINES, f"README.md has {n} lines; move detail into docs/ (at most {MAX_LINES})"


def test_readme_links_the_tutorials_and_the_docs_map() -> None:
    text = README.read_text(encoding="utf-8")
    links = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text)
    for target in links:
        assert (ROOT / target).exists(), f"README links {target}, which does not exist"
    for needed in ("docs/examples/tutorials/plot_02_linearization_ablation.py",
                   "docs/examples/tutorials/plot_03_backends_solvers.py",
                   "docs/theory/index.rst", "docs/reproducing.rst", "docs/benchmarks.md",
                   "docs/command_line.rst"):
        assert needed in links, f"README does not link {needed}"
    commands = re.findall(r"^    (make \w+)$", text, re.M)
    assert commands == ["make demo", "make test"]


def test_readme_python_runs_as_one_script(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    blocks = python_blocks(README.read_text(encoding="utf-8"))
    assert blocks, "README.md has no python block"
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "__readme__"}
    exec(compile("\n".join(blocks), str(README), "exec"), namespace)  # noqa: S102
    out = capsys.readouterr().out
    # what the comments of the first script promise
    improved = float(re.search(r"improved: e_p after 20 s = (\S+) m", out).group(1))
    naive = float(re.search(r"naive: +e_p after 20 s = (\S+) m", out).group(1))
    assert improved < 1e-4 < 1e-2 < naive
    assert len(namespace["df"]) == 1000  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []


#: Markdown pages of the docs whose ``python`` blocks are one script each.
DOC_PAGES = sorted(p for p in (ROOT / "docs").rglob("*.md")
                   if "_build" not in p.parts and python_blocks(p.read_text(encoding="utf-8")))


def test_docs_pages_with_python_are_found() -> None:
    names = {p.name for p in DOC_PAGES}
    assert {"quickstart.md", "constraints_obstacles.md"} <= names


@pytest.mark.parametrize("page", DOC_PAGES, ids=[p.name for p in DOC_PAGES])
def test_docs_page_python_runs_as_one_script(page: Path, tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code = "\n".join(python_blocks(page.read_text(encoding="utf-8")))
    exec(compile(code, str(page), "exec"), {"__name__": "__docs__"})  # noqa: S102
