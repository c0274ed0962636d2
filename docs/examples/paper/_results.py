"""Experiment results for the paper pages: stored once, reused by every docs build.

The pages of this gallery do not re-execute an experiment per build. :func:`results` runs
it into a results folder with :func:`analysis.experiment.run_experiment`, which reuses
every stored run whose task hash is unchanged. That hash includes the code fingerprint
of the run's formulation, backend, controller, loop and plant
(:func:`analysis.experiment.code_fingerprint`), so a rebuild executes only the runs whose
code or settings changed, and a page never shows a run made by other code.

Which results a page shows:

* the **full experiment** when it is stored in ``RESULTS/NAME`` (``RESULTS`` is
  ``docs/_build/experiments``, or the folder named by the environment variable
  ``GMPC_DOCS_RESULTS``): written there by ``gmpc experiment NAME --out RESULTS/NAME``, or
  by a build with ``GMPC_DOCS_FULL=1``, which runs every full experiment once. The pages'
  tables and figures then come from those outputs, and the folder stays a complete
  experiment output (tables, figures, report);
* otherwise the experiment's ``[quick]`` form (fewer seeds, a shorter reference), run once
  into ``RESULTS/NAME.quick`` by the first build: this is what a fresh clone shows.

Files starting with ``_`` are not executed as gallery examples (``ignore_pattern`` in
``docs/conf.py``); sphinx-gallery puts this folder on ``sys.path`` while a page runs.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from analysis.experiment import Experiment, ExperimentResult, load_experiment, run_experiment

#: Parent of the results folders (``GMPC_DOCS_RESULTS`` overrides it).
RESULTS = Path(os.environ.get("GMPC_DOCS_RESULTS")
               or Path(__file__).resolve().parents[2] / "_build" / "experiments")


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
        return run_experiment(exp, full, plant=plant, progress=False, figures=True)
    return run_experiment(exp, RESULTS / f"{name}.quick", plant=plant, quick=True,
                          overrides=quick_overrides, progress=False, figures=False)
