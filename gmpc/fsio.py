"""Whole-or-nothing files on disk: strict JSON, staged folders with a manifest, a lock.

Everything gmpc writes goes through here:

* :func:`dumps` — strict JSON (RFC 8259: no ``NaN``/``Infinity``; a non-finite float is
  written as ``null``; numpy scalars and arrays as numbers and lists).
* :func:`write_folder` — a folder written as a whole: its files are written into a hidden
  temporary sibling (``.<name>.tmp-<id>``), a ``manifest.json`` (every file's size and
  SHA-256) is added last, and the sibling replaces the target in one rename (an atomic
  exchange on Linux; elsewhere the old folder is first moved aside). On any failure — an
  exception, a full disk (``ENOSPC``) — the temporary sibling is removed and the previous
  folder is left as it was; temporaries a killed writer could not remove are swept by the
  next write of the same folder. (Whole-or-nothing against a killed process or a full disk;
  files are not fsync'ed, so a power cut may still lose the latest write.)
* :func:`publish_files` — files published into an existing folder that holds other
  things (an experiment's tables beside its ``runs/``): staged in a hidden subfolder,
  then the folder's manifest is removed, the files are moved in, and the new manifest is
  written last, so an interrupted publish leaves no manifest rather than a mix.
* :func:`verify_manifest` — the check a resume runs: a missing manifest, a missing file or
  a file whose size or hash differs raises one :class:`TornFolderError`.
* :func:`read_verified` — the read a reload runs: the manifest and the files are read,
  and the bytes returned are the bytes whose SHA-256 was checked against that manifest,
  so a reader racing a writer never gets the files of two writes. When the check fails
  and the manifest changed meanwhile (a writer is at work) the read is retried a bounded
  number of times, then one :class:`TornFolderError` says the folder kept changing.
* :func:`foreign_entries` — what a folder holds that its manifest does not list (the
  files a replacement by :func:`write_folder` would delete although gmpc did not write
  them).
* :func:`staged` — a file written by another library (an animation) under a temporary
  name and renamed over the target only when complete.
* :class:`OutputLock` — an advisory lock (``fcntl.flock``) on an output folder; a second
  process on the same folder stops with one line naming the holder's pid and command.
  Every writer (``gmpc run``, ``gmpc experiment``, ``gmpc sweep``) locks a folder through
  the same file, :func:`lock_path` (a hidden sibling ``.<name>.gmpc.lock``: it survives
  the folder being replaced whole). The kernel drops the lock when its process dies, so a
  killed run leaves no stale lock.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import errno
import hashlib
import json
import math
import os
import shutil
import sys
import time
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gmpc.errors import GMPCError, ValidationError

__all__ = [
    "MANIFEST",
    "TornFolderError",
    "LockedError",
    "strict",
    "dumps",
    "write_file",
    "write_folder",
    "publish_files",
    "verify_manifest",
    "read_verified",
    "foreign_entries",
    "check_replaceable",
    "staged",
    "LOCK_SUFFIX",
    "lock_path",
    "OutputLock",
    "fault_hook",
]

#: Name of the manifest file in a folder written by :func:`write_folder`.
MANIFEST = "manifest.json"

#: Test hook: called with a step name before every write and rename of this module, so a
#: test can inject a kill or a full disk at each step. ``None`` in normal use.
fault_hook: Callable[[str], None] | None = None


def _step(name: str) -> None:
    if fault_hook is not None:
        fault_hook(name)


class TornFolderError(GMPCError):
    """A folder on disk is incomplete or mixes two writes (its manifest does not match)."""


class LockedError(ValidationError):
    """Another process holds the lock of an output folder."""


# ------------------------------------------------------------------------------- JSON
def strict(value: Any) -> Any:
    """``value`` as plain JSON data: non-finite floats -> ``None``; numpy -> Python.

    Tuples become lists, paths and other objects their ``str``.
    """
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, str) or value is None:
        return value
    if isinstance(value, Mapping):
        return {str(k): strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict(v) for v in value]
    if isinstance(value, np.ndarray):
        return strict(value.tolist())
    return str(value)


def dumps(value: Any, *, indent: int | None = 2, sort_keys: bool = False) -> str:
    """Strict JSON text of ``value`` (see :func:`strict`), with a final newline if indented."""
    text = json.dumps(strict(value), indent=indent, sort_keys=sort_keys, allow_nan=False,
                      ensure_ascii=False)
    return text + "\n" if indent is not None else text


# ------------------------------------------------------------------------------- files
def _hash(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _write(path: Path, data: str | bytes) -> None:
    _step(f"write {path.name}")
    if isinstance(data, bytes):
        path.write_bytes(data)
    else:
        path.write_text(data, encoding="utf-8")


def _manifest(folder: Path, token: str) -> dict[str, Any]:
    files = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p.name != MANIFEST:
            rel = p.relative_to(folder).as_posix()
            files[rel] = {"bytes": p.stat().st_size, "sha256": _hash(p)}
    return {"token": token, "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "files": files}


_libc: Any = None


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two paths (Linux ``renameat2(RENAME_EXCHANGE)``); False if unsupported."""
    global _libc
    if not sys.platform.startswith("linux"):
        return False
    if _libc is None:
        try:
            _libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            _libc.renameat2  # noqa: B018 - probe: glibc >= 2.28
        except (OSError, AttributeError):
            _libc = False
    if _libc is False:
        return False
    AT_FDCWD, RENAME_EXCHANGE = -100, 2
    rc = _libc.renameat2(AT_FDCWD, os.fsencode(a), AT_FDCWD, os.fsencode(b), RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def write_file(path: str | Path, data: str | bytes) -> Path:
    """Write one file atomically: a hidden temporary sibling renamed over ``path``.

    On any failure (a full disk included) the temporary file is removed and a previous
    ``path`` is intact.
    """
    path = Path(path)
    for stale in path.parent.glob(f".{path.name}.tmp-*"):
        _remove(stale)  # left by a killed writer
    tmp = path.parent / f".{path.name}.tmp-{uuid.uuid4().hex[:12]}"
    try:
        _write(tmp, data)
        _step(f"rename {path.name}")
        os.replace(tmp, path)
    finally:
        _remove(tmp)
    return path


@contextlib.contextmanager
def staged(path: str | Path) -> Iterator[Path]:
    """A temporary sibling of ``path`` to write; renamed over ``path`` when the block ends.

    The temporary name keeps the suffix (``.<name>.tmp-<id><suffix>``), so a writer that
    picks its format from the suffix (matplotlib's movie writers) still sees it. If the
    block raises, or the process is killed, ``path`` is left as it was; the temporary file
    is removed (a killed writer's is swept by the next write of ``path``).

    Example:
        >>> with staged(tmp / "run.mp4") as part:           # doctest: +SKIP
        ...     anim.save(part)

    """
    path = Path(path)
    for stale in path.parent.glob(f".{path.name}.tmp-*"):
        _remove(stale)  # left by a killed writer
    tmp = path.parent / f".{path.name}.tmp-{uuid.uuid4().hex[:12]}{path.suffix}"
    try:
        yield tmp
        if not tmp.is_file():
            raise FileNotFoundError(errno.ENOENT, "the writer wrote nothing", str(tmp))
        _step(f"rename {path.name}")
        os.replace(tmp, path)
    finally:
        _remove(tmp)


def _write_files(target: Path, files: Mapping[str, Any]) -> None:
    """Write ``files`` (name -> text, bytes or ``writer(path)``) into the directory ``target``."""
    for name, data in files.items():
        path = target / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if callable(data):
            _step(f"write {name}")
            data(path)
        else:
            _write(path, data)


def write_folder(folder: str | Path, files: Mapping[str, str | bytes | Callable[[Path], Any]]
                 ) -> Path:
    """Write ``folder`` as a whole (see the module docstring); returns its path.

    Args:
        folder: Target folder; an existing one is replaced only once the new one is
            complete.
        files: Relative name -> text, bytes, or a callable that writes the file at the
            path it is given (for writers such as ``DataFrame.to_parquet``).

    Raises:
        OSError: The write failed (the disk is full, ...); nothing was left behind and
            the previous folder is intact.

    """
    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    for stale in (*folder.parent.glob(f".{folder.name}.tmp-*"),
                  *folder.parent.glob(f".{folder.name}.old-*")):
        _remove(stale)  # left by a killed writer (the caller holds the folder's lock)
    token = uuid.uuid4().hex
    tmp = folder.parent / f".{folder.name}.tmp-{token[:12]}"
    try:
        tmp.mkdir()
        _write_files(tmp, files)
        _write(tmp / MANIFEST, dumps(_manifest(tmp, token)))
        _step("rename")
        if folder.exists() or folder.is_symlink():
            if not folder.is_dir():
                raise ValidationError("out", f"{str(folder)!r} exists and is not a folder")
            if not _exchange(tmp, folder):  # fallback: move the old folder aside first
                old = folder.parent / f".{folder.name}.old-{token[:12]}"
                os.replace(folder, old)
                _step("rename new")
                os.replace(tmp, folder)
                tmp = old
        else:
            os.replace(tmp, folder)
    finally:
        _remove(tmp)  # the old folder after an exchange, or the unfinished new one
    return folder


def publish_files(folder: str | Path, files: Mapping[str, str | bytes | Callable[[Path], Any]],
                  *, manifest: str = MANIFEST) -> Path:
    """Publish ``files`` into the existing ``folder`` under a manifest (module docstring).

    Args:
        folder: The folder (created if missing). Other content is left alone.
        files: Relative name -> text, bytes or a writer callable; a name with a ``/``
            publishes a whole subfolder (its first component is replaced as a whole).
        manifest: Manifest file name (one per set of files a reload checks together).

    Raises:
        OSError: The write failed; the staging folder is removed and the previous files
            and manifest are untouched.

    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for stale in folder.glob(".stage-*"):
        _remove(stale)  # left by a killed writer (the caller holds the folder's lock)
    token = uuid.uuid4().hex
    stage = folder / f".stage-{token[:12]}"
    try:
        stage.mkdir()
        _write_files(stage, files)
        man = _manifest(stage, token)
        _write(stage / f".{manifest}", dumps(man))
        _step("unpublish")
        with contextlib.suppress(FileNotFoundError):
            (folder / manifest).unlink()
        for top in sorted({Path(n).parts[0] for n in files}):
            _step(f"rename {top}")
            src, dst = stage / top, folder / top
            if dst.is_dir() and not dst.is_symlink():
                os.replace(dst, stage / f".old-{top}")
            os.replace(src, dst)
        _step("rename manifest")
        os.replace(stage / f".{manifest}", folder / manifest)
    finally:
        _remove(stage)
    return folder


def verify_manifest(folder: str | Path, *, manifest: str = MANIFEST,
                    what: str = "folder") -> dict[str, Any]:
    """Check ``folder`` against its manifest; return the manifest.

    Raises:
        TornFolderError: No manifest, or a listed file is missing or differs (size or
            SHA-256): the folder is torn or mixes two writes. The message names the
            first mismatch.

    """
    folder = Path(folder)
    try:
        man = json.loads((folder / manifest).read_text(encoding="utf-8"))
        listed = man["files"]
    except FileNotFoundError as exc:
        raise TornFolderError(f"{what} {str(folder)!r} has no {manifest}: it is incomplete "
                              "(interrupted write) or not written by this version; "
                              "write it again") from exc
    except (ValueError, KeyError, TypeError) as exc:
        raise TornFolderError(f"{what} {str(folder)!r}: unreadable {manifest}") from exc
    for rel, info in listed.items():
        p = folder / rel
        if not p.is_file():
            raise TornFolderError(f"{what} {str(folder)!r} is torn: {rel} is missing")
        if p.stat().st_size != info.get("bytes") or _hash(p) != info.get("sha256"):
            raise TornFolderError(f"{what} {str(folder)!r} is torn or mixed: {rel} differs "
                                  "from its manifest (another write replaced it)")
    return dict(man)


#: Reads of :func:`read_verified` before it gives up on a folder that keeps changing.
READ_ATTEMPTS = 100


def _read_bytes(path: Path) -> bytes | None:
    try:
        return path.read_bytes()
    except (FileNotFoundError, NotADirectoryError, IsADirectoryError):
        return None


#: Looks, a few milliseconds apart, that must all find no manifest and no writer at work
#: before :func:`read_verified` calls a folder torn.
ABSENT_LOOKS = 3


def _writer_at_work(folder: Path) -> bool:
    """Whether a write of ``folder`` is under way (or was killed).

    Signs: a publish's stage, or the old folder moved aside by :func:`write_folder` where
    there is no atomic exchange.
    """
    return any(folder.glob(".stage-*")) or any(folder.parent.glob(f".{folder.name}.old-*"))


def read_verified(folder: str | Path, names: Sequence[str] | None = None, *,
                  manifest: str = MANIFEST, what: str = "folder",
                  attempts: int = READ_ATTEMPTS) -> tuple[dict[str, Any], dict[str, bytes]]:
    """Read files of ``folder`` that all belong to one write; return them with the manifest.

    The manifest is read, then each file; a file's bytes are returned only when their size
    and SHA-256 are the ones that manifest lists, so the files returned always come from
    one write even while another process replaces the folder (:func:`write_folder`) or
    republishes into it (:func:`publish_files`). A failed check is a writer at work when
    the manifest changed meanwhile (or a publish is under way): the read starts again,
    at most ``attempts`` times, a few milliseconds apart. A check that fails against an
    unchanged manifest is a torn folder.

    Args:
        folder: The folder.
        names: Files to read (relative names); default: every file of the manifest. A
            name the manifest does not list is left out of the result.
        manifest: Manifest file name.
        what: What the folder is, for the messages (``run folder``).
        attempts: Reads before giving up on a folder that keeps changing.

    Returns:
        ``(manifest, {name: bytes})``.

    Raises:
        TornFolderError: No manifest, an unreadable one, a file missing or differing from
            an unchanged manifest, or a folder still changing after ``attempts`` reads.

    """
    folder = Path(folder)
    last: bytes | None = None
    absent = 0  # consecutive looks that found neither a manifest nor a writer at work
    for attempt in range(max(1, attempts)):
        if attempt:
            time.sleep(min(0.02, 0.001 * attempt))
        raw = _read_bytes(folder / manifest)
        if raw is None:
            if _writer_at_work(folder) or _read_bytes(folder / manifest) is not None:
                absent = 0
                continue  # a publish removed the manifest and is moving files in
            # one look can fall between two publishes (the first's stage gone, the next's
            # manifest already removed): torn only when it stays so
            absent += 1
            if absent < ABSENT_LOOKS and attempt + 1 < max(1, attempts):
                continue
            raise TornFolderError(f"{what} {str(folder)!r} has no {manifest}: it is "
                                  "incomplete (interrupted write) or not written by gmpc; "
                                  "write it again")
        try:
            man = json.loads(raw.decode("utf-8"))
            listed = man["files"]
            if not isinstance(listed, dict):
                raise TypeError("files")
        except (ValueError, KeyError, TypeError) as exc:
            if raw != last:
                last = raw
                continue  # read while it was being written? read it once more
            raise TornFolderError(f"{what} {str(folder)!r}: unreadable {manifest}") from exc
        wanted = list(listed) if names is None else [n for n in names if n in listed]
        data: dict[str, bytes] = {}
        problem = ""
        for rel in wanted:
            info = listed[rel]
            body = _read_bytes(folder / rel)
            if body is None:
                problem = f"is torn: {rel} is missing"
                break
            if not isinstance(info, dict) or len(body) != info.get("bytes") or \
                    hashlib.sha256(body).hexdigest() != info.get("sha256"):
                problem = (f"is torn or mixed: {rel} differs from its manifest (another "
                           "write replaced it)")
                break
            data[rel] = body
        if not problem:
            return dict(man), data
        if _read_bytes(folder / manifest) == raw and not _writer_at_work(folder):
            raise TornFolderError(f"{what} {str(folder)!r} {problem}")
        last = raw  # a writer replaced the folder while it was read: read it again
    raise TornFolderError(f"{what} {str(folder)!r} kept changing while it was read "
                          f"({attempts} reads): another process is writing it; read it "
                          "again once that process has finished")


def foreign_entries(folder: str | Path, *, manifest: str = MANIFEST) -> list[str]:
    """Entries of ``folder`` that its manifest does not list (relative names, sorted).

    These are what replacing the folder with :func:`write_folder` would delete although
    no gmpc write made them: a user's own files, an experiment's ``runs/``, or everything
    when the folder has no readable manifest. Empty for a missing or empty folder and
    for a folder written whole by :func:`write_folder`.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return []
    try:
        listed = json.loads((folder / manifest).read_text(encoding="utf-8"))["files"]
        listed = set(listed) if isinstance(listed, dict) else set()
    except (OSError, ValueError, KeyError, TypeError):
        listed = set()
    out = []
    for p in sorted(folder.rglob("*")):
        rel = p.relative_to(folder).as_posix()
        if rel == manifest:
            continue
        if p.is_dir() and not p.is_symlink():
            if not any(p.iterdir()):
                out.append(rel + "/")  # an empty folder is nobody's file, but it would go
            continue
        if rel not in listed:
            out.append(rel)
    return out


# ------------------------------------------------------------------------------- lock
def check_replaceable(folder: str | Path, field: str = "out", *, force: bool = False) -> None:
    """Refuse to replace ``folder`` whole when that would delete what gmpc did not write.

    Passes for a missing or empty folder and for one written whole by :func:`write_folder`
    (every entry in its manifest), or always with ``force``.

    Raises:
        ValidationError: Naming ``field``, the folder, the first entries it would delete
            (:func:`foreign_entries`) and the way out (another folder, or ``--force``).

    """
    if force:
        return
    foreign = foreign_entries(folder)
    if not foreign:
        return
    shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3
                                      else "")
    raise ValidationError(field, f"{str(folder)!r} is not a folder gmpc wrote whole (it holds "
                                 f"{shown}, which no gmpc write listed) and would be replaced "
                                 "whole, deleting them; choose another folder, or pass "
                                 "--force (force=True) to replace it")


#: Suffix of the lock file of an output folder (:func:`lock_path`).
LOCK_SUFFIX = ".gmpc.lock"


def lock_path(folder: str | Path) -> Path:
    """The lock file of the output folder ``folder``: the hidden sibling ``.<name>.gmpc.lock``.

    One file for every writer of the folder (a run replaces its folder whole, so the lock
    cannot live inside it); the path is resolved, so two spellings of one folder share it.
    """
    folder = Path(folder).expanduser().resolve()
    return folder.parent / f".{folder.name}{LOCK_SUFFIX}"


class OutputLock:
    """Advisory lock on an output folder for one process (a context manager).

    The lock file (``lock_path``) holds the holder's pid, host and command line. A second
    process raises :class:`LockedError` (a :class:`~gmpc.errors.ValidationError`, so the
    CLI prints one line and exits 2) naming them. Writers take it with
    :meth:`OutputLock.of`, so every writer of a folder uses the same file.
    ``fcntl.flock`` is released by the kernel when the holder exits or is killed, so there
    are no stale locks; the small hidden lock file stays.

    Args:
        lock_path: The lock file (created).
        field: Field named in the error (``--out``).

    """

    def __init__(self, lock_path: str | Path, field: str = "--out") -> None:
        self.path = Path(lock_path)
        self.field = field
        self._fd: int | None = None

    @classmethod
    def of(cls, folder: str | Path, field: str = "--out") -> OutputLock:
        """The lock of the output folder ``folder`` (its :func:`lock_path`)."""
        return cls(lock_path(folder), field)

    def acquire(self) -> OutputLock:
        """Take the lock or raise :class:`LockedError`."""
        import fcntl

        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            try:
                holder = os.read(fd, 4096).decode("utf-8", "replace").strip() or "unknown"
            finally:
                os.close(fd)
            target = self.path.parent / self.path.name.removeprefix(".").removesuffix(
                LOCK_SUFFIX) if self.path.name.endswith(LOCK_SUFFIX) else self.path.parent
            raise LockedError(self.field, f"{str(target)!r} is in use by another "
                                          f"gmpc process ({holder}); wait for it to finish "
                                          "or choose another folder") from None
        os.ftruncate(fd, 0)
        cmd = " ".join(sys.argv)[:200]
        os.write(fd, f"pid {os.getpid()} on {os.uname().nodename}: {cmd}".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        """Release the lock (idempotent)."""
        if self._fd is not None:
            import fcntl

            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> OutputLock:
        return self.acquire()

    def __exit__(self, *exc: Any) -> None:
        self.release()
