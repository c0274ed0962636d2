"""analysis — run records to tidy pandas tables, comparison plots and reports.

The tracking metrics themselves (``e_p``, ``e_R``, RMSE, steady state, ...) live in the
base layer, :mod:`gmpc.metrics`, so that run records and batches can compute them; this
package builds on them:

* :mod:`analysis.tables` — per-step and per-run tables, group summaries (CSV, Markdown);
* :mod:`analysis.plots` — paths, errors, inputs, controller-time, ablation and
  predicted-horizon plots, of experiments or of any run folders (``gmpc plot``);
* :mod:`analysis.animate` — animations of a run (``gmpc animate``, GIF or MP4);
* :mod:`analysis.style` — figure sizes, fonts and colours, in one place;
* :mod:`analysis.experiment` — the paper's experiments as TOML files
  (``experiments/*.toml``): expansion into runs, execution, report;
* :mod:`analysis.sweep` — grids over any experiment key by its dotted path
  (:mod:`analysis.paths`); :mod:`analysis.reference_sources` — generated, file and Python
  references with their content hashes; :mod:`analysis.executors` — in process, process
  pool or Dask; :mod:`analysis.cli` — ``gmpc experiment`` / ``gmpc sweep`` / ``gmpc plot``
  / ``gmpc animate``;
* :mod:`analysis.result_schema` — every output column and key, the docs page and
  ``gmpc list columns``.

Import the modules explicitly.
"""
