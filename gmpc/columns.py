"""The one column schema of every output: names, units and meanings.

``steps.csv`` and :meth:`gmpc.record.RunRecord.to_frame` (one row per control step of one
run), ``summary.json`` (:meth:`gmpc.record.RunRecord.summary`), an experiment's
``steps.parquet`` / ``runs.parquet`` (:mod:`analysis.tables`) and the Markdown tables all
take their column names from here, so a quantity has one name everywhere: the wall time
of the whole controller call is ``controller_time_s`` per step and
``controller_time_{median,p95,max}_s`` per run; the time the solver itself reports is
``solver_time_s``. Parquet files carry :func:`parquet_metadata` (schema version, units,
package versions) under the key ``b"gmpc"``.

Units are SI: m, rad, s, m/s, rad/s; ``"-"`` for a count, flag, label or ratio.

>>> STEP["controller_time_s"].unit
's'
>>> "controller_time_median_s" in SUMMARY and "solve_time_median_s" not in SUMMARY
True
"""

from __future__ import annotations

import json
import platform
from dataclasses import dataclass
from importlib import metadata

__all__ = [
    "SCHEMA_VERSION", "Column", "STEP", "SUMMARY", "DESCRIPTORS", "RUN_METRICS",
    "STEP_CONSTRAINT", "SUMMARY_CONSTRAINT", "SUMMARY_FILE", "RENAMED", "units",
    "parquet_metadata", "schema_table",
]

#: Version of the column schema; bumped when a name or unit changes. 2: the per-step
#: controller wall time is ``controller_time_s`` everywhere (it was ``solve_time_s`` in
#: ``steps.csv`` / ``summary.json`` before).
SCHEMA_VERSION = 2

#: Old name -> current name, applied when an older ``steps.csv`` is read back.
RENAMED = {"solve_time_s": "controller_time_s"}


@dataclass(frozen=True)
class Column:
    """One output column.

    Attributes:
        unit: SI unit (``"-"``: dimensionless, a count, a flag or a label).
        description: What the column holds.
        filled: Which runs fill it (the others leave it out, or hold the stated
            placeholder).

    """

    unit: str
    description: str
    filled: str = "every run"


#: Who fills the columns of declared constraints.
_CONSTRAINED = "runs with declared constraints (absent otherwise; NaN in the experiment tables)"
_OBSTACLES = "runs with obstacles (absent otherwise; NaN in the experiment tables)"
_MPC = "MPC runs ('-' or empty for a feedback law)"


def _cols(*rows: tuple[str, ...]) -> dict[str, Column]:
    return {row[0]: Column(*row[1:]) for row in rows}


#: Per-step columns of ``steps.csv`` / :meth:`~gmpc.record.RunRecord.to_frame`, in order.
STEP = _cols(
    ("k", "-", "control step index 0 .. T-1"),
    ("t", "s", "time of the step"),
    ("x", "m", "measured position x before the control of step k"),
    ("y", "m", "measured position y"),
    ("theta", "rad", "measured heading"),
    ("x_ref", "m", "reference position x"),
    ("y_ref", "m", "reference position y"),
    ("theta_ref", "rad", "reference heading"),
    ("mu", "m/s", "applied forward speed (after saturation)"),
    ("omega", "rad/s", "applied yaw rate (after saturation)"),
    ("mu_cmd", "m/s", "controller output forward speed (before saturation)"),
    ("omega_cmd", "rad/s", "controller output yaw rate"),
    ("mu_ref", "m/s", "reference feed-forward forward speed"),
    ("omega_ref", "rad/s", "reference feed-forward yaw rate"),
    ("e_p", "m", "position error |p - p_ref|"),
    ("e_R", "rad", "heading error |Log(R_ref^T R)|"),
    ("status", "-", "shared solver status (optimal, optimal_inaccurate, infeasible, ...)"),
    ("fallback", "-", "fallback used on a failed step ('' if none)"),
    ("saturated", "-", "the command was clipped to the robot's limits (bool)"),
    ("controller_time_s", "s", "wall time of the whole controller call"),
    ("solver_time_s", "s", "time the solver itself reports (NaN where it reports none)",
     "every run; NaN for a feedback law and a solver that reports no time"),
    ("iterations", "-", "solver iterations (-1 where unknown)",
     "every run; -1 for a feedback law and a solver that reports none"),
    ("kkt_residual", "-", "scaled KKT residual of the step's solve; above the tolerance "
     "(solver_options.kkt_tol, default 1e-6) an optimal solve is optimal_inaccurate",
     "every run; NaN for a feedback law and a backend that does not compute it"),
)

#: Per-step columns added when constraints are declared (``clearance_j`` per obstacle j).
STEP_CONSTRAINT = _cols(
    ("clearance_j", "m", "distance to obstacle j minus its radius and margin (< 0: collision)",
     "runs with obstacles: one column per obstacle j = 0, 1, ..."),
    ("clearance", "m", "minimum over the obstacles", _OBSTACLES),
    ("violation", "-", "largest violation of a declared constraint, in its own unit",
     _CONSTRAINED),
    ("rate_limit_active", "-", "an input rate limit is active (bool)", _CONSTRAINED),
    ("slack", "-", "largest slack of a soft constraint, in its own unit", _CONSTRAINED),
)

#: Keys of ``summary.json`` / :meth:`~gmpc.record.RunRecord.summary` (with
#: :data:`SUMMARY_CONSTRAINT` when constraints are declared; ``summary.json`` also holds
#: ``spec``, ``controller`` and ``schema_version``).
SUMMARY = _cols(
    ("e_p_rmse", "m", "RMS position error over the run"),
    ("e_p_ss", "m", "mean position error over the last 2 s"),
    ("e_p_max", "m", "largest position error"),
    ("e_R_rmse", "rad", "RMS heading error"),
    ("e_R_ss", "rad", "mean heading error over the last 2 s"),
    ("e_R_max", "rad", "largest heading error"),
    ("controller_time_median_s", "s", "median controller wall time per step"),
    ("controller_time_p95_s", "s", "95th percentile of the controller wall time"),
    ("controller_time_max_s", "s", "largest controller wall time"),
    ("failures", "-", "steps that fell back (solver failed)", "every run (0 for a feedback law)"),
    ("inaccurate", "-", "steps applied with status optimal_inaccurate"),
    ("fallbacks", "-", "fallback name -> count",
     "summary.json of every run (a table; {} without fallbacks); not in the experiment tables"),
    ("saturation_fraction", "-", "fraction of steps whose command was clipped (0..1)"),
    ("build_time_s", "s", "time to build the controller", "every run (0 for a reused one)"),
    ("steps", "-", "number of control steps T"),
)

#: Keys added to :data:`SUMMARY` when constraints are declared.
SUMMARY_CONSTRAINT = _cols(
    ("clearance_min", "m", "smallest clearance over obstacles and steps", _OBSTACLES),
    ("clearance_min_per_obstacle", "m", "smallest clearance per obstacle",
     "summary.json of runs with obstacles (a list, one per obstacle)"),
    ("collision_steps", "-", "steps with a clearance < 0", _OBSTACLES),
    ("stall_steps", "-", "steps stalled in front of a keep-out (robot not keeping up with "
                         "the reference beside it)", _OBSTACLES),
    ("constraint_violation_max", "-", "largest constraint violation", _CONSTRAINED),
    ("constraint_violation_count", "-", "steps violating a constraint by more than 1e-6",
     _CONSTRAINED),
    ("slack_max", "-", "largest slack used", _CONSTRAINED),
    ("rate_limit_active_fraction", "-", "fraction of steps with an active rate limit",
     _CONSTRAINED),
    ("rate_limit_violation_max", "1/s", "largest rate-limit violation (input unit per s)",
     "summary.json of runs with a declared rate limit"),
    ("contact_steps", "-", "MuJoCo: steps with a contact with an obstacle",
     "summary.json of MuJoCo runs with obstacles"),
)

#: Keys of ``summary.json`` besides :data:`SUMMARY` and :data:`SUMMARY_CONSTRAINT`.
SUMMARY_FILE = _cols(
    ("spec", "-", "the resolved controller spec (a table; null for a feedback law)"),
    ("controller", "-", "controller name (formulation/scheme, or the feedback law)"),
    ("schema_version", "-", "version of this column schema (SCHEMA_VERSION)"),
)

#: Columns naming what a run is: the first columns of the experiment tables.
DESCRIPTORS = _cols(
    ("run_id", "-", "run identifier (the folder runs/<run_id>)"),
    ("experiment", "-", "experiment name"),
    ("label", "-", "controller label (with axis=value for a swept variant)"),
    ("variant", "-", "variant index of a sweep"),
    ("controller", "-", "controller name"), ("formulation", "-", "MPC formulation"),
    ("scheme", "-", "linearization scheme", _MPC),
    ("integrator", "-", "integrator", _MPC),
    ("horizon", "-", "prediction horizon N", _MPC), ("dt", "s", "control period"),
    ("backend", "-", "cvxpy or casadi", _MPC), ("solver", "-", "solver name", _MPC),
    ("robot", "-", "robot name"), ("plant", "-", "kinematic or mujoco"),
    ("reference", "-", "reference kind (circle, butterfly, pose_regulation, file, or a "
                       "Python reference's name)"),
    ("seed", "-", "seed of the start sample and the plant noise (a start set: its index)"),
)

#: Per-run metrics of ``runs.parquet`` besides the :data:`SUMMARY` keys they share.
RUN_METRICS = _cols(
    ("duration_s", "s", "run length T dt"),
    ("t_conv_e_p_s", "s", "time after which e_p stays below the threshold (NaN: never)",
     "runs that converge (NaN otherwise)"),
    ("t_conv_e_R_s", "s", "same for e_R", "runs that converge (NaN otherwise)"),
    ("e_p_decay_rate", "1/s", "fitted exponential decay rate of e_p",
     "every run; NaN when too few samples from 5 s on are above 1e-10 m"),
    ("effort_mu", "m^2/s", "sum of mu^2 dt"),
    ("effort_omega", "rad^2/s", "sum of omega^2 dt"),
    ("tv_mu", "m/s", "total variation of the applied mu"),
    ("tv_omega", "rad/s", "total variation of the applied omega"),
    ("status", "-", "ok or error", "every run; a failed run has NaN metrics and steps 0"),
    ("error", "-", "one-line error of a failed run", "failed runs ('' otherwise)"),
)


def units() -> dict[str, str]:
    """Column name -> unit over every table of the schema."""
    out: dict[str, str] = {}
    for table in (DESCRIPTORS, STEP, STEP_CONSTRAINT, SUMMARY, SUMMARY_CONSTRAINT,
                  RUN_METRICS):
        out.update({name: col.unit for name, col in table.items()})
    return out


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for pkg in ("gmpc", "numpy", "pandas", "casadi", "cvxpy", "mujoco", "pyarrow"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            continue
    return out


def parquet_metadata(columns: list[str] | None = None) -> dict[bytes, bytes]:
    """Key-value metadata for a parquet file: ``{b"gmpc": JSON}``.

    The JSON holds ``schema_version``, ``units`` (of ``columns``, or of every known column;
    a sweep axis or per-obstacle column not in the schema is left out) and ``versions``
    (Python and the main packages).
    """
    known = units()
    if columns is not None:
        known = {c: known[c] for c in columns if c in known}
    doc = {"schema_version": SCHEMA_VERSION, "units": known, "versions": _versions()}
    return {b"gmpc": json.dumps(doc, sort_keys=True).encode()}


def schema_table(table: dict[str, Column]) -> str:
    """An reStructuredText list-table of ``table`` (for the docs' schema page)."""
    lines = [".. list-table::", "   :header-rows: 1", "   :widths: 25 10 65", "",
             "   * - column", "     - unit", "     - meaning"]
    for name, col in table.items():
        text = col.description.replace("\\", "\\\\").replace("|", "\\|").replace("*", "\\*")
        lines += [f"   * - ``{name}``", f"     - {col.unit}", f"     - {text}"]
    return "\n".join(lines) + "\n"
