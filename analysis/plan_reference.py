"""Experiments on planned references: ``[reference] kind = "plan"`` and its table.

A plan reference table::

    [reference]
    kind = "plan"
    start = [0.0, 0.0, 0.0]           # x, y, θ (m, m, rad)
    goal = [2.8, 0.0, 0.0]
    obstacles = [ { kind = "obstacle", centre = [0.6, 0.15], radius = 0.15 }, ... ]
    bounds = [-0.4, 3.2, -1.0, 1.0]   # x_min, x_max, y_min, y_max (m); default round all
    seed = 1                          # OMPL seed
    iterations = 1500                 # planner budget (reproducible)
    time_limit = 60.0                 # s, a cap (a plan cut by it is not reproducible)
    planner = "rrtstar"               # rrtstar | informed_rrtstar | bitstar
    robot_radius = 0.113              # m; default half the footprint's diagonal
    turning_radius = 0.17             # m; default: full speed uses half the turn rate
    max_rate = [1.0, 6.0]             # m/s², rad/s²; default none

is planned once (:func:`planned`): cached per process and on disk, under
``$GMPC_CACHE/plans`` (default ``~/.cache/gmpc``), by a hash of the table, the robot, the
period, OMPL's version and the planner's source code. The disk cache holds the planner's
path (the slow part; written atomically, a file that does not read back whole is planned
again) and the time it took; the path is timed and checked again on every load. The
planner is deterministic given its seed and iteration budget, so a worker process with
another cache gets the same reference; the run's task carries its content hash, which
:func:`analysis.reference_sources.build_reference` checks. :func:`plan_table` is the
experiment's table of the plan and its tracking: planning time, path length, tracking
RMSE, clearance (from the tracked poses) and goal error, one row per run.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import inspect
import io
import json
import threading
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from analysis.animate import animate_run
from analysis.plots import figure_paths, figure_title, save_figure
from gmpc.backends.codegen import cache_root
from gmpc.errors import ValidationError, check_finite, unknown_name
from gmpc.fsio import write_file
from gmpc.planning import Field, Plan, footprint_radius, plan, sampling, write_plan
from gmpc.planning import field as field_module
from gmpc.planning.field import default_bounds
from gmpc.planning.sampling import PLANNERS, PlannedPath
from gmpc.robots import get_robot

__all__ = ["PLAN_KEYS", "PLAN_DEFAULTS", "parse_plan", "planned", "plan_table",
           "PLAN_TABLE_COLUMNS"]

#: Keys of a plan reference table (besides ``kind``) and their defaults (None: derived).
PLAN_DEFAULTS: dict[str, Any] = {
    "start": None, "goal": None, "obstacles": [], "bounds": None, "seed": 0,
    "iterations": 2000, "time_limit": 60.0, "planner": "rrtstar", "robot_radius": None,
    "turning_radius": None, "max_rate": None,
}
PLAN_KEYS = (*PLAN_DEFAULTS, "duration", "steps")
#: Columns of :func:`plan_table`.
PLAN_TABLE_COLUMNS = ("label", "run_id", "planning_time_s", "path_length_m", "e_p_rmse",
                      "clearance_min_m", "goal_error_m")
_LOCK = threading.Lock()
_PLANS: dict[str, Plan] = {}


def _pose(where: str, value: Any) -> list[float]:
    q = check_finite(where, value)
    if q.shape != (3,):
        raise ValidationError(where, f"expected [x, y, theta], got {value!r}")
    return [float(v) for v in q]


def _field(ref: Mapping[str, Any], robot: str) -> Field:
    radius = ref.get("robot_radius")
    r = footprint_radius(get_robot(robot)) if radius is None else float(radius)
    probe = Field.from_tables(list(ref.get("obstacles", [])), (0.0, 1.0, 0.0, 1.0), r,
                              field="reference.obstacles")
    bounds = ref.get("bounds") or default_bounds([ref["start"], ref["goal"]], probe.keep_outs)
    return Field(probe.keep_outs, tuple(bounds), r)  # type: ignore[arg-type]


def parse_plan(ref: dict[str, Any], robot: str) -> dict[str, Any]:
    """Check a plan reference table (keys already checked), in place; returns it.

    Raises:
        ValidationError: A missing start or goal, a bad value (naming
            ``reference.<key>``), a start or goal inside a keep-out or outside the bounds.
    """
    for k in ("start", "goal"):
        if ref.get(k) is None:
            raise ValidationError(f"reference.{k}", "required: [x, y, theta] (m, m, rad)")
        ref[k] = _pose(f"reference.{k}", ref[k])
    if not isinstance(ref.get("obstacles", []), list):
        raise ValidationError("reference.obstacles", "expected an array of keep-out tables")
    if ref.get("bounds") is not None:
        b = check_finite("reference.bounds", ref["bounds"])
        if b.shape != (4,):
            raise ValidationError("reference.bounds", "expected [x_min, x_max, y_min, y_max]")
        ref["bounds"] = [float(v) for v in b]
    for k, kind in (("seed", "an integer >= 0"), ("iterations", "an integer >= 1")):
        v = ref.get(k, PLAN_DEFAULTS[k])
        if not isinstance(v, int) or isinstance(v, bool) or v < (0 if k == "seed" else 1):
            raise ValidationError(f"reference.{k}", f"expected {kind}, got {v!r}")
    for k in ("time_limit", "robot_radius", "turning_radius"):
        v = ref.get(k)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))
                              or not np.isfinite(v) or v < 0 or (v == 0 and k != "robot_radius")):
            raise ValidationError(f"reference.{k}", f"expected a number > 0, got {v!r}")
    if ref.get("planner", "rrtstar") not in PLANNERS:
        raise unknown_name("reference.planner", str(ref["planner"]), PLANNERS)
    if ref.get("max_rate") is not None:
        r = check_finite("reference.max_rate", ref["max_rate"])
        if r.shape != (2,) or np.any(r <= 0):
            raise ValidationError("reference.max_rate", "expected [a_mu, a_omega] > 0")
        ref["max_rate"] = [float(v) for v in r]
    f = _field(ref, robot)  # checks the keep-out tables, the bounds and the radius
    try:
        f.check_pose("start", ref["start"])
        f.check_pose("goal", ref["goal"])
    except ValidationError as exc:
        raise ValidationError(f"reference.{exc.field}", str(exc).split(": ", 1)[1]) from exc
    return ref


def _key(ref: Mapping[str, Any], robot: str, dt: float) -> str:
    own = {k: ref.get(k, PLAN_DEFAULTS[k]) for k in PLAN_DEFAULTS}
    try:
        ompl = importlib.metadata.version("ompl")
    except importlib.metadata.PackageNotFoundError:
        ompl = "none"
    code = hashlib.sha256((inspect.getsource(sampling) + inspect.getsource(field_module))
                          .encode()).hexdigest()
    text = json.dumps({"plan": own, "robot": robot, "dt": float(dt), "ompl": ompl,
                       "code": code}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


_META = ("length", "raw_length", "planning_time", "iterations", "planner",
         "turning_radius", "seed")


def _read_cached(path: Path) -> PlannedPath | None:
    """The planner's path cached in ``path``, or ``None`` (missing, partial or foreign)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            xyt = np.array(z["xytheta"], dtype=float)
        if xyt.ndim != 2 or xyt.shape[1] != 3 or len(xyt) < 2 or set(meta) != set(_META):
            return None
        return PlannedPath(xyt, float(meta["length"]), float(meta["raw_length"]),
                           float(meta["planning_time"]), int(meta["iterations"]),
                           str(meta["planner"]), float(meta["turning_radius"]),
                           int(meta["seed"]))
    except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile):
        return None


def _write_cached(path: Path, p: PlannedPath) -> None:
    buf = io.BytesIO()
    np.savez(buf, xytheta=p.xytheta,
             meta=np.array(json.dumps({k: getattr(p, k) for k in _META})))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_file(path, buf.getvalue())
    except OSError:  # a read-only cache: plan again next time
        pass


def planned(ref: Mapping[str, Any], robot: str, dt: float) -> Plan:
    """The plan of a (parsed) plan reference table for ``robot`` at period ``dt`` (s).

    Cached per process by the table's content (module docstring).
    """
    key = _key(ref, robot, dt)
    with _LOCK:
        if key not in _PLANS:
            p = {k: ref.get(k, v) for k, v in PLAN_DEFAULTS.items()}
            file = cache_root() / "plans" / f"{key}.npz"
            cached = _read_cached(file)
            out = plan(_field(ref, robot), p["start"], p["goal"], get_robot(robot),
                       seed=p["seed"], time_limit=float(p["time_limit"]),
                       iterations=p["iterations"], planner=p["planner"],
                       turning_radius=p["turning_radius"], dt=dt, max_rate=p["max_rate"],
                       path=cached)
            if cached is None:
                _write_cached(file, out.path)
            _PLANS[key] = out
        return _PLANS[key]


def plan_table(p: Plan, steps: pd.DataFrame, runs: pd.DataFrame) -> pd.DataFrame:
    """The plan and its tracking, one row per run (:data:`PLAN_TABLE_COLUMNS`).

    ``clearance_min_m`` is the smallest distance (m) of a tracked position to a keep-out
    grown by its margin (< 0: inside; the robot's radius not subtracted), over every step;
    ``goal_error_m`` the distance of the last recorded position to the goal.

    Args:
        p: The plan.
        steps: The experiment's step table (``run_id``, ``label``, ``t``, ``x``, ``y``).
        runs: Its run table (``run_id``, ``e_p_rmse``).
    """
    goal = np.asarray(p.reference.xytheta[-1, :2])
    rmse = dict(zip(runs["run_id"], runs["e_p_rmse"], strict=True))
    rows = []
    for run_id, r in steps.groupby("run_id", sort=False):
        xy = r[["x", "y"]].to_numpy()
        t = r["t"].to_numpy()
        cl = (min(float(np.min(k.distance(xy, t))) for k in p.field.keep_outs)
              if p.field.keep_outs else float("inf"))
        rows.append({"label": r["label"].iloc[0], "run_id": run_id,
                     "planning_time_s": p.path.planning_time,
                     "path_length_m": p.path.length, "e_p_rmse": rmse.get(run_id, np.nan),
                     "clearance_min_m": cl,
                     "goal_error_m": float(np.hypot(*(xy[-1] - goal)))})
    return pd.DataFrame(rows, columns=list(PLAN_TABLE_COLUMNS))


def plan_markdown(table: pd.DataFrame) -> str:
    """:func:`plan_table` as Markdown (lengths in m, clearances and errors in mm)."""
    head = ("| label | planning time [s] | path length [m] | e_p RMSE [mm] | "
            "min clearance [mm] | goal error [mm] |\n|---|---|---|---|---|---|\n")
    rows = [f"| {r.label} | {r.planning_time_s:.2f} | {r.path_length_m:.3f} | "
            f"{1e3 * r.e_p_rmse:.2f} | {1e3 * r.clearance_min_m:.1f} | "
            f"{1e3 * r.goal_error_m:.2f} |" for r in table.itertuples()]
    return head + "\n".join(rows) + "\n"


def plan_outputs(p: Plan, steps: pd.DataFrame, runs: pd.DataFrame, runs_dir: Any,
                 title: str) -> tuple[dict[str, Any], str, Callable[[Path], list[Path]]]:
    """The files of a planned experiment, its table's Markdown and its figure writer.

    Files: ``plan.csv`` (:func:`plan_table`), ``plan.md`` and ``plan_reference.csv`` (the
    plan as ``gmpc run --reference file:PATH`` reads it). The writer draws, into a
    figures folder, ``plan.png``/``.svg`` (the field, the plan and the tracked paths) and
    ``plan.gif`` (the first successful run; :func:`analysis.animate.animate_run`), and
    returns their paths.
    """
    table = plan_table(p, steps, runs)
    md = plan_markdown(table)
    files: dict[str, Any] = {
        "plan.csv": lambda path: table.to_csv(path, index=False),
        "plan.md": f"# {title}: the plan and its tracking\n\n{md}",
        "plan_reference.csv": lambda path: write_plan(p, path),
    }
    ok = [r for r, s in zip(runs["run_id"], runs["status"], strict=True) if s == "ok"]

    def draw(folder: Path) -> list[Path]:
        if not len(steps):
            return []
        fig = figure_paths(steps, figure_title(title, "Field, plan and tracked paths"),
                           obstacles=list(p.field.keep_outs))
        out = save_figure(fig, folder / "plan")
        if ok:
            out.append(animate_run(Path(runs_dir) / ok[0], folder / "plan.gif", frames=80,
                                   dpi=60, progress=False))
        return out

    return files, md, draw
