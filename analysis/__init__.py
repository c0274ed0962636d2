"""analysis — run records to metrics, tidy pandas tables, comparison plots and reports.

* :mod:`analysis.metrics` — tracking metrics (``e_p``, ``e_R``, RMSE, steady state, max,
  convergence time, control effort, total variation);
* :mod:`analysis.tables` — per-step and per-run tables, group summaries (CSV, Markdown);
* :mod:`analysis.plots` — paths, errors, inputs, controller-time and ablation plots;
* :mod:`analysis.experiment` — the paper's experiments as TOML files
  (``experiments/*.toml``): expansion into runs, execution, report;
* :mod:`analysis.sweep` — grids over spec fields; :mod:`analysis.executors` — in
  process, process pool or Dask; :mod:`analysis.cli` — ``gmpc experiment`` / ``gmpc sweep``.

Only :mod:`analysis.metrics` is imported here (``gmpc.record`` uses it); import the other
modules explicitly.
"""

from analysis import metrics as metrics

__all__ = ["metrics"]
