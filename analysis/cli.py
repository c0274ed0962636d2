"""``gmpc experiment``, ``gmpc sweep``, ``gmpc plot`` and ``gmpc animate``, added to ``gmpc``.

:func:`register` is called from :mod:`gmpc.cli`; heavy imports happen in the handlers.
``--out`` is checked before any work; a second process on the same ``--out`` stops with
one line naming the first (:class:`gmpc.fsio.OutputLock`). ``--quick`` applies the
experiment's ``[quick]`` table and explicit options (``--seeds``) then win over it. The
exit status is 0, 2 for a user error, or 1 with the count when runs failed. Long work
(experiments, sweeps, animations) shows a progress bar on stderr by default when stdout
is a terminal (``--progress`` / ``--no-progress`` force it on or off).

Examples::

    gmpc experiment fig5 --out out/fig5
    gmpc experiment fig6 --out out/fig6 --executor process --workers 2 --quick
    gmpc experiment experiments/fig8.toml --out out/fig8 --plant mujoco
    gmpc sweep fig5 --out out/h --grid horizon=5:20:5 --grid integrator=euler,rk4 --seeds 2
    gmpc sweep fig6 --out out/s --grid backend/solver=casadi/daqp,cvxpy/clarabel
        --controllers GMPC --executor dask --workers 2    (one line)
    gmpc sweep fig5 --out out/p --grid start.pose.1=-0.1,0.1 --grid reference.mu=0.1,0.2
    gmpc experiment fig6 --out out/d --set plant.kinematic.delay=2 --set Q.0=1e4

``--grid`` and ``--set`` name any experiment key by its dotted path (Hydra's spelling,
lists by index: ``start.pose.1`` or ``start.pose[1]``; :mod:`analysis.paths`): the
experiment's tables (``reference.*``, ``start.*``, ``plant.*``) or a spec field of every
MPC controller, whole or inside (``horizon``, ``Q.0``, ``constraints.2.radius``).
Figures and animations::

    gmpc plot out/run_a out/run_b --out out/figs
    gmpc plot out/fig6 --group-by label --out out/fig6_figs
    gmpc animate out/run_a --out out/run_a.gif --every 5
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path
from typing import Any

from analysis.animate import animate_run
from analysis.figure_kinds import FORMATS, RUN_FIGURE_KINDS
from analysis.grid import parse_assignment, parse_grid, parse_values
from analysis.plots import run_figures
from analysis.runner import run_experiment
from analysis.schema import EXPERIMENTS_DIR, list_experiments, load_experiment, study_runner
from analysis.store import check_experiment_out
from analysis.sweep import sweep_experiment
from analysis.tables import table_format
from gmpc.budget import lift_limits
from gmpc.errors import ValidationError, check_output

__all__ = ["register"]


def _seeds(text: str | None) -> int | list[int] | None:

    if text is None:
        return None
    try:
        vals = [int(v) for v in text.split(",") if v.strip()]
    except ValueError as exc:
        raise ValidationError("--seeds", f"expected a count or a list of integers, got "
                              f"{text!r}") from exc
    if not vals:
        raise ValidationError("--seeds", "no seeds given")
    return vals[0] if len(vals) == 1 and "," not in text else vals


def _common(p: argparse.ArgumentParser, out_required: bool = True) -> None:
    p.add_argument("--out", required=out_required, help="output folder (resumable)")
    p.add_argument("--plant", choices=["kinematic", "mujoco"],
                   help="plant override (default: the experiment's)")
    p.add_argument("--workers", type=int, help="parallel workers (process / dask)")
    p.add_argument("--executor", choices=["local", "process", "dask"],
                   help="local = in process (default; 'process' if --workers > 1, 'dask' "
                        "with --scheduler)")
    p.add_argument("--scheduler", help="Dask scheduler address (tcp://host:8786)")
    p.add_argument("--quick", action="store_true",
                   help="apply the [quick] overrides; explicit options (--seeds) win")
    p.add_argument("--seeds", help="override the seeds: a count N (0..N-1) or a list 1,5,9 "
                                   "(wins over --quick)")
    p.add_argument("--no-resume", action="store_true", help="redo finished runs")
    p.add_argument("--force", action="store_true",
                   help="write into --out even when it holds figures/, report.md, ... that "
                        "gmpc did not write, or is a gmpc run folder (they are replaced)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    _progress_options(p)
    p.add_argument("--no-limits", action="store_true",
                   help="lift the caps on run length, horizon, grid size and total work "
                        "(gmpc.budget)")


def _progress_options(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--progress", action="store_true", default=None,
                   help="show a progress bar on stderr (default: when stdout is a terminal)")
    g.add_argument("--no-progress", action="store_false", dest="progress",
                   help="no progress bar")


def _progress(args: argparse.Namespace) -> bool:
    """``--progress`` / ``--no-progress``, else whether stdout is a terminal."""
    return sys.stdout.isatty() if args.progress is None else bool(args.progress)


def _executor(args: argparse.Namespace) -> str:
    if args.executor:
        return args.executor
    if args.scheduler:
        return "dask"
    return "process" if args.workers and args.workers > 1 else "local"


def _print_result(res: Any) -> None:

    print(f"{res.experiment.title}: {len(res.runs)} runs ({res.executed} executed, "
          f"{res.reused} reused, {res.failed} failed) in {res.wall_time_s:.1f} s")
    print(res.summary_md)
    for c in res.claims:
        print(f"claim {'holds' if c['holds'] else 'does NOT hold'}: {c['text']} "
              f"({c['lhs_value']:.4g} {c['op']} {c['rhs_value']:.4g})")
    if res.failed:
        for _, r in res.runs[res.runs["status"] != "ok"].iterrows():
            print(f"failed run {r['run_id']}: {r['error']}")
    ext = table_format()
    print(f"tables: {res.out / f'runs.{ext}'}, {res.out / f'steps.{ext}'}, "
          f"{res.out / 'summary.csv'}")
    if res.figures:
        print(f"figures: {res.out / 'figures'}/ ({', '.join(res.figures)})")
    print(f"report: {res.report}")


def _limits(args: argparse.Namespace) -> None:
    if args.no_limits:

        lift_limits()


def _status(res: Any) -> int:
    """Exit status: 0, or 1 with one line giving the count when runs failed."""
    if res.failed:
        print(f"gmpc: error: {res.failed} of {len(res.runs)} runs failed (see the 'failed run' "
              f"lines and {res.out / 'runs'}/*/error.json)", file=sys.stderr)
        return 1
    return 0


def _settings(items: list[str] | None) -> dict[str, Any]:
    """``--set PATH=VALUE`` options: path -> value (a list for several values)."""
    fixed: dict[str, Any] = {}
    for item in items or []:
        name, text = parse_assignment(item, "--set")
        vals = parse_values(f"--set {name}", text)
        fixed[name] = vals[0] if len(vals) == 1 else vals
    return fixed


def _experiment(args: argparse.Namespace) -> int:

    if args.list or not args.name:
        for name in list_experiments():
            exp = load_experiment(name)
            print(f"{name:13s} {exp.title}")
        return 0
    if args.out is None:
        raise ValidationError("--out", "required: the output folder")
    _limits(args)
    out = check_output("--out", args.out)  # before any work
    check_experiment_out(out, "--out", force=args.force)
    runner = study_runner(args.name)
    if runner is not None:  # a study with its own schema (e.g. mismatch)
        config = ["--config", str(EXPERIMENTS_DIR / f"{args.name}.toml")]
        return int(runner(["--out", str(out)] + config + (["--quick"] if args.quick else [])))
    exp = load_experiment(args.name)
    if args.set:
        exp = exp.with_settings(_settings(args.set))
    seeds = _seeds(args.seeds)
    overrides: dict[str, Any] = {} if seeds is None else {"seeds": seeds}
    if args.perturb_start is not None:
        overrides["start"] = {"offset": args.perturb_start}
    res = run_experiment(exp, out, plant=args.plant, executor=_executor(args),
                         workers=args.workers, scheduler=args.scheduler, quick=args.quick,
                         resume=not args.no_resume, progress=_progress(args),
                         figures=not args.no_figures, force=args.force,
                         overrides=overrides or None)
    _print_result(res)
    return _status(res)


def _sweep(args: argparse.Namespace) -> int:

    _limits(args)
    out = check_output("--out", args.out)  # before any work
    check_experiment_out(out, "--out", force=args.force)
    grid = parse_grid(args.grid or [])
    fixed = _settings(args.set)
    controllers = [c.strip() for c in args.controllers.split(",")] if args.controllers else None
    exp = sweep_experiment(args.base, grid, fixed=fixed, seeds=_seeds(args.seeds),
                           controllers=controllers)
    res = run_experiment(exp, out, plant=args.plant, executor=_executor(args),
                         workers=args.workers, scheduler=args.scheduler, quick=args.quick,
                         resume=not args.no_resume, progress=_progress(args),
                         figures=not args.no_figures, force=args.force)
    _print_result(res)
    return _status(res)


def _positive(kind: type) -> Any:
    """An argparse type: a number of ``kind`` > 0 (one-line error otherwise)."""
    def parse(text: str) -> Any:
        try:
            v = kind(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"expected a positive {kind.__name__}, got "
                                             f"{text!r}") from exc
        if not v > 0:
            raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
        return v
    return parse


def _plot(args: argparse.Namespace) -> int:

    out = check_output("--out", args.out)  # before any work
    kinds = RUN_FIGURE_KINDS if not args.figures else tuple(
        k.strip() for k in args.figures.split(",") if k.strip())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UserWarning)
        written = run_figures(args.run_dirs, out, group_by=args.group_by, kinds=kinds,
                              title=args.title or "",
                              log_errors={"auto": None, "on": True, "off": False}[args.log])
    for w in caught:
        print(f"gmpc: warning: {w.message}", file=sys.stderr)
    for kind, files in written.items():
        print(f"{kind}: {', '.join(str(f) for f in files)}")
    return 0


def _animate(args: argparse.Namespace) -> int:

    out = check_output("--out", args.out, kind="file")  # before any work
    if Path(args.out).suffix.lower() not in FORMATS:
        raise ValidationError("--out", f"unknown format {Path(args.out).suffix or '(none)'!r}; "
                                       f"valid: {', '.join(FORMATS)}")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UserWarning)
        path = animate_run(args.run_dir, out, fps=args.fps, every=args.every,
                           frames=args.frames, predictions=not args.no_predictions,
                           dpi=args.dpi, progress=_progress(args))
    for w in caught:  # e.g. the frame cap, with its --frames / --every hint
        print(f"gmpc: warning: {w.message}", file=sys.stderr)
    print(f"animation: {path}")
    return 0


def register(subparsers: Any) -> None:
    """Add ``experiment``, ``sweep``, ``plot`` and ``animate`` to ``gmpc``'s subparsers."""
    e = subparsers.add_parser(
        "experiment", help="run a paper experiment (experiments/*.toml): tables, figures, "
                           "report")
    e.add_argument("name", nargs="?", help="experiment name (see --list) or TOML path")
    e.add_argument("--list", action="store_true", help="list the experiments")
    e.add_argument("--perturb-start", type=float, metavar="METRES",
                   help="move every start by this much along x and y (e.g. 1e-9; a negative "
                        "one as --perturb-start=-1e-9): a claim that holds on one rounding "
                        "path only fails here, not on another CPU (same as --set "
                        "start.offset=VALUE)")
    e.add_argument("--set", action="append", metavar="PATH=VALUE",
                   help="set a key by its dotted path (reference.mu, start.pose.1, "
                        "plant.kinematic.delay, a spec field such as horizon or Q.0 on every "
                        "MPC controller); repeat for more")
    _common(e, out_required=False)  # not needed with --list; checked in the handler
    e.set_defaults(func=_experiment)
    s = subparsers.add_parser(
        "sweep", help="sweep spec fields (cartesian product x seeds) on a base experiment")
    s.add_argument("base", help="base experiment name or TOML path (reference, robot, plant, "
                                "start, seeds, controllers)")
    s.add_argument("--grid", action="append", metavar="PATH=VALUES",
                   help="a sweep axis: a spec field or a dotted path (reference.mu, "
                        "start.pose.1, plant.kinematic.delay, Q.0, constraints.2.radius); "
                        "values 5,10,20 | 5:20:5 (stop included) | linspace(a,b,n) | "
                        "joint F1/F2=a1/b1,a2/b2; repeat for more axes")
    s.add_argument("--set", action="append", metavar="PATH=VALUE",
                   help="a key fixed by its dotted path (a spec field on every swept "
                        "controller, or reference.mu, start.pose.1, ...)")
    s.add_argument("--controllers", help="comma-separated labels of the base controllers to "
                                         "sweep (default: every MPC controller)")
    _common(s)
    s.set_defaults(func=_sweep)
    p = subparsers.add_parser(
        "plot", help="figures of run folders: paths, errors, inputs with limits, controller "
                     "time, predicted horizons")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR",
                   help="run folders (gmpc run --out, an experiment's runs/<id>) or experiment "
                        "folders")
    p.add_argument("--out", required=True, help="output folder for <kind>.png and .svg")
    p.add_argument("--group-by", metavar="FIELD",
                   help="pool the runs by a step-table column (label, controller, horizon, "
                        "solver, ...; median and 10-90 %% band); default: one series per run "
                        "folder, labelled by its name")
    p.add_argument("--figures", metavar="KINDS",
                   help=f"comma-separated subset of {', '.join(RUN_FIGURE_KINDS)} "
                        "(default: all; predictions only for runs that recorded them)")
    p.add_argument("--log", choices=["auto", "on", "off"], default="auto",
                   help="logarithmic error axes, floored at 1e-8 (default: %(default)s = when "
                        "an error spans more than three decades)")
    p.add_argument("--title", help="figure title (default: none)")
    p.set_defaults(func=_plot)
    a = subparsers.add_parser(
        "animate", help="animation of a run: robot, reference, path and predicted horizon "
                        "(GIF, or MP4 with imageio-ffmpeg)")
    a.add_argument("run_dir", metavar="RUN_DIR", help="a run folder")
    a.add_argument("--out", required=True, metavar="FILE.gif|FILE.mp4",
                   help="output file; the suffix picks the format (MP4 needs the 'video' "
                        "extra: pip install 'gmpc[video]')")
    a.add_argument("--fps", type=_positive(int), default=25,
                   help="frames per second (default: %(default)s)")
    a.add_argument("--every", type=_positive(int),
                   help="draw every K-th control step (default: real time at --fps)")
    a.add_argument("--frames", type=_positive(int),
                   help="at most N frames spread over the run (wins over --every)")
    a.add_argument("--dpi", type=_positive(int), default=100,
                   help="resolution of the 3.5 in square frame (default: %(default)s)")
    a.add_argument("--no-predictions", action="store_true",
                   help="do not draw the recorded predicted horizons")
    _progress_options(a)
    a.set_defaults(func=_animate)
