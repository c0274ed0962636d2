"""Bounded work: estimates of a run's memory and of a build's size, checked before allocating.

A request above a cap is refused before any allocation with one line naming the field and
the cap (:class:`gmpc.errors.BoundError`, a ``ValidationError``: the CLI exits 2). The caps,
chosen so that a default run stays far below them and a typo (``--steps 1000000000``,
``--dt 1e-12``, ``--horizon 100000``, ``--grid horizon=1:1000000000:1``) is caught:

* :data:`MAX_RUN_BYTES` — memory of one run (reference, stage parameters, record):
  :func:`run_bytes` estimates :data:`BYTES_PER_STEP` bytes per step, so about 4.5 million
  steps (25 h at 50 Hz);
* :data:`MAX_HORIZON` — prediction horizon; building a condensed QP grows with ``N²`` in
  memory and ``N³`` in time (N = 1000: a 16 MB Hessian, minutes of symbolic work);
* :data:`MAX_GRID_POINTS` — points of one sweep grid (counted from the ranges before they
  are expanded);
* :data:`MAX_RUNS` — runs of one experiment (a seed count is checked before its list
  is made);
* :data:`MAX_EXPERIMENT_STEPS` — control steps of a whole experiment (variants × seeds ×
  steps), about 14 h at the typical 0.2 ms per step;
* reference files — checked before they are read (:func:`check_file_bytes`: the file's size
  against :func:`max_steps` rows of :data:`FILE_BYTES_PER_STEP` bytes; then the row count,
  from a parquet file's metadata or by counting a CSV file's lines, against the step cap).

Lifting the caps, for users who mean it: ``gmpc ... --no-limits``, the environment variable
``GMPC_NO_LIMITS=1`` (inherited by worker processes) or :func:`lift_limits`. Only these
lift them: a ``no_limits`` key in a spec or experiment file is refused (a file copied from
someone else must not lift the caps of the one who runs it).
"""

from __future__ import annotations

import os

from gmpc.errors import BoundError

__all__ = ["MAX_RUN_BYTES", "MAX_HORIZON", "MAX_GRID_POINTS", "MAX_EXPERIMENT_STEPS",
           "BYTES_PER_STEP", "run_bytes", "limits_lifted", "lift_limits", "check_steps",
           "check_horizon", "check_grid_points", "check_runs", "check_experiment_steps",
           "MAX_RUNS", "FILE_BYTES_PER_STEP", "max_steps", "check_file_bytes"]

#: Memory cap of one run (bytes).
MAX_RUN_BYTES = 2 * 1024**3
#: Estimated bytes per control step of a run: reference poses, inverses and inputs
#: (~180 B), the MPC's stage parameters and padded inputs (~120 B), the record's arrays
#: and per-step strings (~180 B).
BYTES_PER_STEP = 480
#: Cap of the prediction horizon N (steps).
MAX_HORIZON = 1000
#: Cap of the points of one sweep grid.
MAX_GRID_POINTS = 10_000
#: Cap of the runs of one experiment (variants x seeds).
MAX_RUNS = 1_000_000
#: Cap of the control steps of one experiment (all its runs).
MAX_EXPERIMENT_STEPS = 250_000_000
#: Largest bytes per row of a reference file within the step cap (a row ``t, x, y, theta``
#: written with 17 digits is about 90 B; the rest leaves room for other columns).
FILE_BYTES_PER_STEP = 512

_ENV = "GMPC_NO_LIMITS"
_HOW = "pass --no-limits (or set GMPC_NO_LIMITS=1) to lift it"


def limits_lifted() -> bool:
    """Whether the caps are lifted (``GMPC_NO_LIMITS`` set to a non-empty value but ``0``)."""
    return os.environ.get(_ENV, "") not in ("", "0")


def lift_limits(lifted: bool = True) -> None:
    """Lift (or restore) the caps for this process and the workers it starts."""
    if lifted:
        os.environ[_ENV] = "1"
    else:
        os.environ.pop(_ENV, None)


def run_bytes(steps: int) -> int:
    """Estimated memory (bytes) of a run of ``steps`` control steps."""
    return int(steps) * BYTES_PER_STEP


def max_steps() -> int:
    """The step cap of one run: the steps :data:`MAX_RUN_BYTES` allows."""
    return MAX_RUN_BYTES // BYTES_PER_STEP


def _refuse(field: str, message: str) -> None:
    if not limits_lifted():
        raise BoundError(field, f"{message}; {_HOW}")


def check_steps(field: str, steps: int, dt: float | None = None, *, source: str = "") -> int:
    """Refuse a run longer than :data:`MAX_RUN_BYTES` allows; returns ``steps``.

    Args:
        field: Field named in the error.
        steps: Control steps.
        dt: Control period (s), for the message.
        source: What holds the steps (e.g. a file), for the message.

    """
    if run_bytes(steps) > MAX_RUN_BYTES:
        cap = max_steps()
        at = f" ({steps * dt:.3g} s at dt = {dt:g} s)" if dt else ""
        of, which = (f"{source} holds at least ", ", which") if source else ("", "")
        _refuse(field, f"{of}{steps} steps{at}{which} need about {run_bytes(steps) / 1024**3:.3g} "
                       f"GiB, above the cap of {MAX_RUN_BYTES / 1024**3:g} GiB ({cap} steps)")
    return steps


def check_file_bytes(field: str, source: str, size: int) -> int:
    """Refuse a reference file larger than the step cap's rows can be; returns ``size``.

    Args:
        field: Field named in the error.
        source: The file, for the message.
        size: Its size (bytes), e.g. from ``os.stat`` (a sparse file counts its length).

    """
    limit = max_steps() * FILE_BYTES_PER_STEP
    if size > limit:
        _refuse(field, f"{source} is {size / 1e6:.4g} MB, more than a reference within the "
                       f"step cap can take ({max_steps()} rows of at most "
                       f"{FILE_BYTES_PER_STEP} B: {limit / 1e6:.4g} MB); it is not read")
    return size


def check_horizon(field: str, horizon: int) -> int:
    """Refuse a horizon above :data:`MAX_HORIZON`; returns ``horizon``."""
    if horizon > MAX_HORIZON:
        _refuse(field, f"{horizon} is above the cap of {MAX_HORIZON} (the QP build grows "
                       f"with N² in memory, N³ in time)")
    return horizon


def check_grid_points(field: str, points: int) -> int:
    """Refuse a sweep grid of more than :data:`MAX_GRID_POINTS` points."""
    if points > MAX_GRID_POINTS:
        _refuse(field, f"{points} grid points, above the cap of {MAX_GRID_POINTS}")
    return points


def check_runs(field: str, runs: int) -> int:
    """Refuse more than :data:`MAX_RUNS` runs (counted before the list of them exists)."""
    if runs > MAX_RUNS:
        _refuse(field, f"{runs} runs, above the cap of {MAX_RUNS}")
    return runs


def check_experiment_steps(field: str, runs: int, total: int) -> int:
    """Refuse an experiment of more than :data:`MAX_EXPERIMENT_STEPS` control steps.

    Args:
        field: Field named in the error.
        runs: Number of runs.
        total: Control steps of all runs together.

    """
    if total > MAX_EXPERIMENT_STEPS:
        _refuse(field, f"{runs} runs of {total:.3g} control steps in all, above the cap of "
                       f"{MAX_EXPERIMENT_STEPS:.3g} (about "
                       f"{MAX_EXPERIMENT_STEPS * 2e-4 / 3600:.0f} h at 0.2 ms per step)")
    return total
