"""Command line: ``gmpc run``, ``gmpc list``, ``gmpc demo``.

User errors print one line (``gmpc: error: <field>: <what to fix>``) and exit with status 2,
before any work: output paths are checked first (:func:`gmpc.errors.check_output`), and
warnings raised on the way are not printed with the error. An I/O failure (a full disk)
is one line with status 1; the previous results are left intact (:mod:`gmpc.fsio`).
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

import problems
from analysis.cli import register as register_analysis
from gmpc import references
from gmpc.backends.registry import available_solvers
from gmpc.bench import register as register_bench
from gmpc.budget import lift_limits
from gmpc.controllers import FEEDBACK, controller_names, make_controller
from gmpc.demo import main as demo_main
from gmpc.errors import GMPCError, ValidationError, check_output
from gmpc.fsio import OutputLock
from gmpc.headline import register as register_headline
from gmpc.loop import closed_loop
from gmpc.plants import KinematicPlant, Plant
from gmpc.references import __all__ as refs
from gmpc.robots import ROBOTS, get_robot
from gmpc.spec import Spec

__all__ = ["main", "build_run"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, status 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _floats(text: str, n: int, field: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError as exc:
        raise ValidationError(field, f"expected {n} comma-separated numbers, got {text!r}") from exc
    if len(vals) != n:
        raise ValidationError(field, f"expected {n} comma-separated numbers, got {text!r}")
    return vals


def _weight(text: str, field: str) -> float | tuple[float, ...]:
    """A weight option: one number ``s`` (the weight ``s I``) or the comma-separated diagonal.

    The size and the sign are checked by :class:`~gmpc.spec.Spec`.
    """
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError as exc:
        raise ValidationError(field, f"expected a number or comma-separated diagonal entries, "
                                     f"got {text!r}") from exc
    return vals[0] if len(vals) == 1 else vals


#: Weight options of ``gmpc run`` (``--Q`` sets the Spec field ``Q``, ...).
_WEIGHTS = ("Q", "R", "Qf")

#: ``gmpc run`` options that only an MPC takes (a feedback law rejects them).
_MPC_ONLY = ("scheme", "preset", "integrator", "horizon", "backend", "solver", "input_lag",
             "strict", "time_budget", *_WEIGHTS)


def build_run(args: argparse.Namespace) -> tuple[Any, Any, Any, dict[str, Any]]:
    """Controller, plant, reference and start pose from parsed ``gmpc run`` arguments."""
    robot = get_robot(args.robot)
    dt = args.dt if args.dt is not None else robot.dt
    if args.official_feedforward and args.reference != "butterfly":
        raise ValidationError("--official-feedforward", "only with --reference butterfly")
    if args.reference == "circle":
        steps = args.steps if args.steps is not None else 1000
        ref = references.circle(args.mu, args.omega, dt, steps)
    elif args.reference == "butterfly":
        default_scale = 1.8 if robot.drive == "skid_steer" else 0.2
        scale = args.scale if args.scale is not None else default_scale
        steps = args.steps if args.steps is not None else int(round(50.0 / dt))
        ref = references.butterfly(scale, dt, steps,
                                   official_feedforward=args.official_feedforward)
    else:  # argparse restricts choices
        raise ValidationError("--reference", f"unknown {args.reference!r}")
    # default start: the origin on the circle, the reference's first pose on the butterfly
    x0 = (_floats(args.x0, 3, "--x0") if args.x0 is not None
          else (0.0, 0.0, 0.0) if args.reference == "circle"
          else tuple(float(v) for v in ref.xytheta[0]))
    if args.formulation in FEEDBACK:
        given = [f"--{n.replace('_', '-')}" for n in _MPC_ONLY if getattr(args, n)
                 not in (None, False)]
        if given:
            raise ValidationError(given[0], f"{args.formulation!r} is a feedback law; "
                                            f"{', '.join(given)} apply to MPC formulations only")
        controller = make_controller(args.formulation, ref)
        spec = None
    else:
        fields: dict[str, Any] = {"robot": robot.name, "dt": dt}
        for name in ("scheme", "integrator", "horizon", "backend", "solver", "input_lag"):
            if getattr(args, name) is not None:
                fields[name] = getattr(args, name)
        for name in _WEIGHTS:
            if getattr(args, name) is not None:
                fields[name] = _weight(getattr(args, name), f"--{name}")
        if args.preset:
            spec = Spec.preset(args.preset, formulation=args.formulation, **fields)
        else:
            spec = Spec(formulation=args.formulation, **fields)
        controller = make_controller(args.formulation, ref, spec, strict=args.strict,
                                     time_budget_s=args.time_budget)

    plant: Plant
    if args.plant == "kinematic":

        plant = KinematicPlant(robot, dt=dt, start=x0)
    else:
        try:
            from dm_tasks.plant import MujocoPlant
        except ImportError as exc:
            raise ValidationError("--plant", f"mujoco plant unavailable: {exc}") from exc
        plant = MujocoPlant(robot, ref)
        plant.reset(x0)
    return controller, plant, ref, {"spec": spec, "start": x0}


def run_lock(out: Path) -> Path:
    """Lock file of a ``gmpc run`` folder: a hidden sibling (the folder is replaced whole)."""
    return out.parent / f".{out.name}.gmpc.lock"


def _run(args: argparse.Namespace) -> int:

    if args.no_limits:

        lift_limits()
    out = check_output("--out", args.out)  # before any work
    with OutputLock(run_lock(out.resolve()), "--out"):
        controller, plant, ref, info = build_run(args)
        rec = closed_loop(controller, plant, ref, start=info["start"], progress=args.progress)
        out = rec.save(out)
    s = rec.summary()
    print(f"{controller.name} on {plant.robot.name}/{ref.name} ({rec.steps} steps): "
          f"e_p RMSE {s['e_p_rmse']:.3e} m, ss {s['e_p_ss']:.3e} m, "
          f"e_R RMSE {s['e_R_rmse']:.3e} rad, controller median "
          f"{s['controller_time_median_s'] * 1e3:.3f} ms, failures {s['failures']} -> {out}")
    return 0


def _list(_: argparse.Namespace) -> int:

    print("formulations:")
    for name in problems.names():
        f = problems.get(name)
        print(f"  {name:12s} schemes: {', '.join(f.schemes):28s} integrators: "
              f"{', '.join(f.integrators):16s} {'QP' if f.convex else 'NLP'}")
    print(f"feedback baselines: {', '.join(sorted(FEEDBACK))}")
    print("backends and solvers that load here:")
    for k, v in available_solvers().items():
        print(f"  {k:13s} {', '.join(v)}")
    print("robots:")
    for r in ROBOTS.values():
        print(f"  {r.name:12s} mu [{r.mu_min}, {r.mu_max}] m/s, omega [{r.omega_min}, "
              f"{r.omega_max}] rad/s, {r.rate_hz:g} Hz, {r.drive}")
    names = [n for n in refs if n in ("circle", "butterfly", "pose_regulation", "from_inputs")]
    print(f"references: {', '.join(names)}")
    return 0


def _demo(args: argparse.Namespace) -> int:
    demo_main(record=args.record)
    return 0


def _parser() -> argparse.ArgumentParser:

    p = _Parser(prog="gmpc", description="Geometric MPC for wheeled robots on SE(2).")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="one closed loop; writes steps.csv and summary.json")
    gmpc_form = problems.get("gmpc")
    r.add_argument("--formulation", default="gmpc", choices=controller_names(),
                   help="controller: an MPC formulation or a feedback law (default: "
                        "%(default)s; valid: %(choices)s)")
    r.add_argument("--scheme")
    r.add_argument("--preset", choices=["official", "paper"])
    r.add_argument("--integrator")
    r.add_argument("--horizon", type=int)
    r.add_argument("--robot", default="turtlebot3", choices=sorted(ROBOTS),
                   help="robot model (default: %(default)s)")
    r.add_argument("--reference", default="circle", choices=["circle", "butterfly"],
                   help="reference trajectory (default: %(default)s)")
    r.add_argument("--mu", type=float, default=0.15,
                   help="circle linear velocity (m/s; default: %(default)s)")
    r.add_argument("--omega", type=float, default=0.2,
                   help="circle angular velocity (rad/s; default: %(default)s)")
    r.add_argument("--scale", type=float, help="butterfly scale (m)")
    r.add_argument("--x0", help="start pose X,Y,THETA (m, m, rad); default 0,0,0 on the "
                                "circle, the reference's first pose on the butterfly")
    r.add_argument("--official-feedforward", action="store_true", dest="official_feedforward",
                   help="butterfly: the official code's feed-forward (first input zero, "
                        "inputs lagged one sample)")
    r.add_argument("--steps", type=int)
    r.add_argument("--dt", type=float)
    r.add_argument("--Q", metavar="S|QX,QY,QTHETA",
                   help="state weight: one number s (s I) or the 3 diagonal entries; default: "
                        "the formulation's (gmpc: "
                        f"{','.join(f'{v:g}' for v in gmpc_form.default_Q)})")
    r.add_argument("--R", metavar="S|RMU,ROMEGA",
                   help="input weight: one number s (s I) or the 2 diagonal entries; default: "
                        "the formulation's (gmpc: "
                        f"{','.join(f'{v:g}' for v in gmpc_form.default_R)})")
    r.add_argument("--Qf", metavar="S|QX,QY,QTHETA",
                   help="terminal weight, as --Q; default: 100 Q")
    r.add_argument("--backend")
    r.add_argument("--solver")
    r.add_argument("--input-lag", type=float, dest="input_lag",
                   help="time constant (s) of an input lag put into the MPC model "
                        "(MuJoCo wheel servos: 0.057 Turtlebot 3, 0.039 Scout mini)")
    r.add_argument("--plant", default="kinematic", choices=["kinematic", "mujoco"],
                   help="simulated robot (default: %(default)s)")
    r.add_argument("--strict", action="store_true", help="first solver failure is fatal")
    r.add_argument("--time-budget", type=float, help="per-step wall-time budget (s)")
    r.add_argument("--progress", action="store_true", help="show a progress bar")
    r.add_argument("--no-limits", action="store_true",
                   help="lift the caps on run length and horizon (gmpc.budget)")
    r.add_argument("--out", required=True, help="output folder")
    r.set_defaults(func=_run)
    sub.add_parser("list", help="formulations, solvers, robots, references").set_defaults(
        func=_list)
    d = sub.add_parser("demo", help="the README demo")
    d.add_argument("--record", metavar="FILE.json", help="also write the summary tables "
                   "and claims (gmpc headline renders the README's demo tables from "
                   "benchmarks/demo.json); default: not written")
    d.set_defaults(func=_demo)

    register_bench(sub)
    register_headline(sub)
    register_analysis(sub)  # experiment / sweep subcommands live beside what they drive
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``gmpc`` command; returns the exit status."""
    args_in = list(sys.argv[1:] if argv is None else argv)
    argv, i = [], 0
    while i < len(args_in):  # "--x0 -0.06,-0.06,0": a negative value, not an option
        if args_in[i] == "--x0" and i + 1 < len(args_in) and args_in[i + 1].startswith("-"):
            argv.append(f"--x0={args_in[i + 1]}")
            i += 2
        else:
            argv.append(args_in[i])
            i += 1
    parser = _parser()
    args = parser.parse_args(argv)
    # warnings are held back: an error prints its one line alone, a success shows them
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        try:
            code = int(args.func(args))
        except GMPCError as exc:
            print(f"gmpc: error: {_one_line(exc)}", file=sys.stderr)
            return 2
        except OSError as exc:  # the disk, not the user: one line, status 1
            where = f" {exc.filename!r}" if exc.filename else ""
            print(f"gmpc: error: cannot write{where}: {exc.strerror or exc}", file=sys.stderr)
            return 1
    for w in caught:
        warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    return code


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

