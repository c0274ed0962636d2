"""The experiment store: one folder per run, written whole or not at all, and the lock.

Each finished task lives in ``OUT/runs/<task hash>/`` (a :class:`~gmpc.record.RunRecord`
folder, or the ``error.json`` of a failed run), written through :mod:`gmpc.fsio` (a
temporary sibling renamed into place, with a manifest that reload checks). A task counts
as finished only when its folder reloads and was made by the same code
(:func:`analysis.schema.code_fingerprint`). The folder's lock (:func:`gmpc.fsio.lock_path`,
the hidden sibling ``.<OUT>.gmpc.lock``, the same file ``gmpc run`` takes) keeps a second
process off it. :func:`check_experiment_out` refuses an output folder whose content an
experiment would replace although gmpc did not write it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from analysis.schema import RunTask
from analysis.tables import (
    RunFailure,
    read_record,
)
from gmpc.errors import ValidationError
from gmpc.fsio import LOCK_SUFFIX, TornFolderError, dumps, foreign_entries, verify_manifest
from gmpc.record import RunRecord

__all__ = ["LOCK_FILE", "PUBLISHED", "check_experiment_out", "finished", "store", "load",
           "clean_for_parquet"]

#: Suffix of an output folder's lock file (:func:`gmpc.fsio.lock_path`: ``.<OUT>.gmpc.lock``
#: beside ``OUT``, for every writer).
LOCK_FILE = LOCK_SUFFIX

#: Entries an experiment publishes into its folder (each replaced whole when republished).
PUBLISHED = ("runs.parquet", "steps.parquet", "runs.csv", "steps.csv", "summary.csv",
             "summary.md", "experiment.json", "figures", "report.md")


def check_experiment_out(out: Path, field: str = "--out", *, force: bool = False) -> None:
    """Refuse an output folder an experiment would overwrite although gmpc did not write it.

    Passes: a missing or empty folder, an experiment's folder (its ``runs/``, or tables
    listed in its manifest), or any folder with ``force``. Refused: a ``gmpc run`` folder
    (the experiment's tables would be mixed into a run's files), and a folder holding an
    entry the experiment publishes (:data:`PUBLISHED`: ``figures/``, ``report.md``, ...)
    that no gmpc write listed. Other files of the folder are never touched.

    Raises:
        ValidationError: Naming ``field``, the entries and ``--force``.

    """
    if force or not out.is_dir() or (out / "runs").is_dir():
        return
    if (out / "steps.csv").is_file() and (out / "meta.json").is_file():
        raise ValidationError(field, f"{str(out)!r} is a gmpc run folder, not an experiment's; "
                                     "choose another folder, or pass --force to write the "
                                     "experiment into it")
    foreign = set(foreign_entries(out))
    clash = [n for n in PUBLISHED if (out / n).exists() and (
        n in foreign or any(f.startswith(f"{n}/") for f in foreign))]
    if clash:
        raise ValidationError(field, f"{str(out)!r} holds {', '.join(clash)}, which gmpc did "
                                     "not write and the experiment would replace; choose "
                                     "another folder, or pass --force to replace them")


def finished(folder: Path, task: RunTask) -> bool:
    """Whether ``folder`` holds a complete run of ``task`` made by the same code."""
    try:
        stored = json.loads((folder / "task.json").read_text())
        if stored.get("hash") != task.hash or not (folder / "steps.csv").is_file():
            return False
        verify_manifest(folder, what="run folder")  # a torn folder is redone
    except (OSError, ValueError, TornFolderError):
        return False
    return True


def store(folder: Path, task: RunTask, item: RunRecord | RunFailure) -> None:
    """Write a run folder as a whole (a temporary sibling renamed into place)."""
    # force: runs/ is the experiment's own (locked) folder; a stale entry is gmpc's
    item.save(folder, extra={"task.json": dumps({"hash": task.hash, "task": task.to_dict(),
                                                 "code": task.code})}, force=True)


def load(folder: Path) -> RunRecord | RunFailure:
    """The run (or the failure record) stored in ``folder``."""
    if (folder / "steps.csv").is_file():
        return read_record(folder)
    return RunFailure.load(folder)


def clean_for_parquet(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with object columns made parquet-safe (mixed values as strings)."""
    df = df.copy()
    for col in df.columns:
        if df[col].dtype == object:
            vals = df[col].dropna()
            if len(vals) and not all(isinstance(v, str) for v in vals):
                if all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(
                        v, bool) for v in vals):
                    df[col] = pd.to_numeric(df[col])
                else:
                    df[col] = df[col].map(lambda v: "-" if v is None else str(v))
    return df
