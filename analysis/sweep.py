"""Sweeps: an experiment's controllers over a grid of experiment keys, times the seeds.

A grid maps an *axis* to its values; the runs are the cartesian product of the axes
(times the seeds). An axis is a :class:`~gmpc.spec.Spec` field (``horizon``,
``integrator``, ``Q``, ...) or any key of the experiment by its dotted path, lists by
index as in Hydra's override grammar (:mod:`analysis.paths`): ``reference.mu``,
``reference.omega``, ``start.pose.1`` (``start.pose[1]`` reads the same),
``start.x.uniform.1``, ``plant.kinematic.delay``, or a path into every MPC spec such as
``Q.0`` or ``constraints.2.radius``. An unknown path is refused with the valid ones and
the nearest. The values are given

* as a list: ``horizon = [5, 10, 20]`` (TOML) or ``--grid horizon=5,10,20`` (CLI);
* as a range, stop included: ``{range = [5, 20, 5]}`` or ``horizon=5:20:5``;
* evenly spaced: ``{linspace = [0.1, 1.0, 4]}`` or ``dt=linspace(0.01,0.04,4)``;

or a *joint* axis of any name whose values are tables of spec fields set together, e.g.
backend and solver (a solver belongs to its backend):
``backend_solver = [{backend = "casadi", solver = "daqp"}, {backend = "cvxpy", solver =
"clarabel"}]`` or ``--grid backend/solver=casadi/daqp,cvxpy/clarabel``.

:func:`sweep_experiment` turns a base experiment (its reference, robot, plant, start
distribution and seeds) into a sweep; :func:`run_sweep` runs it like any experiment
(``gmpc sweep``). Every axis is a column of ``runs.parquet``, ``steps.parquet`` and the
summary, and the default ablation figure's panels. The grid itself (axes, ranges,
parsing) is :mod:`analysis.grid`, re-exported here.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import problems
from analysis.grid import (
    SPEC_FIELDS,
    axis_values,
    display_value,
    expand_grid,
    number,
    parse_assignment,
    parse_grid,
    parse_values,
)
from analysis.paths import is_spec_path, normalize
from analysis.runner import ExperimentResult, run_experiment
from analysis.schema import Experiment, load_experiment
from gmpc.errors import ValidationError

__all__ = ["sweep_experiment", "run_sweep", "SPEC_FIELDS", "axis_values", "expand_grid",
           "parse_values", "parse_grid", "parse_assignment", "number", "display_value"]

# ---------------------------------------------------------------------- experiments
def sweep_experiment(base: Experiment | str | Path, grid: Mapping[str, Any], *,
                     fixed: Mapping[str, Any] | None = None,
                     seeds: int | Sequence[int] | None = None,
                     controllers: Sequence[str] | None = None,
                     name: str | None = None) -> Experiment:
    """A sweep over ``grid`` built on a base experiment.

    Args:
        base: Experiment (or its name / TOML path): reference, robot, plant, start
            distribution, seeds and controllers.
        grid: Axis -> values (replaces the base's sweep).
        fixed: Keys set on the sweep by dotted path (:meth:`Experiment.with_settings`:
            spec fields on every swept controller, experiment paths once).
        seeds: Override of the base's seeds (a count or a list).
        controllers: Labels of the base controllers to sweep (default: every MPC one).
        name: Experiment name (default ``<base>-sweep``).

    Returns:
        The sweep :class:`~analysis.experiment.Experiment`; its report draws an ablation
        figure over the grid axes.

    Raises:
        ValidationError: No controller to sweep (feedback laws only when every axis is
            a path into the experiment's tables and they are named in ``controllers``),
            unknown labels, bad grid or unknown path.

    """
    exp = base if isinstance(base, Experiment) else load_experiment(base)
    data = exp.to_dict()
    entries = data["controllers"]
    if controllers:
        labels = [c["label"] for c in entries]
        for lab in controllers:
            if lab not in labels:
                close = difflib.get_close_matches(lab, labels, n=1)
                hint = f" Did you mean {close[0]!r}?" if close else ""
                raise ValidationError("controllers", f"no controller labelled {lab!r}; "
                                                     f"valid: {', '.join(labels)}.{hint}")
        entries = [c for c in entries if c["label"] in controllers]

    grid = {normalize(a, f"--grid {a}"): axis_values(a, v) for a, v in grid.items()}
    own_tables = all(not is_spec_path(k) for a, v in grid.items() for k in (
        list(v[0]) if v and isinstance(v[0], Mapping) else [a]))
    entries = [dict(c) for c in entries if c["controller"] in problems.FORMULATIONS
               or (controllers and own_tables)]
    if not entries:
        raise ValidationError("controllers", "no MPC controller to sweep (feedback laws "
                                             "have no spec)")
    for c in entries:
        c.pop("sweep", None)
    data.update(name=name or f"{exp.name}-sweep", controllers=entries, sweep=dict(grid),
                title=f"{exp.title}: sweep over {', '.join(grid) or 'nothing'}")
    if seeds is not None:
        data["seeds"] = seeds
    report = dict(data.get("report", {}))
    report.update(ablation_axes=list(grid) or ["label"], claims=[],
                  figures=["errors", "controller_time", "ablation"])
    data["report"] = report
    data["quick"] = {k: v for k, v in data.get("quick", {}).items()
                     if k not in ("controllers", "sweep", "report")}
    out = Experiment.from_dict(data, source=f"sweep of {exp.source or exp.name}")
    return out.with_settings(fixed) if fixed else out


def run_sweep(base: Experiment | str | Path, grid: Mapping[str, Any], out: str | Path, *,
              fixed: Mapping[str, Any] | None = None,
              seeds: int | Sequence[int] | None = None,
              controllers: Sequence[str] | None = None, **run_kwargs: Any) -> ExperimentResult:
    """Build :func:`sweep_experiment` and run it.

    ``run_kwargs`` go to :func:`~analysis.experiment.run_experiment` (plant, executor,
    workers, scheduler, quick, resume, progress, figures).
    """
    exp = sweep_experiment(base, grid, fixed=fixed, seeds=seeds, controllers=controllers)
    return run_experiment(exp, out, **run_kwargs)
