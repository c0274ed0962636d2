"""C code generation of CasADi functions (gmpc.backends.codegen): flags, fallback, cache."""

from __future__ import annotations

import os
import stat

import casadi as ca
import numpy as np
import pytest

from gmpc.backends import codegen
from gmpc.errors import ValidationError


def _function() -> ca.Function:
    x = ca.SX.sym("x", 3)
    return ca.Function("gmpc_test_cg", [x], [ca.sin(x) * x[0] + ca.sqrt(1 + x[1] ** 2)])


def test_compiled_function_equals_the_interpreted_one_and_is_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("GMPC_CACHE", str(tmp_path))
    f = _function()
    (g,) = codegen.compiled([f]) or [None]
    assert g is not None
    x = np.array([0.3, -1.2, 2.5])
    np.testing.assert_array_equal(np.asarray(g(x)), np.asarray(f(x)))
    libs = list((tmp_path / "codegen").glob("*.so"))
    assert len(libs) == 1
    mtime = libs[0].stat().st_mtime_ns
    assert codegen.compiled([f]) is not None  # loaded from the cache, not rebuilt
    assert libs[0].stat().st_mtime_ns == mtime


def test_a_compiler_without_march_native_gets_the_portable_flags(tmp_path, monkeypatch):
    """A compiler that refuses -march=native still compiles the function (portable flags)."""
    monkeypatch.delenv(codegen.OPT_ENV, raising=False)  # the default flags (make test: -O0)
    real = codegen.shutil.which("cc")
    assert real is not None
    log = tmp_path / "calls.txt"
    fake = tmp_path / "fakecc"
    fake.write_text("#!/bin/sh\n"
                    f"echo \"$@\" >> {log}\n"
                    "case \"$*\" in *-march=native*) echo 'unknown flag' >&2; exit 1;; esac\n"
                    f"exec {real} \"$@\"\n")
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("CC", str(fake))
    monkeypatch.setenv("GMPC_CACHE", str(tmp_path / "cache"))
    f = _function()
    (g,) = codegen.compiled([f]) or [None]
    assert g is not None
    x = np.array([1.0, 2.0, -0.5])
    np.testing.assert_array_equal(np.asarray(g(x)), np.asarray(f(x)))
    calls = log.read_text().splitlines()
    # CFLAGS, then the native flags without the x86 one, then the portable flags
    assert len(calls) == 3 and all("-march=native" in c for c in calls[:2])
    assert "-march=native" not in calls[2]
    assert all(fl in calls[2].split() for fl in codegen.PORTABLE_CFLAGS)
    assert os.path.exists(tmp_path / "cache" / "codegen")


def test_the_optimization_level_is_the_environments_and_keeps_every_number(tmp_path,
                                                                           monkeypatch):
    monkeypatch.setenv("GMPC_CACHE", str(tmp_path / "cache"))
    f = _function()
    x = np.array([1.0, 2.0, -0.5])
    for level in ("-O0", "-O2"):
        monkeypatch.setenv(codegen.OPT_ENV, level)
        assert level in codegen._flags(codegen.CFLAGS)
        assert [fl for fl in codegen._flags(codegen.CFLAGS) if fl.startswith("-O")] == [level]
        (g,) = codegen.compiled([f]) or [None]
        assert g is not None
        np.testing.assert_array_equal(np.asarray(g(x)), np.asarray(f(x)))
    assert len(list((tmp_path / "cache" / "codegen").glob("*.so"))) == 2  # one per level
    monkeypatch.setenv(codegen.OPT_ENV, "-Ofast")
    with pytest.raises(ValidationError, match=r"^GMPC_CODEGEN_OPT: must be one of -O0, -O1"):
        codegen._flags(codegen.CFLAGS)
