"""analysis — run records to metrics, tidy pandas tables, comparison plots and reports.

:mod:`analysis.metrics` holds the tracking metrics (``e_p``, ``e_R``, RMSE, steady
state, max). Tables, plots and experiment reports build on it.
"""

from analysis import metrics as metrics

__all__ = ["metrics"]
