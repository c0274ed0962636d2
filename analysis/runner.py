"""The experiment runner: build controllers and plants, execute tasks, tabulate, report.

:func:`run_experiment` expands an :class:`~analysis.schema.Experiment` into its tasks, runs
the unfinished ones on an executor (:mod:`analysis.executors`; resumable: finished runs are
reloaded from :mod:`analysis.store`), then writes the tables, figures and the Markdown
report with the claims checked. :func:`execute` runs one task and is what the executors
call. Controllers are reused across runs only when their solver keeps no state between
runs (:data:`REUSABLE_SOLVERS`).
"""

from __future__ import annotations

import dataclasses
import json
import time
import traceback
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from analysis.executors import EXECUTORS, Executor, make_executor
from analysis.plan_reference import plan_outputs, planned
from analysis.plots import experiment_figures, input_limits
from analysis.report import report_markdown
from analysis.schema import (
    Experiment,
    RunTask,
    _cache,
    _reference,
    evaluate_claims,
    load_experiment,
)
from analysis.store import check_experiment_out, clean_for_parquet, finished, load, store
from analysis.tables import (
    RunFailure,
    run_table,
    step_table,
    summarize,
    summary_markdown,
    table_format,
    write_table,
)
from gmpc.controllers import make_controller
from gmpc.errors import check_output, require_extra, unknown_name
from gmpc.fsio import OutputLock, dumps, publish_files
from gmpc.loop import closed_loop
from gmpc.plants import KinematicPlant
from gmpc.record import RunRecord
from gmpc.references import Reference
from gmpc.spec import Spec

__all__ = ["REUSABLE_SOLVERS", "ExperimentResult", "execute", "run_experiment"]

#: CasADi solvers whose compiled problem gives bit-identical runs after
#: ``MPC.reset()`` whatever ran before (checked on this code base). Controllers with
#: other solvers (osqp, sqpmethod, every CVXPY solver) keep solver memory (warm starts,
#: factorizations) across runs, so each run gets a freshly built controller.
REUSABLE_SOLVERS = frozenset({"qpoases", "daqp", "piqp", "proxqp", "highs", "hpipm", "ipopt",
                              "fatrop"})


def _reusable(task: RunTask) -> bool:
    if task.spec is None:
        return True
    return task.spec.get("backend") == "casadi" and task.spec.get("solver") in REUSABLE_SOLVERS


def _build_controller(task: RunTask, ref: Reference) -> Any:

    if task.spec is None:
        return make_controller(task.controller, ref, **task.options)
    return make_controller(task.controller, ref, Spec.from_dict(task.spec), **task.options)


def _controller(task: RunTask, ref: Reference) -> Any:
    if not _reusable(task):
        return _build_controller(task, ref)
    key = json.dumps([task.controller, task.spec, task.options, task.reference],
                     sort_keys=True, default=str)
    cache = _cache("controllers", 16)
    if key not in cache:
        cache[key] = _build_controller(task, ref)
    cache.move_to_end(key)
    return cache[key]


def _plant(task: RunTask, ref: Reference) -> Any:
    opts = {k: v for k, v in task.plant.items() if k != "kind"}
    if task.plant["kind"] == "kinematic":

        return KinematicPlant(task.robot, dt=ref.dt, start=task.start,
                              twist_noise_std=opts.get("twist_noise_std"),
                              delay=int(opts.get("delay", 0)), seed=task.seed,
                              gain=opts.get("gain", (1.0, 1.0)),
                              input_lag=float(opts.get("input_lag", 0.0)),
                              obstacles=opts.get("obstacles", ()))
    from dm_tasks.models import PARAMS
    from dm_tasks.plant import MujocoPlant

    kwargs: dict[str, Any] = {}
    if opts.get("model_params"):
        from dm_tasks.official import OFFICIAL_PARAMS

        defaults = OFFICIAL_PARAMS.get(task.robot) or PARAMS[task.robot]
        kwargs["model_params"] = dataclasses.replace(defaults, **opts["model_params"])
    return MujocoPlant(task.robot, ref, start=task.start, **kwargs)


def _extended(task: RunTask) -> dict[str, Any]:
    """The task's reference table run on past its end by the MPC horizon.

    An MPC's window past the end of a reference repeats the last pose and input (see
    :meth:`gmpc.references.Reference.window`), inconsistent with each other, so in the
    last ``N`` steps of a run the controller would track a clamped target and the
    metrics (e.g. "converged") would judge that artefact. The generators continue the
    curve instead: the controller sees ``steps + N`` steps, the run records ``steps``.
    """
    if not task.spec:
        return task.reference

    horizon = int(task.spec.get("horizon", Spec.__dataclass_fields__["horizon"].default))
    return {**task.reference, "steps": int(task.reference["steps"]) + horizon}


def execute(task: RunTask) -> RunRecord | RunFailure:
    """Run one task: build (or reuse) its controller, build its plant, close the loop.

    Never raises: an exception becomes a :class:`~analysis.tables.RunFailure` with its
    message and traceback.
    """
    try:
        ref = _reference(_extended(task))
        controller = _controller(task, ref)
        plant = _plant(task, ref)
        steps = int(task.reference["steps"])
        return closed_loop(controller, plant, ref, steps=steps, start=task.start,
                           meta=task.meta())
    except Exception as exc:  # recorded, never fatal to the experiment
        return RunFailure(task.failure_meta(), f"{type(exc).__name__}: {exc}",
                          traceback.format_exc())


# ---------------------------------------------------------------------- running
@dataclass
class ExperimentResult:
    """What :func:`run_experiment` produced.

    Attributes:
        experiment: The experiment as run (quick overrides applied).
        out: Output folder.
        runs: Per-run table (:func:`~analysis.tables.run_table`), also ``runs.parquet``.
        steps: Per-step table, also ``steps.parquet``.
        summary: Group summary, also ``summary.csv`` / ``summary.md``.
        summary_md: The Markdown summary table.
        claims: Checked claims (text, metric, values, ``holds``).
        figures: Figure kind -> files.
        report: ``report.md``.
        executed: Runs executed now.
        reused: Finished runs found in ``out`` and not redone.
        failed: Runs that raised (recorded in ``runs/<id>/error.json``).
        wall_time_s: Total wall time (s).

    """

    experiment: Experiment
    out: Path
    runs: pd.DataFrame
    steps: pd.DataFrame
    summary: pd.DataFrame
    summary_md: str
    claims: list[dict[str, Any]]
    figures: dict[str, list[Path]]
    report: Path
    executed: int
    reused: int
    failed: int
    wall_time_s: float


def run_experiment(
    experiment: Experiment | str | Path,
    out: str | Path,
    *,
    plant: str | None = None,
    executor: str | Executor = "local",
    workers: int | None = None,
    scheduler: str | None = None,
    quick: bool = False,
    resume: bool = True,
    progress: bool = True,
    figures: bool = True,
    overrides: Mapping[str, Any] | None = None,
    executor_options: Mapping[str, Any] | None = None,
    force: bool = False,
) -> ExperimentResult:
    """Run an experiment and write its tables, figures and report into ``out``.

    Layout of ``out``: ``runs/<run_id>/`` (``steps.csv``, ``summary.json``, ``meta.json``,
    ``task.json``; ``error.json`` for a run that raised), ``runs.parquet`` (one row per
    run), ``steps.parquet`` (one row per step; both ``.csv`` without pyarrow, see
    :func:`~analysis.tables.write_table`), ``summary.csv``, ``summary.md``,
    ``figures/<kind>.png|svg``, ``report.md``, ``experiment.json`` (the configuration
    as run).

    Args:
        experiment: An :class:`Experiment`, a name or a TOML path.
        out: Output folder (created).
        plant: Plant kind override (``kinematic`` | ``mujoco``).
        executor: ``local`` (in process), ``process``, ``dask``, or an :class:`Executor`
            (then not closed here).
        workers: Parallel workers.
        scheduler: Dask scheduler address.
        quick: Apply the experiment's ``[quick]`` overrides.
        resume: Reuse finished runs in ``out/runs`` whose task is unchanged (failed runs
            are retried).
        progress: Show a progress bar over runs.
        figures: Draw figures.
        overrides: Applied after ``quick``, so explicit options win over the quick
            table (see :meth:`Experiment.with_overrides`).
        executor_options: More arguments of the executor class.
        force: Write into ``out`` even when it holds entries the experiment publishes
            that gmpc did not write, or is a ``gmpc run`` folder
            (:func:`~analysis.store.check_experiment_out`).

    Returns:
        :class:`ExperimentResult`.

    """
    t0 = time.perf_counter()
    out = check_output("out", out)  # before any work
    check_experiment_out(out, "out", force=force)
    if not isinstance(executor, Executor) and executor not in EXECUTORS:
        raise unknown_name("executor", str(executor), EXECUTORS)
    exp = load_experiment(experiment)
    if quick:
        exp = exp.quick_version()
    if overrides:  # explicit options win over --quick
        exp = exp.with_overrides(overrides)
    tasks = exp.tasks(plant)
    if any(t.plant["kind"] == "mujoco" for t in tasks):
        require_extra("mujoco", "plant 'mujoco'")
    out.mkdir(parents=True, exist_ok=True)
    with OutputLock.of(out, "out"):  # the lock file every writer of a folder takes
        check_experiment_out(out, "out", force=force)  # again, now that no one else writes
        return _run_locked(exp, tasks, out, t0, executor=executor, workers=workers,
                           scheduler=scheduler, quick=quick, resume=resume,
                           progress=progress, figures=figures,
                           executor_options=executor_options)


def _run_locked(exp: Experiment, tasks: list[RunTask], out: Path, t0: float, *,
                executor: str | Executor, workers: int | None, scheduler: str | None,
                quick: bool, resume: bool, progress: bool, figures: bool,
                executor_options: Mapping[str, Any] | None) -> ExperimentResult:
    """:func:`run_experiment` once ``out`` is checked and locked."""
    from tqdm.auto import tqdm


    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    pending = [t for t in tasks if not (resume and finished(runs_dir / t.run_id, t))]
    results: dict[str, RunRecord | RunFailure] = {}
    ex_desc = "none (every run reused)"
    if pending:
        ex = executor if isinstance(executor, Executor) else make_executor(
            executor, workers, scheduler, **dict(executor_options or {}))
        ex_desc = ex.describe()
        bar = tqdm(total=len(pending), desc=exp.name, unit="run", disable=not progress)
        n_failed = 0
        try:
            for i, res in ex.map(execute, pending):
                task = pending[i]
                if isinstance(res, BaseException):
                    res = RunFailure(task.failure_meta(), f"{type(res).__name__}: {res}",
                                     "".join(traceback.format_exception(res)))
                store(runs_dir / task.run_id, task, res)
                results[task.run_id] = res
                if isinstance(res, RunFailure):
                    n_failed += 1
                    bar.set_postfix(failed=n_failed)
                bar.update(1)
        except BaseException:  # an interrupt: stop the workers now, keep what is stored
            if not isinstance(executor, Executor):
                ex.terminate()
            raise
        else:
            if not isinstance(executor, Executor):
                ex.close()
        finally:
            bar.close()
    items = [results[t.run_id] if t.run_id in results else load(runs_dir / t.run_id)
             for t in tasks]
    rep = exp.report
    runs = run_table(items, ss_last=rep.ss_last, converge_e_p=rep.converge_e_p,
                     converge_e_R=rep.converge_e_R)
    steps = step_table(items)
    summary = summarize(runs, by=rep.group_by)
    by_label = summary if list(rep.group_by) == ["label"] else summarize(runs, by=["label"])
    claims = evaluate_claims(rep.claims, by_label)
    summary_md = summary_markdown(summary, rep.metrics)
    n_failed = int((runs["status"] != "ok").sum())
    kinds = rep.figures if rep.figures is not None else (
        ("paths", "errors", "inputs", "controller_time") + (("ablation",) if exp.sweep
                                                              else ()))
    staged: dict[str, list[Path]] = {}
    plan_files: dict[str, Any] = {}
    if exp.reference["kind"] == "plan":  # the plan's table, figure and animation
        plan_files, plan_md, draw_plan = plan_outputs(
            planned(exp.reference, exp.robot, tasks[0].reference["dt"]), steps, runs,
            runs_dir, exp.title)
        summary_md = f"{summary_md}\n\n## The plan and its tracking\n\n{plan_md}"

    def write_figures(path: Path) -> None:

        axes = rep.ablation_axes or tuple(exp.sweep) or ("label",)
        staged.update(experiment_figures(
            steps, runs, path, kinds, exp.title, ablation_axes=axes,
            ablation_metrics=rep.ablation_metrics, ablation_hue=rep.ablation_hue,
            log_errors=rep.log_errors, obstacles=tasks[0].plant.get("obstacles", ()),
            limits=input_limits(items)))
        if plan_files:
            staged["plan"] = draw_plan(path)

    def write_report(path: Path) -> None:
        info = {"plant": tasks[0].plant["kind"], "executor": ex_desc, "quick": quick,
                "executed": len(pending), "reused": len(tasks) - len(pending),
                "wall_time_s": time.perf_counter() - t0}
        path.write_text(report_markdown(path.parent, exp, runs, summary_md, claims, staged,
                                        info), encoding="utf-8")

    fmt = table_format()  # parquet, or exact CSV without the parquet extra
    files: dict[str, Any] = {
        f"runs.{fmt}": lambda p: write_table(clean_for_parquet(runs), p.with_suffix("")),
        f"steps.{fmt}": lambda p: write_table(clean_for_parquet(steps), p.with_suffix("")),
        "summary.csv": lambda p: summary.to_csv(p, index=False),
        "summary.md": f"# {exp.title}\n\n{summary_md}",
        "experiment.json": dumps({"experiment": exp.to_dict(), "source": exp.source,
                                  "plant": tasks[0].plant, "quick": quick,
                                  "runs": len(tasks)}),
    }
    if plan_files:
        files.update(plan_files)
    if figures:
        files["figures"] = write_figures
    files["report.md"] = write_report
    publish_files(out, files)  # whole or nothing, under out/manifest.json
    figs = {k: [out / "figures" / f.name for f in v] for k, v in staged.items()}
    report = out / "report.md"
    wall = time.perf_counter() - t0
    return ExperimentResult(exp, out, runs, steps, summary, summary_md, claims, figs, report,
                            executed=len(pending), reused=len(tasks) - len(pending),
                            failed=n_failed, wall_time_s=wall)
