"""The gallery's executed pages, kept outside the clone and keyed by the code they ran.

sphinx-gallery executes an example unless ``auto_examples/.../NAME.py.md5`` matches the
example's source; it does not look at the library the example imports, so an incremental
build shows pages made by older code, and a fresh clone executes every example (minutes).
This module closes both gaps:

* :func:`restore` (before sphinx-gallery runs): for each example, the key is the SHA-256 of
  its source, of every source file of the project's packages and of the gallery helpers,
  of the pinned lock file and of the interpreter version. An entry stored under that key
  is copied into ``auto_examples`` (the page, its figures, thumbnail, notebook and
  ``.md5``), so sphinx-gallery finds it current and does not execute it. An output in
  ``auto_examples`` whose key is not the current one loses its ``.md5``: it is executed
  again, never shown stale.
* :func:`store` (after a build without errors): the outputs of every example executed are
  copied into a staging folder and renamed into place (a half-written entry is never read).

The store is ``$GMPC_DOCS_GALLERY``, else ``docs-gallery`` in the project's cache folder
(``$GMPC_CACHE``, default ``~/.cache/gmpc``). ``GMPC_DOCS_GALLERY=off`` disables it.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import tempfile
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
#: The packages whose source decides what an example prints and draws.
PACKAGES = ("gmpc", "problems", "dm_tasks", "analysis")
#: Files of one example's output beside its page (``NAME`` + suffix).
SUFFIXES = (".rst", ".py", ".py.md5", ".codeobj.json", ".cost.json", ".ipynb", ".zip")


def cache_root() -> Path | None:
    """Where entries are kept; ``None`` when disabled (``GMPC_DOCS_GALLERY=off``)."""
    env = os.environ.get("GMPC_DOCS_GALLERY")
    if env == "off":
        return None
    if env:
        return Path(env)
    return Path(os.environ.get("GMPC_CACHE") or Path.home() / ".cache" / "gmpc") / "docs-gallery"


def _code_digest(examples: Path) -> str:
    h = hashlib.sha256()
    files = sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))
    files += sorted(examples.rglob("_*.py"))  # the gallery's helpers (results store)
    files += [ROOT / "constraints" / "lock.txt", ROOT / "pyproject.toml"]
    for p in files:
        if p.is_file():
            h.update(str(p.relative_to(ROOT)).encode() + b"\0" + p.read_bytes() + b"\0")
    h.update(sys.version.encode())
    return h.hexdigest()


def _examples(examples: Path) -> list[Path]:
    return sorted(p for p in examples.rglob("plot_*.py"))


def _outputs(gallery: Path, name: str) -> list[Path]:
    """The files one example's build wrote into ``gallery`` (its sub-folder)."""
    out = [gallery / f"{name}{s}" for s in SUFFIXES]
    out += sorted((gallery / "images").glob(f"sphx_glr_{name}_[0-9]*"))
    out += [gallery / "images" / "thumb" / f"sphx_glr_{name}_thumb.png"]
    return [p for p in out if p.is_file()]


def _keys(examples: Path) -> dict[Path, str]:
    code = _code_digest(examples)
    return {src: hashlib.sha256(code.encode() + src.read_bytes()).hexdigest()[:32]
            for src in _examples(examples)}


def _gallery_of(src: Path, examples: Path, gallery_dir: Path) -> Path:
    return gallery_dir / src.parent.relative_to(examples)


def restore(examples: Path, gallery_dir: Path) -> dict[str, int]:
    """Copy the stored pages of unchanged examples into ``gallery_dir``; mark stale ones.

    Args:
        examples: The examples' source folder (``docs/examples``).
        gallery_dir: sphinx-gallery's output folder (``docs/auto_examples``).

    Returns:
        Counts ``{"restored", "current", "stale"}``.

    """
    counts = {"restored": 0, "current": 0, "stale": 0}
    root = cache_root()
    keys = _keys(examples)
    for src, key in keys.items():
        gallery = _gallery_of(src, examples, gallery_dir)
        stamp = gallery / f"{src.stem}.key"
        if stamp.is_file() and stamp.read_text() == key and (gallery / f"{src.stem}.rst").is_file():
            counts["current"] += 1
            continue
        md5 = gallery / f"{src.stem}.py.md5"
        if md5.exists():  # made by other code (or of unknown code): executed again
            md5.unlink()
            counts["stale"] += 1
        entry = root / key if root is not None else None
        if entry is None or not (entry / "COMPLETE").is_file():
            continue
        for f in entry.rglob("*"):
            if f.is_file() and f.name != "COMPLETE":
                dest = gallery / f.relative_to(entry)
                dest.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(f, dest)
        stamp.write_text(key)
        counts["restored"] += 1
    return counts


def store(examples: Path, gallery_dir: Path) -> int:
    """Keep the outputs of every example built now; returns how many entries were added."""
    root = cache_root()
    if root is None:
        return 0
    added = 0
    for src, key in _keys(examples).items():
        gallery = _gallery_of(src, examples, gallery_dir)
        md5 = gallery / f"{src.stem}.py.md5"
        if not md5.is_file():
            continue
        (gallery / f"{src.stem}.key").write_text(key)
        entry = root / key
        if (entry / "COMPLETE").is_file():
            continue
        root.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=f".{key}.", dir=root))
        try:
            for f in _outputs(gallery, src.stem):
                dest = stage / f.relative_to(gallery)
                dest.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(f, dest)
            (stage / "COMPLETE").write_text(src.name)
            try:
                stage.rename(entry)
                added += 1
            except OSError:  # another build stored it first
                pass
        finally:
            shutil.rmtree(stage, ignore_errors=True)
    return added
