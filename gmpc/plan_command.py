r"""``gmpc plan``: start → goal through an obstacles file, written as a reference file.

::

    gmpc plan --start 0,0,0 --goal 2.8,0,0 --obstacles field.toml --robot turtlebot3 \
        --out plan.csv [--seed N] [--time-limit S] [--bounds XMIN,XMAX,YMIN,YMAX]

The obstacles file holds ``[[obstacles]]`` tables in the forms of the keep-out constraints
(``kind = "obstacle"``, ``"polygon"``, ``"ellipse"``; ``gmpc list constraints``). The plan
(:mod:`gmpc.planning`) is written as ``t, x, y, theta, mu, omega``, which ``gmpc run
--reference file:plan.csv`` tracks. Every error (no path, a start or goal inside a
keep-out or outside the bounds, a bad table, OMPL not installed) is one line naming the
field, before anything is written.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from gmpc.errors import ValidationError, read_text, require_extra
from gmpc.planning import Field, footprint_radius, plan, write_plan
from gmpc.planning.field import default_bounds
from gmpc.planning.sampling import PLANNERS
from gmpc.robots import ROBOTS, get_robot
from gmpc.spec import parse_toml

__all__ = ["register", "load_obstacles", "run_plan"]


def _floats(text: str, n: int, field: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in str(text).split(","))
    except ValueError as exc:
        raise ValidationError(field, f"expected {n} comma-separated numbers, got "
                                     f"{text!r}") from exc
    if len(vals) != n:
        raise ValidationError(field, f"expected {n} comma-separated numbers, got {text!r}")
    return vals


def load_obstacles(path: str | Path) -> list[dict[str, Any]]:
    """The ``[[obstacles]]`` tables of a TOML file (other top-level keys are an error).

    Raises:
        ValidationError: The file cannot be read or parsed, or has no ``obstacles`` array
            of tables (field ``obstacles``).
    """
    data = parse_toml(read_text("obstacles", path), repr(str(path)))
    extra = sorted(set(data) - {"obstacles"})
    if extra:
        raise ValidationError("obstacles", f"{str(path)!r} has unknown top-level keys "
                                           f"{extra}; allowed: [[obstacles]] tables")
    tables = data.get("obstacles", [])
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise ValidationError("obstacles", f"{str(path)!r}: expected [[obstacles]] tables")
    return tables


def run_plan(args: argparse.Namespace) -> int:
    """Run ``gmpc plan`` (status 0; errors raise)."""
    require_extra("planning", "gmpc plan")
    robot = get_robot(args.robot)
    start = _floats(args.start, 3, "start")
    goal = _floats(args.goal, 3, "goal")
    rate = None if args.max_rate is None else _floats(args.max_rate, 2, "max_rate")
    tables = load_obstacles(args.obstacles) if args.obstacles else []
    radius = footprint_radius(robot) if args.robot_radius is None else args.robot_radius
    probe = Field.from_tables(tables, (0.0, 1.0, 0.0, 1.0), radius)
    bounds = (_floats(args.bounds, 4, "bounds") if args.bounds
              else default_bounds([start, goal], probe.keep_outs))
    field = Field(probe.keep_outs, tuple(bounds), radius)  # type: ignore[arg-type]
    out = Path(args.out)
    if out.suffix.lower() not in (".csv", ".parquet", ".pq"):
        raise ValidationError("out", f"{str(out)!r}: allowed suffixes .csv, .parquet, .pq")
    p = plan(field, start, goal, robot, seed=args.seed, time_limit=args.time_limit,
             iterations=args.iterations, planner=args.planner,
             turning_radius=args.turning_radius, max_rate=rate)
    write_plan(p, out)
    s = p.summary()
    print(f"plan: {s['path_length']:.3f} m in {s['duration']:.2f} s ({s['steps']} steps), "
          f"planned in {s['planning_time']:.2f} s ({s['iterations']} iterations), clearance "
          f">= {s['min_clearance'] * 1e3:.1f} mm beyond margins and robot radius, |mu| <= "
          f"{s['max_abs_mu']:.3f} m/s, |omega| <= {s['max_abs_omega']:.3f} rad/s -> {out}")
    if args.summary:
        Path(args.summary).write_text(json.dumps(s, indent=1) + "\n")
    return 0


def register(subparsers: Any) -> None:
    """Add ``gmpc plan`` to the CLI."""
    p = subparsers.add_parser(
        "plan", help="plan start -> goal through keep-outs (OMPL, extra 'planning'); writes a "
                     "reference file t,x,y,theta,mu,omega for gmpc run --reference file:PATH",
        description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("--start", required=True, metavar="X,Y,THETA", help="start pose (m, m, rad)")
    p.add_argument("--goal", required=True, metavar="X,Y,THETA", help="goal pose (m, m, rad)")
    p.add_argument("--obstacles", metavar="FILE.toml",
                   help="[[obstacles]] tables as keep-out constraints (default: none)")
    p.add_argument("--robot", default="turtlebot3", choices=sorted(ROBOTS),
                   help="limits the plan keeps (default: %(default)s)")
    p.add_argument("--out", required=True, metavar="PLAN.csv", help="reference file to write")
    p.add_argument("--seed", type=int, default=0, help="OMPL seed (default: %(default)s)")
    p.add_argument("--time-limit", type=float, default=5.0, metavar="S",
                   help="planner's time cap (s; default: %(default)s)")
    p.add_argument("--iterations", type=int, default=2000,
                   help="planner's iteration budget (reproducible; default: %(default)s)")
    p.add_argument("--bounds", metavar="XMIN,XMAX,YMIN,YMAX",
                   help="where the robot may go (m; default: round start, goal and "
                        "keep-outs, padded 0.5 m)")
    p.add_argument("--planner", default="rrtstar", choices=sorted(PLANNERS),
                   help="asymptotically optimal planner (default: %(default)s)")
    p.add_argument("--robot-radius", type=float, metavar="M",
                   help="radius of the robot's footprint disc (m; default: half the "
                        "footprint's diagonal)")
    p.add_argument("--turning-radius", type=float, metavar="M",
                   help="Reeds-Shepp turning radius (m; default: full speed uses half the "
                        "turn rate)")
    p.add_argument("--max-rate", metavar="A_MU,A_OMEGA",
                   help="rate limits the plan keeps (m/s^2, rad/s^2; default: none)")
    p.add_argument("--summary", metavar="FILE.json", help="also write the plan's numbers")
    p.set_defaults(func=run_plan)
