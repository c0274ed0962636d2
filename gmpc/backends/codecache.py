"""The compiled-code cache: a private folder of libraries, each verified before it is loaded.

Loading a shared library runs its code (``dlopen`` calls the library's constructors before
any function is looked up), so a library is only ever loaded after these checks:

* **The folder is private.** The cache root (``$GMPC_CACHE``, default ``~/.cache/gmpc``)
  and its ``codegen/`` folder are created ``0700`` whatever the umask (and any missing
  parent too). An existing ``codegen/`` folder must be owned by the user and not writable
  by group or others; the root may also be a sticky shared folder owned by the user or by
  root (as ``/tmp``, where nobody else can rename ``codegen/`` away). Anything else (a
  folder made by another user, mode ``1777``, a root that is a file, read-only, under
  ``/proc``) raises :class:`CacheUnusable`: the caller warns once and keeps the
  interpreted functions.
* **Every file is private.** Libraries and records are written ``0600`` into a
  temporary file in the same folder and renamed over their name (``os.replace``), so
  a process that has the old library mapped keeps its pages (an in-place rewrite would
  kill it with ``SIGBUS``) and no reader sees half a file. A library or record not owned
  by the user, writable by group or others, or not a regular file (a symlink) raises
  :class:`CacheUnusable`.
* **Every library matches its record.** Beside ``STEM.so`` the record ``STEM.json``
  holds the key the library was built for (SHA-256 of the generated source, compiler
  command, CasADi version and CPU), the library's size in bytes and the SHA-256 of its
  content, written when it was built. Before loading, the record's key must equal the
  key asked for (a record copied from another problem is refused), and the library's
  size and hash must equal the record's (a library swapped for another problem's, a
  truncated or corrupt one, one planted without a record). A failed check raises
  :class:`CacheMismatch` and the caller rebuilds the entry.

The checks close the door to other users (they cannot write into the folder); the user's
own processes are trusted (they could edit the record too).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import stat
import tempfile
from pathlib import Path

__all__ = ["FORMAT", "CacheUnusable", "CacheMismatch", "private_folder", "verified",
           "publish", "instance_copy", "sha256"]

#: Version of the record's layout (``format`` in ``STEM.json``).
FORMAT = 1
#: Largest record read (bytes); a real one is about 300.
_MAX_RECORD_BYTES = 64 * 1024
#: Opening a cache file: no symlink followed, no wait on a FIFO planted at its name.
_OPEN_FLAGS = (os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
               | getattr(os, "O_NONBLOCK", 0))


class CacheUnusable(Exception):  # noqa: N818 - a condition, not a user error
    """The cache location or one of its files may not be used (the message says why)."""


class CacheMismatch(Exception):  # noqa: N818
    """A cache entry failed its check (wrong key, size or hash): it is to be rebuilt."""


def _uid() -> int:
    """The user the cache belongs to (the effective user id)."""
    return os.geteuid()


def sha256(data: bytes) -> str:
    """Hex SHA-256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def _mode(st: os.stat_result) -> str:
    return f"{stat.S_IMODE(st.st_mode):04o}"


def _check_private(path: Path, st: os.stat_result, what: str, *, shared_ok: bool = False
                   ) -> None:
    """Refuse ``path`` unless it is the user's and nobody else may write to it."""
    uid = _uid()
    owners = (uid, 0) if shared_ok else (uid,)
    if st.st_uid not in owners:
        raise CacheUnusable(f"{what} {str(path)!r} is owned by uid {st.st_uid}, not by you "
                            f"(uid {uid})")
    writable = st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)
    if writable and not (shared_ok and st.st_mode & stat.S_ISVTX):
        raise CacheUnusable(f"{what} {str(path)!r} is writable by group or others (mode "
                            f"{_mode(st)}; allowed: not writable by them, e.g. chmod 700)")


def _make_dirs(path: Path) -> None:
    """Create ``path`` and its missing parents, each ``0700`` whatever the umask."""
    missing = []
    p = path
    while not os.path.lexists(p):
        missing.append(p)
        if p.parent == p:
            break
        p = p.parent
    for d in reversed(missing):
        with contextlib.suppress(FileExistsError):  # a concurrent process made it
            os.mkdir(d, 0o700)
            os.chmod(d, 0o700)


def _folder_stat(path: Path, what: str) -> os.stat_result:
    st = os.stat(path)
    if not stat.S_ISDIR(st.st_mode):
        raise CacheUnusable(f"{what} {str(path)!r} is not a folder")
    return st


def private_folder(root: Path) -> Path:
    """The checked ``root/codegen`` folder, created ``0700`` (with ``root``) when missing.

    Args:
        root: The cache root (``$GMPC_CACHE`` or ``~/.cache/gmpc``).

    Returns:
        ``root / "codegen"``.

    Raises:
        CacheUnusable: The root or the folder cannot be created, is not a folder, or is
            not private (module docstring).

    """
    folder = root / "codegen"
    try:
        _make_dirs(folder)
        _check_private(root, _folder_stat(root, "cache root"), "cache root", shared_ok=True)
        st = _folder_stat(folder, "cache folder")
        _check_private(folder, st, "cache folder")
        if not os.access(folder, os.W_OK | os.X_OK):
            raise CacheUnusable(f"cache folder {str(folder)!r} is not writable")
    except OSError as exc:
        raise CacheUnusable(f"cache location {str(root)!r} is unusable "
                            f"({exc.strerror or exc})") from exc
    return folder


def _read_private(path: Path, what: str, limit: int | None = None) -> bytes | None:
    """The bytes of one of the cache's files after the ownership checks; ``None`` if missing.

    The checks are made on the open file (``fstat``), so they are about the bytes read.
    """
    try:
        fd = os.open(path, _OPEN_FLAGS)
    except FileNotFoundError:
        return None
    except OSError as exc:
        if os.path.islink(path):
            raise CacheUnusable(f"{what} {str(path)!r} is a symbolic link") from exc
        raise
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise CacheUnusable(f"{what} {str(path)!r} is not a regular file")
        _check_private(path, st, what)
        if limit is not None and st.st_size > limit:
            raise CacheMismatch(f"record {path.name} is {st.st_size} bytes, more than a "
                                f"record holds ({limit})")
    except BaseException:
        os.close(fd)
        raise
    with os.fdopen(fd, "rb") as fh:
        return fh.read()


def _write_private(path: Path, data: bytes) -> None:
    """Write ``path`` as ``0600``: a temporary file in its folder, renamed over it."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), 0o600)
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _record(folder: Path, stem: str, key: str) -> dict[str, object] | None:
    """The checked record of entry ``stem`` (``None``: no record, nothing built yet)."""
    path = folder / f"{stem}.json"
    raw = _read_private(path, "cache record", _MAX_RECORD_BYTES)
    if raw is None:
        return None
    try:
        rec = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CacheMismatch(f"record {path.name} is not valid JSON ({exc})") from exc
    if not isinstance(rec, dict) or rec.get("format") != FORMAT:
        raise CacheMismatch(f"record {path.name} is not a format-{FORMAT} record")
    if rec.get("key") != key:
        raise CacheMismatch(f"record {path.name} was written for another problem "
                            f"(key {str(rec.get('key'))[:12]}..., asked {key[:12]}...)")
    if not isinstance(rec.get("size"), int) or not isinstance(rec.get("sha256"), str):
        raise CacheMismatch(f"record {path.name} has no size or sha256")
    return rec


def _check_bytes(path: Path, data: bytes | None, rec: dict[str, object]) -> bytes:
    if data is None:
        raise CacheMismatch(f"{path.name} is missing (its record is there)")
    if len(data) != rec["size"]:
        raise CacheMismatch(f"{path.name} is {len(data)} bytes, the record says "
                            f"{rec['size']} (truncated or replaced)")
    if sha256(data) != rec["sha256"]:
        raise CacheMismatch(f"{path.name}'s SHA-256 differs from the one recorded when it "
                            "was built (replaced or corrupt)")
    return data


def verified(folder: Path, stem: str, key: str) -> bytes | None:
    """The bytes of library ``STEM.so`` once it has passed every check, else an exception.

    Args:
        folder: A folder from :func:`private_folder`.
        stem: The entry's file name without suffix.
        key: The hex key the entry must have been built for.

    Returns:
        The library's content, or ``None`` when the entry has no record (not built yet,
        or built by a version without records): it is to be built.

    Raises:
        CacheUnusable: The record or library is not the user's or is writable by others.
        CacheMismatch: The record is for another key or unreadable, or the library's
            size or SHA-256 differs from the record's.
        OSError: The files cannot be read.

    """
    rec = _record(folder, stem, key)
    if rec is None:
        return None
    lib = folder / f"{stem}.so"
    return _check_bytes(lib, _read_private(lib, "cached library"), rec)


def publish(folder: Path, stem: str, key: str, data: bytes) -> Path:
    """Store a library built for ``key`` and its record; returns the library's path.

    The library is renamed into place before its record, so a record never names bytes
    that are not there yet (a reader between the two sees the old record and the new
    library: a mismatch, so it rebuilds too).
    """
    lib = folder / f"{stem}.so"
    _write_private(lib, data)
    rec = {"format": FORMAT, "key": key, "size": len(data), "sha256": sha256(data)}
    _write_private(folder / f"{stem}.json", (json.dumps(rec, indent=1) + "\n").encode())
    return lib


def instance_copy(folder: Path, stem: str, data: bytes, instance: int) -> Path:
    """Path of copy ``instance`` of a verified library, (re)written unless it equals ``data``.

    Args:
        folder: A folder from :func:`private_folder`.
        stem: The entry's file name without suffix.
        data: The library's verified content (from :func:`verified`).
        instance: Copy number (>= 1).

    """
    path = folder / f"{stem}.{instance}.so"
    rec = {"size": len(data), "sha256": sha256(data)}
    try:
        _check_bytes(path, _read_private(path, "cached library"), rec)
    except CacheMismatch:
        _write_private(path, data)
        _check_bytes(path, _read_private(path, "cached library"), rec)
    return path
