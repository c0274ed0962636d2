"""The compiled-code cache cannot be poisoned (gmpc.backends.codecache, gmpc.backends.codegen).

Private folders and files whatever the umask; folders and files of other users or writable
by others refused with one line and the interpreted function; every library checked
against its recorded SHA-256 before it is loaded (tampered entries are rebuilt, checked in
a fresh process so that nothing already loaded hides a wrong load); an unusable cache
location falls back with one line instead of raising.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from gmpc import MPC, Spec
from gmpc.backends import codecache, codegen
from gmpc.lie import se2
from gmpc.references import circle

#: Two functions with the same name and different bodies: their libraries share a name
#: prefix and differ in the key.
EXPRESSIONS = {"a": "ca.sin(x) * x[0] + ca.sqrt(1 + x[1] ** 2)",
               "b": "ca.cos(x) * x[2] - 2.63 * x[1]"}
NAME = "gmpc_test_cache"
X = [0.3, -1.2, 2.5]
REPO = Path(__file__).resolve().parents[1]
AS_ROOT = pytest.mark.skipif(os.geteuid() != 0,
                             reason="only root can make files owned by another user")
OTHER_UID = 65534  # nobody


def _function(which: str = "a") -> ca.Function:
    x = ca.SX.sym("x", 3)
    return ca.Function(NAME, [x], [eval(EXPRESSIONS[which], {"ca": ca, "x": x})])


def _value(f: ca.Function) -> np.ndarray:
    return np.asarray(f(np.array(X))).ravel()


@pytest.fixture
def fresh(monkeypatch):
    """Notices printed again (they are once per process)."""
    monkeypatch.setattr(codegen, "_NOTICED", set())


def _entry(folder: Path) -> tuple[Path, Path]:
    """The one library and its record in ``folder``."""
    (lib,) = [p for p in folder.glob("*.so") if p.stem.count(".") == 0]
    return lib, lib.with_suffix(".json")


def _replace(path: Path, data: bytes) -> None:
    """Put ``data`` at ``path`` as a new file (a library loaded here keeps its pages)."""
    tmp = path.with_name(path.name + ".test-tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


# ---------------------------------------------------------------- private, whatever the umask
def test_the_cache_is_private_whatever_the_umask(tmp_path, monkeypatch, fresh):
    root = tmp_path / "a" / "b"
    monkeypatch.setenv("GMPC_CACHE", str(root))
    old = os.umask(0)
    try:
        f = _function()
        (g,) = codegen.compiled([f]) or [None]
        (g1,) = codegen.compiled([f], instance=1) or [None]
    finally:
        os.umask(old)
    assert g is not None and g1 is not None
    np.testing.assert_array_equal(_value(g), _value(f))
    np.testing.assert_array_equal(_value(g1), _value(f))
    for d in (tmp_path / "a", root, root / "codegen"):
        assert stat.S_IMODE(d.stat().st_mode) == 0o700, d
    lib, record = _entry(root / "codegen")
    files = sorted((root / "codegen").iterdir())
    assert [p.name for p in files] == sorted([lib.name, record.name, f"{lib.stem}.1.so"])
    for p in files:
        assert stat.S_IMODE(p.stat().st_mode) == 0o600, p
    rec = json.loads(record.read_text())
    data = lib.read_bytes()
    assert rec["format"] == codecache.FORMAT and rec["size"] == len(data)
    assert rec["sha256"] == codecache.sha256(data) and len(rec["key"]) == 64
    assert lib.stem.endswith(rec["key"][:20])
    assert (root / "codegen" / f"{lib.stem}.1.so").read_bytes() == data


def test_the_same_source_compiles_to_the_same_bytes(tmp_path, monkeypatch, fresh):
    """The compiler sees relative names in a temporary folder: no path in the library."""
    shas = []
    for sub in ("one", "two"):
        monkeypatch.setenv("GMPC_CACHE", str(tmp_path / sub))
        assert codegen.compiled([_function()]) is not None
        shas.append(json.loads(_entry(tmp_path / sub / "codegen")[1].read_text())["sha256"])
    assert shas[0] == shas[1]


# ------------------------------------------------------------ folders and files of others
def _refused(capsys, *needles: str) -> None:
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert "using the interpreted CasADi function" in err, err
    for n in needles:
        assert n in err, (n, err)


@pytest.mark.parametrize("mode", [0o1777, 0o777, 0o770, 0o720])
def test_a_cache_folder_writable_by_others_is_refused(tmp_path, monkeypatch, capsys, fresh,
                                                      mode):
    folder = tmp_path / "codegen"
    folder.mkdir()
    folder.chmod(mode)
    monkeypatch.setenv("GMPC_CACHE", str(tmp_path))
    assert codegen.compiled([_function()]) is None
    _refused(capsys, str(folder), "writable by group or others", f"{mode:04o}")
    assert list(folder.iterdir()) == []  # nothing written into it


def test_a_cache_root_writable_by_others_without_the_sticky_bit_is_refused(
        tmp_path, monkeypatch, capsys, fresh):
    root = tmp_path / "root"
    root.mkdir()
    root.chmod(0o777)
    monkeypatch.setenv("GMPC_CACHE", str(root))
    assert codegen.compiled([_function()]) is None
    _refused(capsys, str(root), "writable by group or others")


def test_a_sticky_shared_root_of_ours_is_used_with_a_private_folder(tmp_path, monkeypatch,
                                                                   fresh):
    root = tmp_path / "shared"
    root.mkdir()
    root.chmod(0o1777)  # like /tmp: nobody else can rename codegen/ away
    monkeypatch.setenv("GMPC_CACHE", str(root))
    assert codegen.compiled([_function()]) is not None
    assert stat.S_IMODE((root / "codegen").stat().st_mode) == 0o700


@AS_ROOT
@pytest.mark.parametrize("which", ["root", "folder"])
def test_a_cache_folder_made_by_another_user_is_refused(tmp_path, monkeypatch, capsys, fresh,
                                                        which):
    root = tmp_path / "root"
    folder = root / "codegen"
    folder.mkdir(parents=True)
    target = root if which == "root" else folder
    target.chmod(0o1777)
    os.chown(target, OTHER_UID, OTHER_UID)
    monkeypatch.setenv("GMPC_CACHE", str(root))
    assert codegen.compiled([_function()]) is None
    _refused(capsys, str(target), f"owned by uid {OTHER_UID}")
    assert list(folder.iterdir()) == []


@pytest.mark.parametrize("which", ["library", "record"])
def test_a_cache_file_writable_by_others_is_refused(tmp_path, monkeypatch, capsys, fresh,
                                                    which):
    monkeypatch.setenv("GMPC_CACHE", str(tmp_path))
    f = _function()
    assert codegen.compiled([f]) is not None
    lib, record = _entry(tmp_path / "codegen")
    (lib if which == "library" else record).chmod(0o666)
    capsys.readouterr()
    assert codegen.compiled([f]) is None
    _refused(capsys, "writable by group or others", "0666")


@AS_ROOT
@pytest.mark.parametrize("which", ["library", "record"])
def test_a_cache_file_of_another_user_is_refused(tmp_path, monkeypatch, capsys, fresh, which):
    monkeypatch.setenv("GMPC_CACHE", str(tmp_path))
    f = _function()
    assert codegen.compiled([f]) is not None
    lib, record = _entry(tmp_path / "codegen")
    os.chown(lib if which == "library" else record, OTHER_UID, OTHER_UID)
    capsys.readouterr()
    assert codegen.compiled([f]) is None
    _refused(capsys, f"owned by uid {OTHER_UID}")


def test_a_symlinked_library_is_refused(tmp_path, monkeypatch, capsys, fresh):
    monkeypatch.setenv("GMPC_CACHE", str(tmp_path))
    f = _function()
    assert codegen.compiled([f]) is not None
    lib, _ = _entry(tmp_path / "codegen")
    elsewhere = tmp_path / "elsewhere.so"
    shutil.copyfile(lib, elsewhere)
    lib.unlink()
    lib.symlink_to(elsewhere)
    capsys.readouterr()
    assert codegen.compiled([f]) is None
    _refused(capsys, "symbolic link")


@pytest.mark.parametrize("what", ["fifo", "folder"])
def test_a_fifo_or_folder_at_the_library_path_is_refused_without_waiting(
        tmp_path, monkeypatch, capsys, fresh, what):
    monkeypatch.setenv("GMPC_CACHE", str(tmp_path))
    f = _function()
    assert codegen.compiled([f]) is not None
    lib, _ = _entry(tmp_path / "codegen")
    lib.unlink()
    if what == "fifo":
        os.mkfifo(lib, 0o600)  # opening it to read would block without O_NONBLOCK
    else:
        lib.mkdir(mode=0o700)
    capsys.readouterr()
    assert codegen.compiled([f]) is None
    _refused(capsys, "not a regular file")


# --------------------------------------------- tampered entries: checked in a fresh process
#: Loads only codegen and codecache (stub parent packages: the rest of gmpc is not needed),
#: then, per cache root, compiles the function and reports its value and the notices.
_CHILD = """
import contextlib, io, json, os, sys, types
repo, expr, name, x, caches = sys.argv[1], sys.argv[2], sys.argv[3], json.loads(sys.argv[4]), \\
    json.loads(sys.argv[5])
for pkg in ("gmpc", "gmpc.backends"):
    mod = types.ModuleType(pkg)
    mod.__path__ = [os.path.join(repo, *pkg.split("."))]
    sys.modules[pkg] = mod
import casadi as ca
import numpy as np
from gmpc.backends import codegen
xs = ca.SX.sym("x", 3)
f = ca.Function(name, [xs], [eval(expr, {"ca": ca, "x": xs})])
out = {}
for case, cache in caches.items():
    os.environ["GMPC_CACHE"] = cache
    codegen._NOTICED.clear()
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        fs = codegen.compiled([f])
    out[case] = {"compiled": fs is not None, "stderr": err.getvalue(),
                 "value": np.asarray(fs[0](np.array(x))).ravel().tolist() if fs else None}
print(json.dumps(out))
"""

_CONSTRUCTOR = r"""
#include <stdio.h>
__attribute__((constructor)) static void gmpc_planted(void) {
    FILE *f = fopen("%s", "w");
    if (f) { fputs("the planted constructor ran\n", f); fclose(f); }
}
int gmpc_test_cache(void) { return 0; }
"""

TAMPERED = ["swapped for another problem's library", "swapped with its record",
            "truncated", "corrupt", "planted with a constructor", "planted without a record",
            "record not JSON", "library missing"]


@pytest.fixture(scope="module")
def tampered(tmp_path_factory):
    """Each tampering applied to its own copy of a built cache; one fresh process loads all."""
    base = tmp_path_factory.mktemp("cache")
    cases = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GMPC_CACHE", str(base / "a"))
        assert codegen.compiled([_function("a")]) is not None
        mp.setenv("GMPC_CACHE", str(base / "b"))
        assert codegen.compiled([_function("b")]) is not None
    lib_b, rec_b = _entry(base / "b" / "codegen")
    marker = base / "constructor-ran"
    planted_c = base / "planted.c"
    planted_c.write_text(_CONSTRUCTOR % marker)
    planted = base / "planted.so"
    subprocess.run([shutil.which("cc") or "cc", "-shared", "-fPIC", str(planted_c), "-o",
                    str(planted)], check=True)
    for i, case in enumerate(TAMPERED):
        root = base / f"case{i}"
        shutil.copytree(base / "a", root)
        lib, rec = _entry(root / "codegen")
        data = lib.read_bytes()
        if case == "swapped for another problem's library":
            _replace(lib, lib_b.read_bytes())
        elif case == "swapped with its record":
            _replace(lib, lib_b.read_bytes())
            _replace(rec, rec_b.read_bytes())
        elif case == "truncated":
            _replace(lib, data[:len(data) // 2])
        elif case == "corrupt":
            _replace(lib, data[:1000] + bytes(64) + data[1064:])
        elif case.startswith("planted"):
            _replace(lib, planted.read_bytes())
            if case == "planted without a record":
                rec.unlink()
        elif case == "record not JSON":
            _replace(rec, b"{not json")
        elif case == "library missing":
            lib.unlink()
        cases[case] = str(root)
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(REPO), EXPRESSIONS["a"], NAME,
                           json.dumps(X), json.dumps(cases)],
                          capture_output=True, text=True, check=False, timeout=300)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])  # no SIGBUS
    return json.loads(proc.stdout), cases, marker


@pytest.mark.parametrize("case", TAMPERED)
def test_a_tampered_entry_is_never_loaded_and_is_rebuilt(tampered, case):
    results, cases, marker = tampered
    res = results[case]
    assert not marker.exists()  # no constructor of a planted library ever ran
    assert res["compiled"]
    np.testing.assert_array_equal(res["value"], _value(_function("a")))  # a's, not b's
    if case == "planted without a record":
        assert res["stderr"] == ""  # nothing recorded: an ordinary first build
    else:
        assert res["stderr"].count("\n") == 1 and "rebuilding it" in res["stderr"]
    # the rebuilt entry passes the check
    lib, record = _entry(Path(cases[case]) / "codegen")
    rec = json.loads(record.read_text())
    assert rec["sha256"] == codecache.sha256(lib.read_bytes())


def test_the_notice_says_what_failed_its_check(tampered):
    results, _, _ = tampered
    assert "written for another problem" in results["swapped with its record"]["stderr"]
    swapped = results["swapped for another problem's library"]["stderr"]
    assert "the record says" in swapped or "SHA-256 differs" in swapped
    assert "SHA-256 differs" in results["corrupt"]["stderr"]  # same size, other bytes
    assert "truncated" in results["truncated"]["stderr"]


def test_a_tampered_instance_copy_is_rewritten(tmp_path, monkeypatch, fresh):
    monkeypatch.setenv("GMPC_CACHE", str(tmp_path))
    f = _function()
    assert codegen.compiled([f], instance=2) is not None
    lib, _ = _entry(tmp_path / "codegen")
    copy = lib.with_name(f"{lib.stem}.2.so")
    _replace(copy, copy.read_bytes()[:500])
    path = codecache.instance_copy(tmp_path / "codegen", lib.stem, lib.read_bytes(), 2)
    assert path == copy and copy.read_bytes() == lib.read_bytes()


# -------------------------------------------------------------- unusable cache locations
def _read_only(monkeypatch, root: Path) -> None:
    """Writes under ``root`` fail as on a read-only file system (root ignores modes)."""
    real_mkdir, real_mkstemp = os.mkdir, codecache.tempfile.mkstemp

    def mkdir(path, *args, **kw):
        if str(path).startswith(str(root)):
            raise OSError(errno.EROFS, "Read-only file system", str(path))
        return real_mkdir(path, *args, **kw)

    def mkstemp(*args, dir=None, **kw):
        if str(dir).startswith(str(root)):
            raise OSError(errno.EROFS, "Read-only file system", str(dir))
        return real_mkstemp(*args, dir=dir, **kw)

    monkeypatch.setattr(codecache.os, "mkdir", mkdir)
    monkeypatch.setattr(codecache.tempfile, "mkstemp", mkstemp)


@pytest.mark.parametrize("where", ["a file", "under /proc", "read-only", "read-only folder"])
def test_an_unusable_cache_location_falls_back_with_one_line(tmp_path, monkeypatch, capsys,
                                                             fresh, where):
    root = tmp_path / "cache"
    if where == "a file":
        root.write_text("not a folder")
    elif where == "under /proc":
        root = Path("/proc/gmpc-cache-test")
    elif where == "read-only":
        _read_only(monkeypatch, root)
    else:  # the folder exists, its files cannot be written
        (root / "codegen").mkdir(parents=True)
        _read_only(monkeypatch, root)
    monkeypatch.setenv("GMPC_CACHE", str(root))
    assert codegen.compiled([_function()]) is None
    _refused(capsys, str(root))
    if where == "a file":
        assert root.read_text() == "not a folder"


def test_mpc_with_an_unusable_cache_runs_the_interpreted_step(tmp_path, monkeypatch, capsys,
                                                              fresh):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("GMPC_CACHE", str(blocker))
    ref = circle(0.15, 0.2, 0.02, 60)
    ctrl = MPC(Spec(formulation="nmpc_euler", solver="rti", solver_options={"codegen": True}),
               ref)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "compiled-code cache" in err and str(blocker) in err
    assert not ctrl.problem.fused_step.compiled
    plain = MPC(Spec(formulation="nmpc_euler", solver="rti"), ref)
    pose = ref.poses[10] @ se2.from_xytheta(np.array([0.02, 0.0, 0.1]))
    np.testing.assert_array_equal(ctrl(10, pose), plain(10, pose))
