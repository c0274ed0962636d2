"""CasADi functions generated as C, compiled once with the system compiler, cached.

:func:`compiled` turns CasADi functions (e.g. the fused RTI step with its QP solve) into
C (``casadi.CodeGenerator``), compiles the file into a shared library with the system C
compiler (``$CC``, else ``cc``) and loads the functions back (``casadi.external``). The
library is cached under ``$GMPC_CACHE`` (default ``~/.cache/gmpc``) in ``codegen/``, named
by the SHA-256 of the generated source, the compiler command, the CasADi version and the
CPU (the code is compiled for the machine's own instruction set, :data:`CFLAGS`), so
one problem is compiled once per machine; a build, a test or a benchmark that compiles
the same problem again only loads it. The cache is private and every library is checked
against the SHA-256 recorded when it was built before it is loaded
(:mod:`gmpc.backends.codecache`): an entry that fails the check is rebuilt, a cache
location that cannot be used or is not private gets one line on stderr and the
interpreted functions.

Without a compiler, when generation or compilation fails (a plugin without code
generation, e.g.) or when the source is too large to pay (:data:`MAX_SOURCE_BYTES`), it
prints one line to stderr saying so and returns ``None``: the caller keeps the
interpreted functions, which compute the same numbers.
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import casadi as ca

from gmpc.backends import codecache
from gmpc.errors import ValidationError

__all__ = ["compiled", "cache_dir", "cache_root", "CFLAGS", "FALLBACK_CFLAGS", "PORTABLE_CFLAGS",
           "MAX_SOURCE_BYTES"]

#: Compiler flags of the generated code. ``-march=native`` (the machine's instruction set)
#: made the compiled Lie NMPC RTI batch ~15 % faster here than plain ``-O2`` (85 -> 97
#: runs/s); ``-mno-avx512f`` keeps the 512-bit instructions out: with them the Euler
#: NMPC's compiled RTI step took 9.0 us instead of 4.9 (measured on this Xeon, one step
#: evaluated 10^5 times; the time sat in the scalar calls of libm's ``fmax`` after the
#: vector code, the pattern of a vector-to-scalar transition penalty), while the Lie NMPC
#: and GMPC steps ran the same either way. ``-ffp-contract=off`` keeps every product and
#: sum rounded as the interpreted function rounds it (no fused multiply-add), so both
#: compute the same numbers. ``-O3`` was no faster than ``-O2``.
CFLAGS = ("-O2", "-march=native", "-mno-avx512f", "-ffp-contract=off", "-fPIC", "-shared")
#: The flags tried when the compiler refuses :data:`CFLAGS` (``-mno-avx512f`` is an x86
#: flag), then when it refuses ``-march=native`` too.
FALLBACK_CFLAGS = (("-O2", "-march=native", "-ffp-contract=off", "-fPIC", "-shared"),
                   ("-O2", "-ffp-contract=off", "-fPIC", "-shared"))
#: The last resort of :data:`FALLBACK_CFLAGS` (no ``-march=native``).
PORTABLE_CFLAGS = FALLBACK_CFLAGS[-1]
#: Largest generated source that is compiled (bytes). The nmpc_lie RTI step is ~3 MB at
#: N = 50 (the dense condensed QP grows with N²): ``cc -O2`` takes about 2 minutes on it,
#: ``-O1`` longer still, and ``-O0`` code ran slower than the interpreted function; at
#: that size the compiled call does not pay.
MAX_SOURCE_BYTES = 1_000_000

#: The environment variable that sets the optimization level of the generated code, and
#: the levels it accepts. ``-O0`` compiles about 4x faster (0.3 s instead of 1.15 s for
#: the N = 10 GMPC step) and runs slower; the numbers are the same at every level (no
#: ``-ffast-math``, ``-ffp-contract=off``: IEEE operations in the order written). The
#: test suite sets ``-O0`` (``make test``), the benchmarks keep the default ``-O2``.
OPT_ENV = "GMPC_CODEGEN_OPT"
OPT_LEVELS = ("-O0", "-O1", "-O2", "-O3")

_NOTICED: set[str] = set()


def _flags(flags: Sequence[str]) -> list[str]:
    """``flags`` with the optimization level of :data:`OPT_ENV` when it is set.

    Raises:
        ValidationError: The variable holds another value than :data:`OPT_LEVELS`.
    """
    level = os.environ.get(OPT_ENV, "").strip()
    if not level:
        return list(flags)
    if level not in OPT_LEVELS:
        raise ValidationError(OPT_ENV, f"must be one of {', '.join(OPT_LEVELS)}, got {level!r}")
    return [level if f.startswith("-O") else f for f in flags]
#: Wall time (s) of the last compilation in this process (a cached library costs none).
last_compile_s = 0.0


def _progress(message: str) -> None:
    """A progress line on stderr when it is a terminal (a first compile takes seconds)."""
    if sys.stderr.isatty():
        print(f"gmpc: {message}", file=sys.stderr, flush=True)


def cache_root() -> Path:
    """The cache root: ``$GMPC_CACHE``, default ``~/.cache/gmpc``."""
    root = os.environ.get("GMPC_CACHE") or os.path.join(os.path.expanduser("~"), ".cache",
                                                        "gmpc")
    return Path(root)


def cache_dir() -> Path:
    """Where compiled libraries are kept (``cache_root() / "codegen"``)."""
    return cache_root() / "codegen"


def _notice(message: str, then: str = "using the interpreted CasADi function") -> None:
    """One line to stderr, once per message and process."""
    if message not in _NOTICED:
        _NOTICED.add(message)
        print(f"gmpc: {message}; {then}", file=sys.stderr)


def _cached(folder: Path, stem: str, key: str) -> bytes | None:
    """The verified library of entry ``stem``, or ``None`` (to be built).

    ``None`` also when the entry failed its check: a notice says which check, and the
    caller rebuilds it.
    """
    try:
        return codecache.verified(folder, stem, key)
    except codecache.CacheMismatch as exc:
        _notice(f"compiled-code cache: {exc}", "rebuilding it")
        return None


def _build(cc: str, include: str, libs: list[str], base: str, source: str, name: str
           ) -> bytes | None:
    """The library compiled from ``source`` (bytes), or ``None`` with a notice.

    The compiler runs in a temporary folder on relative file names, so the same source
    gives the same bytes wherever it is built.
    """
    with tempfile.TemporaryDirectory() as tmp:
        Path(tmp, f"{base}.c").write_text(source)
        args = [f"{base}.c", "-o", "lib.so", *libs]
        proc = subprocess.run([cc, *_flags(CFLAGS), include, *args], capture_output=True, text=True,
                              check=False, cwd=tmp)
        for flags in FALLBACK_CFLAGS:  # a compiler without the x86 or native flags
            if proc.returncode == 0:
                break
            proc = subprocess.run([cc, *_flags(flags), include, *args], capture_output=True,
                                  text=True, check=False, cwd=tmp)
        if proc.returncode != 0:
            first = (proc.stderr.strip().splitlines() or ["?"])[0][:100]
            _notice(f"compiling {name!r} failed ({first})")
            return None
        return Path(tmp, "lib.so").read_bytes()


def _cpu_id() -> str:
    """The CPU the code is compiled for (its model and flags; the architecture elsewhere)."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return platform.machine() + platform.processor()
    keep = [ln for ln in lines if ln.startswith(("model name", "flags", "Features"))]
    return platform.machine() + "|" + "|".join(sorted(set(keep)))


def _casadi_dir() -> Path:
    return Path(ca.__file__).resolve().parent


def compiled(functions: Sequence[ca.Function], instance: int = 0) -> list[ca.Function] | None:
    """The functions compiled to C and loaded, or ``None`` (with a one-line notice).

    Args:
        functions: CasADi functions with distinct names (generated into one library).
        instance: Load copy number ``instance`` of the library (a separate file, so a
            separate set of the generated code's static memory): the generated memory
            checkout is not thread-safe, so threads that call at the same time each need
            their own instance.

    Returns:
        ``casadi.external`` functions with the same names and signatures, in order.

    """
    cc = shutil.which(os.environ.get("CC", "cc"))
    if cc is None:
        _notice("no C compiler found (set CC)")
        return None
    names = [f.name() for f in functions]
    base = "gmpc_" + hashlib.sha1("|".join(names).encode()).hexdigest()[:10]
    try:
        with tempfile.TemporaryDirectory() as tmp:
            cg = ca.CodeGenerator(f"{base}.c", {"with_header": False})
            for f in functions:
                cg.add(f)
            cg.generate(tmp + os.sep)
            source = Path(tmp, f"{base}.c").read_text()
    except RuntimeError as exc:
        _notice(f"no C code generation for {names[0]!r} ({str(exc).splitlines()[0][:80]})")
        return None
    if len(source) > MAX_SOURCE_BYTES:
        _notice(f"{len(source) / 1e6:.1f} MB of C for {names[0]!r} (more than "
                f"{MAX_SOURCE_BYTES / 1e6:.0f} MB): not compiled, it would not pay")
        return None
    cdir = _casadi_dir()
    include = f"-I{cdir / 'include'}"
    cmd = [cc, *_flags(CFLAGS), include]
    libs: list[str] = []
    if "daqp/api.h" in source:  # the QP solver the generated code calls
        libs += [f"-L{cdir}", "-ldaqp", f"-Wl,-rpath,{cdir}"]
    libs.append("-lm")
    version = str(getattr(ca, "__version__", "?"))
    key = hashlib.sha256("\n".join([source, " ".join(cmd + libs), version, _cpu_id()])
                         .encode()).hexdigest()
    stem = f"{base}_{key[:20]}"
    try:
        folder = codecache.private_folder(cache_root())
        data = _cached(folder, stem, key)
        if data is None:
            started = time.perf_counter()
            _progress(f"compiling {names[0]!r} to C (once per problem structure) ...")
            built = _build(cc, include, libs, base, source, names[0])
            if built is None:
                return None
            global last_compile_s
            last_compile_s = time.perf_counter() - started
            _progress(f"compiled {names[0]!r} in {last_compile_s:.1f} s (cached in {folder})")
            codecache.publish(folder, stem, key, built)
            data = codecache.verified(folder, stem, key)  # what is loaded is what was checked
            if data is None:
                raise codecache.CacheMismatch(f"{stem}.json vanished after it was written")
        lib = (codecache.instance_copy(folder, stem, data, instance) if instance
               else folder / f"{stem}.so")
    except (codecache.CacheUnusable, codecache.CacheMismatch) as exc:
        _notice(f"compiled-code cache: {exc}")
        return None
    except OSError as exc:
        _notice(f"compiled-code cache {str(cache_dir())!r} cannot be used "
                f"({exc.strerror or exc})")
        return None
    try:
        return [ca.external(n, str(lib)) for n in names]
    except RuntimeError as exc:
        _notice(f"loading {lib.name} failed ({str(exc).splitlines()[0][:80]})")
        return None
