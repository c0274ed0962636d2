"""The docs gallery's page store (docs/_gallery_cache.py): reuse only what the same code made."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def cache(monkeypatch, tmp_path):
    spec = importlib.util.spec_from_file_location("_gallery_cache",
                                                  ROOT / "docs" / "_gallery_cache.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    monkeypatch.setenv("GMPC_DOCS_GALLERY", str(tmp_path / "store"))
    return mod


def _build(gallery: Path, name: str, text: str) -> None:
    """What sphinx-gallery leaves for one executed example."""
    (gallery / "images" / "thumb").mkdir(parents=True, exist_ok=True)
    (gallery / f"{name}.rst").write_text(text)
    (gallery / f"{name}.py.md5").write_text("md5")
    (gallery / f"{name}.ipynb").write_text("{}")
    (gallery / "images" / f"sphx_glr_{name}_001.png").write_bytes(b"png1")
    (gallery / "images" / "thumb" / f"sphx_glr_{name}_thumb.png").write_bytes(b"thumb")


def _one_built_example(tmp_path: Path) -> tuple[Path, Path]:
    """An examples folder with ``plot_a.py`` and its built page: ``(examples, gallery)``."""
    ex = tmp_path / "examples"
    ex.mkdir()
    (ex / "plot_a.py").write_text("print(1)\n")
    gal = tmp_path / "auto_examples"
    _build(gal, "plot_a", "page a")
    return ex, gal


def test_a_fresh_clone_restores_pages_of_the_same_code_and_reruns_changed_ones(cache, tmp_path):
    ex = tmp_path / "examples" / "tutorials"
    ex.mkdir(parents=True)
    (ex / "plot_a.py").write_text("print(1)\n")
    (ex / "plot_b.py").write_text("print(2)\n")
    gal = tmp_path / "auto_examples"
    _build(gal / "tutorials", "plot_a", "page a")
    _build(gal / "tutorials", "plot_b", "page b")
    assert cache.store(tmp_path / "examples", gal) == 2
    assert len([p for p in (tmp_path / "store").iterdir() if not p.name.startswith(".")]) == 2

    fresh = tmp_path / "clone" / "auto_examples"  # a new clone: nothing built yet
    (ex / "plot_b.py").write_text("print(3)\n")  # b edited since
    counts = cache.restore(tmp_path / "examples", fresh)
    assert counts == {"restored": 1, "current": 0, "stale": 0}
    t = fresh / "tutorials"
    assert (t / "plot_a.rst").read_text() == "page a"
    assert (t / "plot_a.py.md5").is_file()  # sphinx-gallery will not execute it
    assert (t / "images" / "sphx_glr_plot_a_001.png").read_bytes() == b"png1"
    assert (t / "images" / "thumb" / "sphx_glr_plot_a_thumb.png").read_bytes() == b"thumb"
    assert not (t / "plot_b.rst").exists()  # executed by the build
    assert not (t / "COMPLETE").exists()

    # the old build's folder: a is current, b's page was made by another source: re-run
    counts = cache.restore(tmp_path / "examples", gal)
    assert counts == {"restored": 0, "current": 1, "stale": 1}
    assert not (gal / "tutorials" / "plot_b.py.md5").exists()


def test_a_changed_library_reruns_every_page(cache, tmp_path, monkeypatch):
    ex, gal = _one_built_example(tmp_path)
    cache.store(ex, gal)
    assert cache.restore(ex, gal) == {"restored": 0, "current": 1, "stale": 0}
    real = cache._code_digest
    monkeypatch.setattr(cache, "_code_digest", lambda examples: real(examples) + "edit")
    assert cache.restore(ex, gal) == {"restored": 0, "current": 0, "stale": 1}
    assert not (gal / "plot_a.py.md5").exists()


def test_an_entry_without_its_completion_mark_is_never_read(cache, tmp_path):
    ex, gal = _one_built_example(tmp_path)
    cache.store(ex, gal)
    (entry,) = [p for p in (tmp_path / "store").iterdir()]
    (entry / "COMPLETE").unlink()  # as if the store had been killed mid-copy
    assert cache.restore(ex, tmp_path / "fresh")["restored"] == 0


def test_off_disables_the_store(cache, tmp_path, monkeypatch):
    monkeypatch.setenv("GMPC_DOCS_GALLERY", "off")
    ex, gal = _one_built_example(tmp_path)
    assert cache.cache_root() is None and cache.store(ex, gal) == 0
