"""Experiment results for the paper pages: stored once, reused by every docs build.

The pages of this gallery do not re-execute an experiment per build. :func:`results` runs
it into a results folder with :func:`analysis.experiment.run_experiment`, which reuses
every stored run whose task hash is unchanged. That hash includes the code fingerprint
of the run's formulation, backend, controller, loop and plant
(:func:`analysis.experiment.code_fingerprint`), so a rebuild executes only the runs whose
code or settings changed, and a page never shows a run made by other code.

Which results a page shows:

* the **full experiment** when it is stored in ``RESULTS/NAME`` (``RESULTS`` is
  ``~/.cache/gmpc/docs-results``, see :data:`RESULTS`): written there by
  ``gmpc experiment NAME --out RESULTS/NAME``, or
  by a build with ``GMPC_DOCS_FULL=1``, which runs every full experiment once. The pages'
  tables and figures then come from those outputs, and the folder stays a complete
  experiment output (tables, figures, report);
* otherwise the experiment's ``[quick]`` form (fewer seeds, a shorter reference), run once
  into ``RESULTS/NAME.quick`` by the first build on a machine.

The store is outside the clone on purpose: another clone (a fresh ``git clone``, a
worktree) of the same code finds its runs and executes nothing; any change to the code a
run depends on changes its fingerprint, and that run is executed again. A build that finds
a folder locked by another build runs that experiment apart, without storing it.

Files starting with ``_`` are not executed as gallery examples (``ignore_pattern`` in
``docs/conf.py``); sphinx-gallery puts this folder on ``sys.path`` while a page runs.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from analysis.experiment import (
    Experiment,
    ExperimentResult,
    code_fingerprint,
    load_experiment,
    run_experiment,
)
from analysis.mismatch import run_mismatch
from analysis.tables import read_table, write_table
from gmpc.errors import ValidationError
from gmpc.fsio import LockedError

#: Parent of the results folders: ``$GMPC_DOCS_RESULTS``, else ``docs-results`` in the
#: project's cache folder (``$GMPC_CACHE``, default ``~/.cache/gmpc``, where the compiled
#: controllers are kept too), so that another clone of the same code reuses them.
RESULTS = Path(os.environ.get("GMPC_DOCS_RESULTS")
               or Path(os.environ.get("GMPC_CACHE")
                       or Path.home() / ".cache" / "gmpc") / "docs-results")


def _is_full_run(folder: Path) -> bool:
    """``folder`` holds a full (not ``--quick``) run of an experiment."""
    meta = folder / "experiment.json"
    if not meta.is_file():
        return False
    return not json.loads(meta.read_text(encoding="utf-8")).get("quick", True)


def results(experiment: str | Experiment, *, plant: str | None = None,
            quick_overrides: Mapping[str, Any] | None = None,
            tag: str = "") -> ExperimentResult:
    """The results of ``experiment`` for a page: the full run if stored, else the quick one.

    Args:
        experiment: An experiment name (``experiments/NAME.toml``) or an
            :class:`~analysis.experiment.Experiment` built by the page.
        plant: Plant kind override (``kinematic`` | ``mujoco``).
        quick_overrides: Options applied to the quick form only, after its ``[quick]``
            table (e.g. ``{"seeds": 4}``); a stored full run is shown as it is.
        tag: Suffix of the results folder, for a page that changes the experiment (adds
            controllers): the folder is ``NAME-tag``, so it never mixes with the outputs
            of the experiment file itself.

    Returns:
        The :class:`~analysis.experiment.ExperimentResult` (tables, claims, and the
        folder it was read from in ``out``).

    """
    exp = load_experiment(experiment)
    name = exp.name + (f"-{tag}" if tag else "")
    full = RESULTS / name
    if os.environ.get("GMPC_DOCS_FULL") == "1" or _is_full_run(full):
        out, options = full, {"figures": True}
    else:
        out = RESULTS / f"{name}.quick"
        options = {"quick": True, "overrides": quick_overrides, "figures": False}
    try:
        return run_experiment(exp, out, plant=plant, progress=False, **options)
    except LockedError:  # another build is writing this folder now: run apart, unstored
        print(f"{out} is in use by another process; running {name} without the store")
        with tempfile.TemporaryDirectory() as tmp:
            return run_experiment(exp, Path(tmp) / name, plant=plant, progress=False,
                                  **options)


def mismatch_study(cfg: Mapping[str, Any]) -> pd.DataFrame:
    """:func:`analysis.mismatch.run_mismatch` of ``cfg``, stored and reused by code fingerprint.

    The table is kept as ``RESULTS/mismatch-<key>`` where the key hashes the study's
    configuration and the code fingerprint of every formulation it runs, the backends and
    the plant, so a changed study or changed code runs again and an unchanged one is read.
    """
    plant = str(cfg.get("plant", "kinematic"))
    code = [code_fingerprint(f, "casadi", plant) for f in ("gmpc", "nmpc_euler", "nmpc_lie")]
    key = hashlib.sha256(json.dumps([dict(cfg), code], sort_keys=True, default=str)
                         .encode()).hexdigest()[:16]
    path = RESULTS / f"mismatch-{key}"
    try:
        return read_table(path)
    except ValidationError:  # not stored yet
        pass
    runs = run_mismatch(dict(cfg))
    RESULTS.mkdir(parents=True, exist_ok=True)
    written = write_table(runs, RESULTS / f".mismatch-{key}-{os.getpid()}")  # then renamed:
    os.replace(written, path.with_suffix(written.suffix))  # never read half-written
    return runs
