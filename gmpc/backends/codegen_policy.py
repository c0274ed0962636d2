"""When a fused step is compiled to C: the ``codegen`` solver option and its default.

A fused step (:class:`~gmpc.backends.casadi_backend.FusedStep`,
:class:`~gmpc.backends.rti.RTIStep`) is generated as C and compiled once
(:mod:`gmpc.backends.codegen`) when its ``solver_options`` say ``codegen = true``, and by
default wherever the compiled step is pinned to the interpreted one (to 1e-12, the
compiler's flags keep every rounding of the interpreted function): the fused real-time
iteration (solver ``rti``) and the fused condensed QP step of the solvers in
:data:`COMPILED_BY_DEFAULT` below :data:`~gmpc.backends.registry.RTI_FROM_HORIZON` (the
dense QP's C grows with N²: its first compilation takes about 1.5 s at N = 10 and 6 s
at N = 19; from N = 20 the default QP of an unconstrained problem is the RTI's Riccati
step). Elsewhere the default is the interpreted step.
``codegen = false`` opts out. Without a C compiler the step runs interpreted and one
line on stderr says so (once per process).
"""

from __future__ import annotations

import os
import shutil
from typing import Any

from gmpc.backends import codegen
from gmpc.errors import ValidationError

__all__ = ["CODEGEN_OPTION", "COMPILED_BY_DEFAULT", "wants_codegen", "split_codegen",
           "compiler_found"]

#: The ``solver_options`` key (a library option, never passed to a CasADi plugin).
CODEGEN_OPTION = "codegen"
#: CasADi QP plugins whose fused condensed step is compiled by default (generated code
#: tested equal to the interpreted step to 1e-12: ``tests/test_fast_paths.py``).
COMPILED_BY_DEFAULT = frozenset({"daqp"})


def _check(value: Any) -> bool | None:
    """The option's value as given: ``True`` / ``False``, or ``None`` when absent."""
    if value is None or isinstance(value, bool):
        return value
    raise ValidationError("solver_options.codegen",
                          f"must be true or false (compile the fused step to C), got {value!r}")


def split_codegen(options: dict[str, Any]) -> tuple[bool | None, dict[str, Any]]:
    """``(codegen, the other options)``: the library's option taken out of a plugin's.

    Raises:
        ValidationError: ``codegen`` is not a boolean.
    """
    rest = {k: v for k, v in options.items() if k != CODEGEN_OPTION}
    return _check(options.get(CODEGEN_OPTION)), rest


def wants_codegen(value: Any, default: bool) -> bool:
    """Whether to compile: the option when given, else ``default``.

    Args:
        value: ``solver_options["codegen"]`` (``None`` when absent).
        default: Whether this step is compiled by default (see the module docstring).

    Raises:
        ValidationError: ``value`` is not a boolean.
    """
    given = _check(value)
    return default if given is None else given


def compiler_found() -> bool:
    """Whether the C compiler (``$CC``, else ``cc``) is on the path; if not, one notice.

    The notice is the one :func:`gmpc.backends.codegen.compiled` prints (once per process).
    """
    if shutil.which(os.environ.get("CC", "cc")) is not None:
        return True
    codegen._notice("no C compiler found (set CC)")
    return False
