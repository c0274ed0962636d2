"""Experiments as declarative TOML files — one import for the three modules behind them.

* :mod:`analysis.schema` — the file format, validated entirely at load, expanded into
  one :class:`~analysis.schema.RunTask` per (controller variant, seed);
* :mod:`analysis.runner` — controllers and plants built, tasks executed on an executor,
  tables, figures and the report with its claims checked;
* :mod:`analysis.store` — one folder per run, written whole or not at all, and the
  output folder's lock.

This module re-exports their public names (``from analysis.experiment import
run_experiment``); each is documented once, in the module that defines it.
"""

from __future__ import annotations

from analysis.runner import REUSABLE_SOLVERS as REUSABLE_SOLVERS
from analysis.runner import ExperimentResult as ExperimentResult
from analysis.runner import execute as execute
from analysis.runner import run_experiment as run_experiment
from analysis.schema import EXPERIMENTS_DIR as EXPERIMENTS_DIR
from analysis.schema import Experiment as Experiment
from analysis.schema import ReportConfig as ReportConfig
from analysis.schema import RunTask as RunTask
from analysis.schema import Variant as Variant
from analysis.schema import build_reference as build_reference
from analysis.schema import code_fingerprint as code_fingerprint
from analysis.schema import evaluate_claims as evaluate_claims
from analysis.schema import list_experiments as list_experiments
from analysis.schema import load_experiment as load_experiment
from analysis.schema import study_runner as study_runner
from analysis.store import LOCK_FILE as LOCK_FILE
