"""The result schema as one document: every column of every output table and file.

Built from the definitions the tables are made from — :mod:`gmpc.columns` (names, units,
meanings, which runs fill a column) and the column lists of :mod:`analysis.tables` — so
the page cannot drift from the code. Five outputs:

* ``steps.csv`` of a run folder (``gmpc run --out DIR`` and an experiment's
  ``runs/<run_id>/``): one row per control step;
* ``summary.json`` of a run folder: the run's metrics and what made it;
* an experiment's ``steps.parquet`` and ``runs.parquet``: the descriptors of each run,
  one column per sweep axis, then the per-step columns or the per-run metrics;
* an experiment's ``summary.csv``: one row per group of runs, ``<metric>_mean`` and
  ``<metric>_std`` of every metric.

:func:`schema_rst` is the docs page ``docs/result_schema.rst`` (a test compares the two;
regenerate with ``python -m analysis.result_schema > docs/result_schema.rst``);
:func:`schema_text` is what ``gmpc list columns`` prints.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

from analysis.tables import METRIC_COLUMNS
from gmpc import columns
from gmpc.columns import Column

__all__ = ["Row", "Section", "sections", "schema_rst", "schema_text", "main"]

_AXIS = Column("as set", "one column per sweep axis, named by its dotted path "
                         "(reference.mu, start.pose.1, Q.0, ...; a joint axis by its name, "
                         "values a/b); an axis that is a descriptor (horizon, dt, ...) fills "
                         "that column instead", "runs of a sweep")


@dataclass(frozen=True)
class Row:
    """One column (or file key) of an output.

    Attributes:
        name: Column name.
        unit: SI unit (``-``: a count, flag, label or ratio).
        meaning: What it holds.
        filled: Which runs (or groups) fill it.

    """

    name: str
    unit: str
    meaning: str
    filled: str


@dataclass(frozen=True)
class Section:
    """One output file and its columns, in order."""

    title: str
    intro: str
    rows: tuple[Row, ...]


def _rows(table: dict[str, Column]) -> list[Row]:
    return [Row(n, c.unit, c.description, c.filled) for n, c in table.items()]


def _metric(name: str) -> Column:
    """The definition of a per-run metric (a summary key or a run-table metric)."""
    for table in (columns.RUN_METRICS, columns.SUMMARY, columns.SUMMARY_CONSTRAINT):
        if name in table:
            return table[name]
    raise KeyError(f"metric {name!r} has no definition in gmpc.columns")


def sections() -> list[Section]:
    """Every output and its columns, from the schema definitions."""
    descriptors = _rows(columns.DESCRIPTORS)
    axis = Row("<axis>", _AXIS.unit, _AXIS.description, _AXIS.filled)
    metrics = []
    for m in METRIC_COLUMNS:
        c = _metric(m)
        filled = c.filled
        if m in columns.SUMMARY_CONSTRAINT:
            filled = filled.replace("(absent otherwise; ", "(")
        metrics.append(Row(m, c.unit, c.description,
                           filled + ("" if m == "steps" else "; NaN for a failed run")))
    stats = []
    for m in METRIC_COLUMNS:
        c = _metric(m)
        stats.append(Row(f"{m}_mean", c.unit, f"mean over the group's successful runs of: "
                         f"{c.description}", "every group (NaN without a value)"))
        stats.append(Row(f"{m}_std", c.unit, f"sample standard deviation (ddof 1) of: "
                         f"{c.description}", "groups with two or more values (NaN "
                                             "otherwise)"))
        if m.startswith("t_conv"):
            stats.append(Row(f"{m}_n", "-", f"runs of the group that converged ({m} "
                             "not NaN)", "every group"))
    status = [Row(n, c.unit, c.description, c.filled) for n, c in columns.RUN_METRICS.items()
              if n in ("status", "error")]
    constant = [Row(r.name, r.unit, r.meaning, "groups in which it is constant (it is left "
                    "out otherwise)") for r in descriptors if r.name not in ("run_id", "seed")]
    return [
        Section("steps.csv (a run folder)",
                "One row per control step of one run: ``gmpc run --out DIR`` and each "
                "``runs/<run_id>/`` of an experiment (17 significant digits).",
                tuple(_rows(columns.STEP) + _rows(columns.STEP_CONSTRAINT))),
        Section("summary.json (a run folder)",
                "One table per run: its metrics (``ss`` = mean over the last 2 s) and what "
                "made it.",
                tuple(_rows(columns.SUMMARY) + _rows(columns.SUMMARY_CONSTRAINT)
                      + _rows(columns.SUMMARY_FILE))),
        Section("steps.parquet (an experiment)",
                "One row per control step of every successful run of an experiment: the "
                "descriptors of the run, its sweep axes, then the columns of steps.csv.",
                tuple(descriptors + [axis] + _rows(columns.STEP)
                      + _rows(columns.STEP_CONSTRAINT))),
        Section("runs.parquet (an experiment)",
                "One row per run of an experiment (failed runs included): the descriptors, "
                "the sweep axes, the status, then the per-run metrics.",
                tuple(descriptors + [axis] + status + metrics)),
        Section("summary.csv (an experiment)",
                "One row per group of runs (``[report] group_by``, default ``label``: the "
                "seeds of one controller variant); failed runs are counted and left out of "
                "the statistics.",
                tuple([Row("<group_by>", "-", "the grouping columns, in order", "every "
                           "group")] + constant
                      + [Row(axis.name, axis.unit, axis.meaning, "groups in which it is "
                             "constant")]
                      + [Row("n_runs", "-", "runs in the group", "every group"),
                         Row("n_errors", "-", "failed runs in the group", "every group")]
                      + stats)),
    ]


def _esc(text: str) -> str:
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("*", "\\*")


def schema_rst() -> str:
    """The docs page: one list-table (column, unit, meaning, filled by) per output."""
    title = "Result schema: every column and key"
    lines = [
        ".. This page is generated by analysis.result_schema from gmpc.columns and",
        "   analysis.tables; do not edit it by hand: python -m analysis.result_schema",
        "   > docs/result_schema.rst (a test checks that it is current).",
        "",
        title, "=" * len(title), "",
        "Every output of a run or an experiment, every column, in order, with its unit, "
        "its meaning and which runs fill it. Units are SI; ``-`` marks counts, flags, "
        f"labels and ratios. Column schema version {columns.SCHEMA_VERSION}. The same text "
        "is printed by ``gmpc list columns``.", "",
    ]
    for sec in sections():
        lines += [sec.title, "-" * len(sec.title), "", sec.intro, "",
                  ".. list-table::", "   :header-rows: 1", "   :widths: 22 8 45 25", "",
                  "   * - column", "     - unit", "     - meaning", "     - filled by"]
        for r in sec.rows:
            lines += [f"   * - ``{r.name}``", f"     - {_esc(r.unit)}",
                      f"     - {_esc(r.meaning)}", f"     - {_esc(r.filled)}"]
        lines.append("")
    return "\n".join(lines)


def schema_text() -> str:
    """The schema as plain text (``gmpc list columns``): per output, one line per column."""
    lines = [f"Result schema (version {columns.SCHEMA_VERSION}); units SI, '-' = count, "
             "flag, label or ratio.", ""]
    for sec in sections():
        lines += [f"{sec.title}: {sec.intro.replace('``', '')}"]
        width = max(len(r.name) for r in sec.rows)
        for r in sec.rows:
            lines.append(f"  {r.name:{width}s}  [{r.unit}]  {r.meaning}  (filled: {r.filled})")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Print the docs page (``--text``: the plain text)."""
    args = sys.argv[1:] if argv is None else argv
    sys.stdout.write(schema_text() if "--text" in args else schema_rst())
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
