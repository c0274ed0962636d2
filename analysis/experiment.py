"""Experiments as declarative TOML files — one import for the three modules behind them.

* :mod:`analysis.schema` — the file format, validated entirely at load, expanded into
  one :class:`~analysis.schema.RunTask` per (controller variant, seed);
* :mod:`analysis.runner` — controllers and plants built, tasks executed on an executor,
  tables, figures and the report with its claims checked;
* :mod:`analysis.store` — one folder per run, written whole or not at all, and the
  output folder's lock.

This module re-exports their public names (``from analysis.experiment import
run_experiment``).
"""

from __future__ import annotations

from analysis.runner import REUSABLE_SOLVERS, ExperimentResult, execute, run_experiment
from analysis.schema import (
    EXPERIMENTS_DIR,
    Experiment,
    ReportConfig,
    RunTask,
    Variant,
    build_reference,
    code_fingerprint,
    evaluate_claims,
    list_experiments,
    load_experiment,
    study_runner,
)
from analysis.store import LOCK_FILE

__all__ = [
    "EXPERIMENTS_DIR",
    "LOCK_FILE",
    "REUSABLE_SOLVERS",
    "Experiment",
    "ReportConfig",
    "Variant",
    "RunTask",
    "ExperimentResult",
    "list_experiments",
    "load_experiment",
    "build_reference",
    "execute",
    "run_experiment",
    "evaluate_claims",
    "code_fingerprint",
    "study_runner",
]
