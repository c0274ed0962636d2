"""The experiment store: one folder per run, written whole or not at all, and the lock.

Each finished task lives in ``OUT/runs/<task hash>/`` (a :class:`~gmpc.record.RunRecord`
folder, or the ``error.json`` of a failed run), written through :mod:`gmpc.fsio` (a
temporary sibling renamed into place, with a manifest that reload checks). A task counts
as finished only when its folder reloads and was made by the same code
(:func:`analysis.schema.code_fingerprint`). :data:`LOCK_FILE` in ``OUT`` keeps a second
process off the same output folder.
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
from gmpc.fsio import TornFolderError, dumps, verify_manifest
from gmpc.record import RunRecord

__all__ = ["LOCK_FILE", "finished", "store", "load", "clean_for_parquet"]

#: Lock file of an output folder (:class:`gmpc.fsio.OutputLock`): one process at a time.
LOCK_FILE = ".gmpc.lock"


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
    item.save(folder, extra={"task.json": dumps({"hash": task.hash, "task": task.to_dict(),
                                                 "code": task.code})})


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
