"""The names of the figures and animation formats, without the plotting libraries.

The command line builds its parser from these (``gmpc plot --figures``, ``gmpc animate``
suffixes) at every start; :mod:`analysis.plots` and :mod:`analysis.animate`, which import
matplotlib and pandas, re-export them.
"""

from __future__ import annotations

__all__ = ["FIGURE_KINDS", "RUN_FIGURE_KINDS", "FORMATS"]

#: Figure kinds :func:`analysis.plots.experiment_figures` knows.
FIGURE_KINDS = ("paths", "errors", "inputs", "controller_time", "ablation", "obstacles",
                "clearance")
#: Figure kinds :func:`analysis.plots.run_figures` draws (``predictions`` per run that
#: recorded them).
RUN_FIGURE_KINDS = ("paths", "errors", "inputs", "controller_time", "predictions")
#: Animation output formats by file suffix (:func:`analysis.animate.animate_run`).
FORMATS = (".gif", ".mp4")
