"""The experiment schema: a TOML file parsed, validated at load and expanded into runs.

An experiment file (``experiments/<name>.toml``) says *what* to run; this module validates
every key at load and turns it into one :class:`RunTask` per (controller variant, seed).
:mod:`analysis.runner` executes the tasks, :mod:`analysis.store` keeps their folders.
Schema (every key optional unless marked; an unknown key is a
:class:`~gmpc.errors.ValidationError` naming it and the nearest valid key)::

    name = "fig6"                     # default: the file name
    title = "Monte Carlo circle"      # report title
    paper = "Fig. 6"                  # what it reproduces
    description = "..."
    robot = "turtlebot3"              # limits and default spec robot
    dt = 0.02                         # s; default 1 / robot rate (a file's t spacing);
                                      # a spec's dt overrides

    [reference]                       # required
    kind = "circle"                   # circle | butterfly | pose_regulation | file | plan
    duration = 20.0                   # s (or steps = 1000); butterfly: one period
    mu = 0.15                         # circle: m/s; omega (rad/s); start = [x, y, θ]
    # butterfly: scale (m), period (s), start, official_feedforward (bool: the official
    # code's zero-first, one-sample-lagged inputs); pose_regulation: goal = [x, y, θ]
    # file: path = "lemniscate.csv" (relative to this TOML), a CSV or parquet file of
    # t, x, y, theta (poses) or t, mu, omega (inputs), read as `gmpc run --reference
    # file:PATH` reads it; start = [x, y, θ] for an inputs file; duration / steps
    # default to the whole file, whose t spacing is the period
    # plan: start, goal, obstacles (keep-out tables), bounds, seed, iterations, ... planned
    # through the keep-outs with OMPL (extra 'planning'; analysis.plan_reference)

    [plant]
    kind = "kinematic"                # kinematic | mujoco (CLI --plant overrides)
    kinematic = { twist_noise_std = [0.0, 0.0, 0.0], delay = 0 }
    mujoco = { model_params = { friction = 0.8 } }

    [start]                           # default: the reference's first pose
    x = { uniform = [-0.2, 0.0] }     # number, "expression" ("-pi/6"),
    y = { uniform = [-0.2, 0.0] }     # { uniform = [lo, hi] } or { normal = [mean, std] }
    theta = { uniform = ["-pi/6", 0.0] }
    relative = false                  # true: offset in the reference's start frame
    # or: pose = [-0.06, -0.06, 0.0]
    # or a start set, one run per pose (seeds default to 0 .. n-1, one per start):
    # poses = [[-0.1, 0.0, 0.0], [0.0, -0.1, 0.3]]
    # grid = { x = { linspace = [-0.1, 0.1, 3] }, theta = [0.0, 0.5] }   # a product
    offset = 0.0                      # m added to every start's x and y (chaos checks:
                                      # `gmpc experiment NAME --perturb-start 1e-9`)

    seeds = 50                        # count (0 .. n-1) or a list; seed = start sample
                                      # and plant noise; default 1
    [[controllers]]                   # required, one or more
    label = "GMPC"                    # unique; default the controller name
    controller = "gmpc"               # gmpc | nmpc_euler | nmpc_lie | fbc | dfl
    preset = "official"               # MPC: a Spec preset
    scheme = "improved"               # MPC: any Spec field (dt also for feedback laws)
    options = { strict = false }      # keyword arguments of the controller
    sweep = { horizon = [5, 10] }     # a sweep of this controller only

    [sweep]                           # a grid over any key, named by its dotted path
    horizon = [5, 10, 20]             # a Spec field of every MPC controller
    "start.pose.1" = [-0.1, 0.1]      # the experiment's own tables (every controller)
    "reference.mu" = { linspace = [0.1, 0.2, 3] }   # see analysis.sweep for the forms
    # also "Q.0", "constraints.2.radius" (inside every MPC spec, resolved),
    # "plant.kinematic.delay", "start.x.uniform.1"; a [[controllers]] table may set
    # "Q.0" = 1e4 the same way

    [report]
    group_by = ["label"]              # summary groups (mean ± std over the rest)
    metrics = ["e_p_rmse", ...]       # summary.md columns
    figures = ["paths", "errors", "inputs", "controller_time", "ablation"]
    ss_last = 2.0                     # s, steady-state window
    converge_e_p = 0.01               # m, convergence thresholds
    converge_e_R = 0.05               # rad
    log_errors = false
    ablation_axes = ["horizon"]       # ablation figure panels; default the sweep axes
    ablation_metric = "e_p_rmse"     # or a list: one row of panels per metric
    ablation_hue = "scheme"
    [[report.claims]]                 # checked in the report
    text = "improved beats naive"
    metric = "e_p_ss"
    lhs = "GMPC improved"             # controller labels
    op = "<"
    rhs = "GMPC naive"                # a label, or a number (a threshold)
    factor = 1.0                      # optional: holds if lhs op factor * rhs

    [quick]                           # overrides for --quick (same keys as the top level)
    seeds = 4
    reference = { duration = 10.0 }

In Python, ``reference`` may also be a :class:`~gmpc.references.Reference` or a callable
``dt -> Reference`` (:mod:`analysis.reference_sources`). A file's or an object's content
hash is part of each run's task, so resume redoes the runs of a changed file.

Runs are deterministic given their task: the start pose is drawn from
``numpy.random.default_rng(seed)`` (the same for every controller: paired comparisons),
the plant noise is seeded with ``seed``, and controllers are reused across runs only when
their solver keeps no state between runs (see :data:`REUSABLE_SOLVERS`).
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import hashlib
import itertools
import json
import math
import re
import threading
import tomllib
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

import problems
from analysis import fingerprint, learning, mismatch
from analysis.figure_kinds import FIGURE_KINDS
from analysis.grid import SPEC_FIELDS, axis_values, expand_grid, number
from analysis.paths import EXPERIMENT_ROOTS, check_root, normalize, set_path
from analysis.plan_reference import PLAN_KEYS, parse_plan, planned
from analysis.reference_sources import (
    GENERATED,
    REFERENCE_PARAMS,
    ReferenceSource,
    build_reference,
    file_sha256,
    plain,
    reference_sha256,
)
from analysis.tables import (
    DESCRIPTOR_COLUMNS,
    METRIC_COLUMNS,
    SUMMARY_METRICS,
)
from gmpc.budget import check_experiment_steps, check_runs, check_steps
from gmpc.controllers import FEEDBACK, MPC, controller_names
from gmpc.errors import (
    ValidationError,
    check_numbers,
    check_positive,
    read_text,
    unknown_name,
)
from gmpc.kinds import keep_outs_of as obstacles_of
from gmpc.kinds import parse as parse_constraints
from gmpc.kinds.keepout import check_start
from gmpc.lie import se2
from gmpc.reference_files import read_reference
from gmpc.references import Reference, circle
from gmpc.robots import get_robot
from gmpc.spec import PRESETS, Spec, parse_toml

__all__ = ["EXPERIMENTS_DIR", "Experiment", "Variant", "RunTask", "ReportConfig",
           "list_experiments", "load_experiment", "build_reference", "evaluate_claims",
           "code_fingerprint", "study_runner"]

#: Where experiment names are looked up.
EXPERIMENTS_DIR = Path(__file__).resolve().parents[1] / "experiments"

TOP_KEYS = ("name", "title", "paper", "description", "robot", "dt", "reference", "plant",
            "start", "seeds", "controllers", "sweep", "report", "quick")
#: Reference kinds of an experiment: the generators, a file, a Python object, a plan
#: (:mod:`analysis.plan_reference`).
REFERENCE_KINDS = (*GENERATED, "file", "object", "plan")
#: Keys of a ``file`` / ``object`` reference table (besides ``kind``).
FILE_KEYS = ("path", "duration", "steps", "start")
OBJECT_KEYS = ("object", "duration", "steps")
PLANT_KINDS = ("kinematic", "mujoco")
KINEMATIC_KEYS = ("twist_noise_std", "delay", "gain", "input_lag", "obstacles")
MUJOCO_KEYS = ("model_params",)
START_KEYS = ("pose", "poses", "grid", "x", "y", "theta", "relative", "offset")
ENTRY_KEYS = ("label", "controller", "preset", "options", "sweep")
REPORT_KEYS = ("group_by", "metrics", "figures", "ss_last", "converge_e_p", "converge_e_R",
               "log_errors", "ablation_axes", "ablation_metric", "ablation_hue", "claims")
CLAIM_KEYS = ("text", "metric", "lhs", "op", "rhs", "factor")
CLAIM_OPS = ("<", "<=", ">", ">=")
_MERGEABLE = {("reference",), ("plant",), ("plant", "kinematic"), ("plant", "mujoco"),
              ("plant", "mujoco", "model_params"), ("start",), ("sweep",), ("report",)}


# ---------------------------------------------------------------------- validation
def _check_keys(where: str, table: Mapping[str, Any], valid: Sequence[str]) -> None:
    for key in table:
        if key not in valid:
            close = difflib.get_close_matches(str(key), list(valid), n=1)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            path = f"{where}.{key}" if where else str(key)
            raise ValidationError(path, f"unknown key; valid: {', '.join(valid)}.{hint}")


def _table(where: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise ValidationError(where, f"expected a table, got {value!r}")
    return dict(value)


def _str(where: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise ValidationError(where, f"expected a non-empty string, got {value!r}")
    return value


def _pose(where: str, value: Any) -> tuple[float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ValidationError(where, f"expected [x, y, theta], got {value!r}")
    x, y, th = (number(f"{where}[{i}]", v) for i, v in enumerate(value))
    return (x, y, th)


def _controller_options(where: str, name: str, mpc: bool, options: dict[str, Any]
                        ) -> dict[str, Any]:
    """Check a controller's ``options`` at load: names it takes, values of the right kind.

    The accepted names are the controller's keyword arguments (:class:`~gmpc.controllers.MPC`
    without ``spec``, ``reference`` and ``problem``; a feedback law's gains etc.). A feedback
    law is built once on a one-step reference to check the values; an MPC option whose
    default is a boolean must be ``true``/``false``, ``time_budget_s`` a number > 0.
    """
    import inspect


    cls: type = MPC if mpc else FEEDBACK[name]
    params = {k: p for k, p in inspect.signature(cls).parameters.items()
              if k not in ("spec", "reference", "problem")
              and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)}
    for key, value in options.items():
        if key not in params:
            close = difflib.get_close_matches(str(key), list(params), n=1)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            raise ValidationError(f"{where}.{key}", f"{name!r} takes no option {key!r}; valid: "
                                  f"{', '.join(params) or 'none'}.{hint}")
        default = params[key].default
        if isinstance(default, bool) and not isinstance(value, bool):
            raise ValidationError(f"{where}.{key}", f"must be true or false, got {value!r}")
        if key == "time_budget_s":
            check_positive(f"{where}.{key}", value)
    if not mpc:
        try:
            cls(circle(steps=1), **options)
        except ValidationError as exc:
            raise ValidationError(where, str(exc)) from exc
        except (TypeError, ValueError) as exc:
            raise ValidationError(where, f"{type(exc).__name__}: {exc}") from exc
    return options


def _merge(base: Mapping[str, Any], over: Mapping[str, Any],
           path: tuple[str, ...] = ()) -> dict[str, Any]:
    """Deep-merge ``over`` into ``base`` for the tables of :data:`_MERGEABLE`.

    Other values (lists, sweep axes, start coordinates) are replaced.
    """
    out = copy.deepcopy(dict(base))
    for k, v in over.items():
        sub = path + (k,)
        if sub in _MERGEABLE and isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = _merge(out[k], v, sub)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _slug(text: str) -> str:
    s = re.sub(r"[^A-Za-z0-9.+]+", "-", text).strip("-").lower()
    return s or "run"


# ---------------------------------------------------------------------- references
_local = threading.local()


def _cache(name: str, maxsize: int) -> OrderedDict[str, Any]:
    cache = getattr(_local, name, None)
    if cache is None:
        cache = OrderedDict()
        setattr(_local, name, cache)
    while len(cache) > maxsize:
        cache.popitem(last=False)
    return cache


def _reference(ref: Mapping[str, Any]) -> Reference:
    """:func:`~analysis.reference_sources.build_reference`, cached per thread by content."""
    key = json.dumps(plain(ref), sort_keys=True, default=str)
    cache = _cache("references", 32)
    if key not in cache:
        cache[key] = build_reference(ref)
    cache.move_to_end(key)
    return cache[key]


# ---------------------------------------------------------------------- tasks
@dataclass(frozen=True)
class Variant:
    """One controller configuration of an experiment (a controller entry × a grid point).

    Attributes:
        index: Position in the experiment (orders tables and legends).
        label: Unique label (entry label, plus ``axis=value`` for swept entries).
        controller: Controller name for :func:`~gmpc.controllers.make_controller`.
        spec: Resolved :class:`~gmpc.spec.Spec` as a dict (``None`` for feedback laws).
        options: Controller keyword arguments.
        params: Sweep axis -> value of this grid point.
        dt: Control period (s).
        reference: The parsed ``[reference]`` table of this grid point (the experiment's
            unless a ``reference.*`` axis changes it).
        start: The parsed ``[start]`` table of this grid point.
        plant: The parsed ``[plant]`` table of this grid point.
        slug: Filesystem-safe form of the label (the run ids' prefix).

    """

    index: int
    label: str
    controller: str
    spec: dict[str, Any] | None
    options: dict[str, Any]
    params: dict[str, Any]
    dt: float
    reference: dict[str, Any] = field(default_factory=dict)
    start: dict[str, Any] = field(default_factory=dict)
    plant: dict[str, Any] = field(default_factory=dict)
    slug: str = ""


@dataclass(frozen=True)
class RunTask:
    """Everything one run needs; picklable, JSON-able, deterministic.

    Attributes:
        run_id: Unique, filesystem-safe id (``<label slug>__s<seed>``).
        experiment: Experiment name.
        label: Variant label.
        variant: Variant index.
        controller: Controller name.
        spec: Resolved spec dict (``None`` for feedback laws).
        options: Controller keyword arguments.
        reference: Resolved reference table (``kind``, ``dt``, ``steps``, parameters; a
            file's or a Python object's content hash ``sha256``, see
            :mod:`analysis.reference_sources`).
        robot: Robot name.
        plant: ``{"kind": ..., **options}``.
        start: Start pose ``(x, y, θ)`` (m, m, rad).
        seed: Seed of the start sample and the plant noise.
        params: Sweep axis -> value.

    """

    run_id: str
    experiment: str
    label: str
    variant: int
    controller: str
    spec: dict[str, Any] | None
    options: dict[str, Any]
    reference: dict[str, Any]
    robot: str
    plant: dict[str, Any]
    start: tuple[float, float, float]
    seed: int
    params: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (lists for tuples; a Python reference object by its description)."""
        d = {f.name: copy.deepcopy(getattr(self, f.name)) for f in dataclasses.fields(self)}
        d["start"] = list(self.start)
        d["reference"] = plain(self.reference)
        return d

    @property
    def code(self) -> dict[str, str]:
        """The code this run depends on (:func:`code_fingerprint`).

        The package version, a hash of the sources of the runner's import closure and a
        hash of the dependencies' versions.
        """
        spec = self.spec or {}
        return code_fingerprint(spec.get("formulation"), spec.get("backend"),
                                self.plant["kind"])

    @property
    def hash(self) -> str:
        """Content hash of the task and of :attr:`code`.

        A stored run is reused only if its task hash matches, so a run made by other code
        (another version, changed sources) or from another reference (a file or object
        reference enters by its content hash) is redone, never reused.
        """
        text = json.dumps({**self.to_dict(), "code": self.code}, sort_keys=True, default=str)
        return hashlib.sha1(text.encode()).hexdigest()[:16]

    def meta(self) -> dict[str, Any]:
        """Metadata stored on the run's record."""
        return {"run_id": self.run_id, "experiment": self.experiment, "label": self.label,
                "variant": self.variant, "seed": self.seed, "plant_kind": self.plant["kind"],
                "params": dict(self.params), "task_hash": self.hash}

    def failure_meta(self) -> dict[str, Any]:
        """:meth:`meta` plus what the record would have said about the run."""
        spec = self.spec or {}
        name = (f"{spec['formulation']}/{spec['scheme']}" if self.spec else self.controller)
        return {**self.meta(), "controller": name, "spec": self.spec,
                "backend": spec.get("backend"), "solver": spec.get("solver"),
                "robot": self.robot, "reference": self.reference["kind"],
                "reference_params": plain(self.reference), "dt": self.reference["dt"],
                "start": list(self.start)}


def code_fingerprint(formulation: str | None = None, backend: str | None = None,
                     plant: str = "kinematic") -> dict[str, str]:
    """The code a run depends on: :func:`analysis.fingerprint.code_fingerprint`.

    The import closure of the runner (every module of gmpc, problems, dm_tasks and
    analysis a run can execute, found by following its imports) and the versions of the
    dependencies it imports. The arguments are accepted for callers that name a task's
    parts; every task gets the fingerprint of the whole closure (a formulation reaches
    the others through the registry, so none can be left out safely).
    """
    return dict(fingerprint.code_fingerprint())


# ---------------------------------------------------------------------- experiments
@dataclass(frozen=True)
class ReportConfig:
    """The ``[report]`` table (see the module docstring)."""

    group_by: tuple[str, ...] = ("label",)
    metrics: tuple[str, ...] = SUMMARY_METRICS
    figures: tuple[str, ...] | None = None
    ss_last: float = 2.0
    converge_e_p: float = 0.01
    converge_e_R: float = 0.05
    log_errors: bool = False
    ablation_axes: tuple[str, ...] | None = None
    ablation_metrics: tuple[str, ...] = ("e_p_rmse",)
    ablation_hue: str | None = None
    claims: tuple[dict[str, Any], ...] = ()


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _start_set(start: Mapping[str, Any]) -> list[list[float | None]] | None:
    """The poses of a start *set* (``poses`` or ``grid``), else None.

    A grid is the cartesian product of its coordinates, the last varying fastest;
    a coordinate it leaves out is ``None`` (the reference start's, or 0 if relative).
    """
    if "poses" in start:
        return [list(q) for q in start["poses"]]
    if "grid" in start:
        g = start["grid"]
        axes = [g.get(c, [None]) for c in ("x", "y", "theta")]
        return [list(q) for q in itertools.product(*axes)]
    return None


def _axes(where: str, table: Mapping[str, Any]) -> dict[str, list[Any]]:
    """Sweep axes by their normalized paths; two spellings of one path are an error."""
    out: dict[str, list[Any]] = {}
    spelled: dict[str, str] = {}
    for a, v in table.items():
        path = normalize(a, f"{where}.{a}")
        if path in out:
            raise ValidationError(f"{where}.{a}", f"the same axis as {spelled[path]!r}; "
                                                  "give it once")
        out[path], spelled[path] = axis_values(a, v), a
    return out


def _is_spec(path: str) -> bool:
    """Whether a (normalized) path sets a spec field rather than an experiment table."""
    return path.split(".")[0] in SPEC_FIELDS


def _axis_keys(axis: str, values: Sequence[Any]) -> list[str]:
    """The paths an axis sets: its own name, or the keys of its joint tables."""
    if values and isinstance(values[0], Mapping):
        return sorted({normalize(k) for v in values for k in v})
    return [normalize(axis)]


def _start_count(start: Mapping[str, Any]) -> int | None:
    """Number of starts of a start set, else None."""
    poses = _start_set(start)
    return None if poses is None else len(poses)


class Experiment:
    """A parsed, validated experiment file.

    Build with :meth:`from_dict`, :meth:`from_toml` or :func:`load_experiment`; derive
    variants with :meth:`with_overrides` and :meth:`quick_version`.

    Attributes:
        name: Experiment name.
        title: Report title.
        paper: What it reproduces (e.g. ``Fig. 6``).
        description: Free text for the report.
        robot: Robot name.
        dt: Default control period (s).
        reference: Reference table without ``dt`` / ``steps`` (``kind``, ``duration`` or
            ``steps``, parameters).
        plant: ``kind`` and per-kind options.
        start: Start table.
        seeds: Seeds.
        report: :class:`ReportConfig`.
        quick: Quick-mode overrides.
        source: Where it came from (path or text).

    """

    def __init__(self, data: Mapping[str, Any], source: str = "") -> None:

        data = dict(data)
        _check_keys("", data, TOP_KEYS)
        self.source = source
        src = Path(source) if source and not source.startswith("<") else None
        #: Folder a relative ``reference.path`` is resolved against: the TOML's, else cwd.
        self.base_dir = src.parent if src is not None and src.suffix == ".toml" else Path.cwd()
        self._files: dict[str, tuple[float, int, str]] = {}
        self.name = _str("name", data.get("name", "experiment"))
        if not re.fullmatch(r"[A-Za-z0-9_.+-]+", self.name):
            raise ValidationError("name", f"{self.name!r}: use letters, digits, _ . + -")
        self.title = str(data.get("title", self.name))
        self.paper = str(data.get("paper", ""))
        self.description = str(data.get("description", ""))
        self.robot = get_robot(data.get("robot", "turtlebot3")).name
        data["reference"] = self._normalize_reference(data.get("reference"))
        self.reference = self._parse_reference(copy.deepcopy(data["reference"]))
        if self.reference["kind"] == "file":  # kept absolute: copies need no base folder
            data["reference"]["path"] = self.reference["path"]
        self.dt = check_positive("dt", data["dt"]) if "dt" in data else self._default_dt()
        self.plant = self._parse_plant(_table("plant", data.get("plant", {})))
        self.start = self._parse_start(_table("start", data.get("start", {})))
        self.seeds = self._parse_seeds(data.get("seeds", 1))
        n_starts = _start_count(self.start)
        if n_starts is not None and "seeds" not in data:
            self.seeds = tuple(range(n_starts))  # one run per start of the set
        elif n_starts is not None and len(self.seeds) != n_starts:
            raise ValidationError("seeds", f"the start set has {n_starts} poses: give "
                                           f"{n_starts} seeds (one per start) or leave seeds "
                                           f"out, got {len(self.seeds)}")
        self.sweep = _axes("sweep", _table("sweep", data.get("sweep", {})))
        self._entries = self._parse_entries(data.get("controllers"))
        self._data = copy.deepcopy(data)
        self._data["name"] = self.name
        self._variants = self._expand()
        self._check_plant_obstacles()
        self._check_work()
        self.report = self._parse_report(_table("report", data.get("report", {})))
        self.quick = _table("quick", data.get("quick", {}))
        _check_keys("quick", self.quick, [k for k in TOP_KEYS if k not in ("name", "quick")])
        if self.quick:
            self.quick_version()  # validate the quick variant now

    def _check_work(self) -> None:
        """Bounded work (:mod:`gmpc.budget`): each run's length and the whole experiment."""
        field = "reference.steps" if "steps" in self.reference else "reference.duration"
        total = 0
        for v in self._variants:
            steps = self.reference_table(v.dt, v.reference)["steps"]
            check_steps(field, steps, v.dt)
            total += steps * len(self.seeds)
        check_experiment_steps("seeds", len(self._variants) * len(self.seeds), total)

    # -------------------------------------------------------------- parsing
    @staticmethod
    def _normalize_reference(ref: Any) -> dict[str, Any]:
        """The ``reference`` value as a table (a Reference or a callable: an ``object``)."""
        if ref is None:
            raise ValidationError("reference", "required: a table (kind = circle, butterfly, "
                                               "pose_regulation or file), a Reference or a "
                                               "callable of dt returning one")
        if isinstance(ref, (Reference, ReferenceSource)) or (callable(ref) and not isinstance(
                ref, Mapping)):
            ref = {"kind": "object", "object": ref}
        ref = _table("reference", ref)
        if ref.get("kind") == "object" and "object" in ref and not isinstance(
                ref["object"], ReferenceSource):
            ref["object"] = ReferenceSource(ref["object"], "reference.object")
        return ref

    def _file_info(self, path: str) -> tuple[float, int, str]:
        """``(dt, steps, sha256)`` of a reference file, read once per experiment."""
        if path not in self._files:
            sha = file_sha256(path)
            try:
                ref = read_reference(path)
            except ValidationError as exc:
                raise ValidationError("reference.path", str(exc)) from exc
            self._files[path] = (ref.dt, ref.steps, sha)
        return self._files[path]

    def _default_dt(self) -> float:
        """The default period (s): a file's ``t`` spacing, a Reference's, or the robot's."""
        kind = self.reference["kind"]
        if kind == "file":
            return self._file_info(self.reference["path"])[0]
        if kind == "object" and isinstance(self.reference["object"].source, Reference):
            return self.reference["object"].source.dt
        return get_robot(self.robot).dt

    def _parse_reference(self, ref: dict[str, Any]) -> dict[str, Any]:
        if "kind" not in ref:
            raise ValidationError("reference.kind", "required: one of "
                                                    f"{', '.join(REFERENCE_KINDS)}")
        kind = ref["kind"]
        if kind not in REFERENCE_KINDS:
            raise unknown_name("reference.kind", kind, REFERENCE_KINDS)
        own = {"file": FILE_KEYS, "object": OBJECT_KEYS, "plan": PLAN_KEYS}.get(kind) or (
            "duration", "steps", *REFERENCE_PARAMS[kind])
        _check_keys("reference", ref, ["kind", *own])
        if "duration" in ref and "steps" in ref:
            raise ValidationError("reference.duration", "give duration (s) or steps, not both")
        if "duration" in ref:
            check_positive("reference.duration", ref["duration"])
        elif "steps" in ref:
            check_positive("reference.steps", ref["steps"], integer=True)
        elif kind in ("circle", "pose_regulation"):
            raise ValidationError("reference.duration", "required (s), or steps")
        for k in ("mu", "omega", "scale", "period"):
            if k in ref:
                ref[k] = number(f"reference.{k}", ref[k])
        for k in ("start", "goal"):
            if k in ref:
                ref[k] = list(_pose(f"reference.{k}", ref[k]))
        if kind == "butterfly":
            if not isinstance(ref.get("official_feedforward", False), bool):
                raise ValidationError("reference.official_feedforward", "expected true or false")
            check_positive("reference.scale", ref.get("scale", 0.2))
            check_positive("reference.period", ref.get("period", 50.0))
        if kind == "file":
            if "path" not in ref:
                raise ValidationError("reference.path", "required: a CSV or parquet file of "
                                                        "t, x, y, theta (poses) or t, mu, omega "
                                                        "(inputs), relative to the TOML file")
            path = Path(_str("reference.path", ref["path"])).expanduser()
            path = (path if path.is_absolute() else self.base_dir / path).resolve()
            ref["path"] = str(path)
            ref["sha256"] = self._file_info(str(path))[2]
            if "start" in ref:  # an inputs file's start pose: checked by reading it once
                try:
                    read_reference(path, start=ref["start"])
                except ValidationError as exc:
                    raise ValidationError("reference.start", str(exc)) from exc
        if kind == "plan":
            parse_plan(ref, self.robot)
        if kind == "object" and "object" not in ref:
            raise ValidationError("reference.object", "required: a Reference or a callable "
                                                      "of dt returning one")
        return ref

    @staticmethod
    def _parse_plant(plant: dict[str, Any]) -> dict[str, Any]:
        _check_keys("plant", plant, ("kind",) + PLANT_KINDS)
        kind = plant.get("kind", "kinematic")
        if kind not in PLANT_KINDS:
            raise unknown_name("plant.kind", kind, PLANT_KINDS)
        kin = _table("plant.kinematic", plant.get("kinematic", {}))
        _check_keys("plant.kinematic", kin, KINEMATIC_KEYS)
        if "delay" in kin and (isinstance(kin["delay"], bool) or not isinstance(
                kin["delay"], int) or kin["delay"] < 0):
            raise ValidationError("plant.kinematic.delay", "must be an integer >= 0")
        if "obstacles" in kin:
            obstacles = kin["obstacles"]
            if not isinstance(obstacles, list):
                raise ValidationError("plant.kinematic.obstacles", "expected an array of "
                                                                   "obstacle tables")
            for j, ob in enumerate(obstacles):
                where = f"plant.kinematic.obstacles[{j}]"
                try:
                    decl = parse_constraints([ob])
                except ValidationError as exc:  # name the entry, not a spec's constraints
                    key = exc.field.rsplit(".", 1)[-1] if "." in exc.field else "kind"
                    raise ValidationError(f"{where}.{key}",
                                          str(exc)[len(exc.field) + 2:]) from None
                if not obstacles_of(decl):
                    raise ValidationError(f"{where}.kind", "only obstacle entries (kind = "
                                                           "'obstacle') in a plant")
        if "twist_noise_std" in kin:
            std = check_numbers("plant.kinematic.twist_noise_std", kin["twist_noise_std"])
            if std.shape not in ((), (1,), (3,)) or np.any(std < 0):
                raise ValidationError("plant.kinematic.twist_noise_std",
                                      "a number or 3 numbers (v_x, v_y, ω), each >= 0")
        muj = _table("plant.mujoco", plant.get("mujoco", {}))
        _check_keys("plant.mujoco", muj, MUJOCO_KEYS)
        if muj.get("model_params"):
            from dm_tasks.models import ModelParams
            from dm_tasks.official import OfficialParams

            fields = dict.fromkeys(f.name for cls in (ModelParams, OfficialParams)
                                   for f in dataclasses.fields(cls))  # per robot kind
            mp = _table("plant.mujoco.model_params", muj["model_params"])
            _check_keys("plant.mujoco.model_params", mp, list(fields))
            for k, v in mp.items():  # every field is a number or a list of numbers
                check_numbers(f"plant.mujoco.model_params.{k}", v)
        return {"kind": kind, "kinematic": kin, "mujoco": muj}

    @staticmethod
    def _parse_start(start: dict[str, Any]) -> dict[str, Any]:
        _check_keys("start", start, START_KEYS)
        given = [k for k in ("pose", "poses", "grid") if k in start]
        coords = [c for c in ("x", "y", "theta") if c in start]
        if len(given) > 1 or (given and coords):
            raise ValidationError(f"start.{given[-1]}", "give one of pose, poses, grid or "
                                                        "x / y / theta")
        if "pose" in start:
            start["pose"] = list(_pose("start.pose", start["pose"]))
        if "poses" in start:
            poses = start["poses"]
            if not isinstance(poses, (list, tuple)) or not poses:
                raise ValidationError("start.poses", "expected a non-empty list of poses "
                                                     "[[x, y, theta], ...]")
            start["poses"] = [list(_pose(f"start.poses.{i}", q)) for i, q in enumerate(poses)]
            check_runs("start.poses", len(start["poses"]))
        if "grid" in start:
            grid = _table("start.grid", start["grid"])
            _check_keys("start.grid", grid, ("x", "y", "theta"))
            if not grid:
                raise ValidationError("start.grid", "give the values of x, y and/or theta")
            for c, v in grid.items():
                vals = axis_values(f"start.grid.{c}", v)
                grid[c] = [number(f"start.grid.{c}.{i}", x) for i, x in enumerate(vals)]
            check_runs("start.grid", math.prod(len(v) for v in grid.values()))
            start["grid"] = grid
        for c in coords:
            v = start[c]
            if isinstance(v, Mapping):
                _check_keys(f"start.{c}", v, ("uniform", "normal"))
                if len(v) != 1:
                    raise ValidationError(f"start.{c}", "one of uniform = [lo, hi] or "
                                                        "normal = [mean, std]")
                kind, arg = next(iter(v.items()))
                if not isinstance(arg, (list, tuple)) or len(arg) != 2:
                    raise ValidationError(f"start.{c}.{kind}", "expected two numbers")
                a, b = (number(f"start.{c}.{kind}", x) for x in arg)
                if kind == "uniform" and a > b:
                    raise ValidationError(f"start.{c}.uniform", f"lo {a} > hi {b}")
                if kind == "normal" and b < 0:
                    raise ValidationError(f"start.{c}.normal", f"std {b} < 0")
                start[c] = {kind: [a, b]}
            else:
                start[c] = number(f"start.{c}", v)
        if not isinstance(start.get("relative", False), bool):
            raise ValidationError("start.relative", "must be true or false")
        if "offset" in start:
            off = number("start.offset", start["offset"])
            if not (math.isfinite(off) and abs(off) <= 1.0):
                raise ValidationError("start.offset", f"{off!r}: expected a finite number of "
                                                      "metres in [-1, 1] (e.g. 1e-9)")
            start["offset"] = off
        return start

    @staticmethod
    def _parse_seeds(seeds: Any) -> tuple[int, ...]:
        if isinstance(seeds, bool):
            raise ValidationError("seeds", "expected a count or a list of integers")
        if isinstance(seeds, int):

            return tuple(range(check_runs("seeds", check_positive("seeds", seeds,
                                                                  integer=True))))
        if isinstance(seeds, (list, tuple)) and seeds and all(
                isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds):
            if len(set(seeds)) != len(seeds):
                raise ValidationError("seeds", f"duplicate seeds in {list(seeds)}")
            return tuple(seeds)
        raise ValidationError("seeds", f"expected a count >= 1 or a list of integers >= 0, got "
                                       f"{seeds!r}")

    def _parse_entries(self, entries: Any) -> list[dict[str, Any]]:

        if not isinstance(entries, list) or not entries:
            raise ValidationError("controllers", "required: a non-empty array of tables "
                                                 "([[controllers]])")
        spec_keys = [f for f in SPEC_FIELDS if f != "formulation"]
        out = []
        for i, raw in enumerate(entries):
            where = f"controllers[{i}]"
            e = _table(where, raw)
            paths = {}
            for k in [k for k in e if isinstance(k, str) and ("." in k or "[" in k)]:
                path = check_root(f"{where}.{k}", k)
                if path.split(".")[0] not in SPEC_FIELDS:
                    raise ValidationError(f"{where}.{k}", "a controller sets spec fields only; "
                                          "set the experiment's own tables "
                                          f"({', '.join(EXPERIMENT_ROOTS)}) at the top level "
                                          "or sweep them in [sweep]")
                paths[path] = e.pop(k)
            _check_keys(where, e, ENTRY_KEYS + tuple(spec_keys))
            if "controller" not in e:
                raise ValidationError(f"{where}.controller", "required: one of "
                                                             f"{', '.join(controller_names())}")
            name = e["controller"]
            if name not in controller_names():
                raise unknown_name(f"{where}.controller", name, controller_names())
            mpc = name in problems.FORMULATIONS
            fields = {k: v for k, v in e.items() if k in spec_keys}
            if not mpc:
                extra = [k for k in fields if k != "dt"] + (["preset"] if "preset" in e else [])
                extra += list(paths)
                if extra:
                    raise ValidationError(f"{where}.{extra[0]}", f"{name!r} is a feedback law; "
                                          "only MPC formulations take spec fields (dt allowed)")
            if "preset" in e and e["preset"] not in PRESETS:
                raise unknown_name(f"{where}.preset", e["preset"], PRESETS)
            sweep = _axes(f"{where}.sweep", _table(f"{where}.sweep", e.get("sweep", {})))
            if not mpc:
                bad = [a for a, vals in sweep.items() if any(
                    _is_spec(k) and k != "dt" for k in _axis_keys(a, vals))]
                if bad:
                    raise ValidationError(f"{where}.sweep.{bad[0]}", "feedback laws sweep "
                                                                     "dt and the experiment's "
                                                                     "tables only (reference, "
                                                                     "start, plant)")
            options = _controller_options(f"{where}.options", name, mpc,
                                          _table(f"{where}.options", e.get("options", {})))
            out.append({"index": i, "label": _str(f"{where}.label", e.get("label", name)),
                        "controller": name, "mpc": mpc, "preset": e.get("preset"),
                        "fields": fields, "paths": paths, "options": options,
                        "sweep": sweep})
        labels = [e["label"] for e in out]
        dup = sorted({lab for lab in labels if labels.count(lab) > 1})
        if dup:
            raise ValidationError("controllers.label", f"duplicate label(s) {dup}")
        return out

    def _expand(self) -> list[Variant]:

        variants: list[Variant] = []
        points: dict[str, tuple[dict[str, Any], dict[str, Any], dict[str, Any]]] = {}
        for e in self._entries:
            own = self.sweep if e["mpc"] else {  # feedback laws: the experiment's tables only
                a: v for a, v in self.sweep.items()
                if not any(_is_spec(k) for k in _axis_keys(a, v))}
            grid = {**own, **e["sweep"]}
            for fields, params in expand_grid(grid):
                where = f"controllers[{e['index']}]"
                label = e["label"]
                if params:
                    label += " " + ", ".join(f"{a}={v}" for a, v in params.items())
                setting = {k: v for k, v in fields.items() if not _is_spec(k)}
                key = json.dumps(setting, sort_keys=True, default=str)
                if key not in points:
                    points[key] = self._point(setting)
                reference, start, plant = points[key]
                whole = {k: v for k, v in fields.items() if _is_spec(k) and "." not in k}
                inside = {**e["paths"], **{k: v for k, v in fields.items()
                                           if _is_spec(k) and "." in k}}
                base = {"robot": self.robot, "dt": self.dt, **e["fields"], **whole}
                if e["mpc"]:
                    try:
                        if e["preset"]:
                            spec = Spec.preset(e["preset"], formulation=e["controller"], **base)
                        else:
                            spec = Spec.from_dict({"formulation": e["controller"], **base})
                        r = spec.resolved()
                        if inside:  # paths into the resolved spec: Q.0, constraints.2.radius
                            d = r.to_dict()
                            for path, value in inside.items():
                                set_path(d, path, value, create=False,
                                         what="the resolved spec")
                            r = Spec.from_dict(d).resolved()
                    except ValidationError as exc:
                        raise ValidationError(f"{where} ({label})", str(exc)) from exc
                    spec_d: dict[str, Any] | None = r.to_dict()
                    dt = r.dt
                    if obstacles_of(r.constraints):
                        for seed, x0 in self._starts(dt, reference, start):
                            try:
                                r.check_start(x0)
                            except ValidationError as exc:
                                raise ValidationError(
                                    f"{where}.{exc.field}", f"{label}, "
                                    f"{self._start_name(seed, start)}: "
                                    f"{str(exc)[len(exc.field) + 2:]}") from None
                else:
                    spec_d, dt = None, check_positive(f"{where}.dt", base["dt"])
                n = _start_count(start)
                if n is not None and n != len(self.seeds):
                    raise ValidationError(f"{where} ({label})", f"its start set has {n} poses "
                                          f"and the experiment {len(self.seeds)} seeds: a "
                                          "sweep may not change the number of starts")
                variants.append(Variant(len(variants), label, e["controller"], spec_d,
                                        dict(e["options"]), dict(params), float(dt),
                                        reference=reference, start=start, plant=plant))
        slugs: dict[str, str] = {}
        out = []
        for v in variants:
            s = _slug(v.label)
            if s in slugs:  # labels that differ only in signs or punctuation
                s = f"{s}-{hashlib.sha1(v.label.encode()).hexdigest()[:6]}"
            if s in slugs:
                raise ValidationError("controllers.label", f"labels {slugs[s]!r} and "
                                                           f"{v.label!r} give the same run id")
            slugs[s] = v.label
            out.append(dataclasses.replace(v, slug=s))
        return out

    def _point(self, setting: Mapping[str, Any]
               ) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
        """Reference, start and plant tables of a grid point setting experiment paths.

        ``setting`` maps paths into the experiment's tables (``reference.mu``,
        ``start.pose.1``, ...) to values; they are set into copies of the tables as
        written, which are then validated whole (so an unknown key is reported with the
        valid ones).
        """
        if not setting:
            return self.reference, self.start, self.plant
        raw = {k: copy.deepcopy(self._data.get(k, {})) for k in EXPERIMENT_ROOTS}
        for path, value in setting.items():
            set_path(raw, path, value, where=f"sweep.{path}")
        reference = self._parse_reference(self._normalize_reference(raw["reference"]))
        start = self._parse_start(_table("start", raw["start"]))
        plant = self._parse_plant(_table("plant", raw["plant"]))
        return reference, start, plant

    def _starts(self, dt: float, reference: Mapping[str, Any] | None = None,
                start: Mapping[str, Any] | None = None
                ) -> list[tuple[int, tuple[float, float, float]]]:
        """``(seed, start pose)`` of every seed, as :meth:`tasks` draws them (period dt)."""
        X0 = _reference(self.reference_table(dt, reference)).poses[0]
        return [(seed, self.sample_start(seed, X0, start)) for seed in self.seeds]

    def _start_name(self, seed: int, start: Mapping[str, Any] | None = None) -> str:
        """The start of a seed in words: the fixed pose, a start of a set, or a sample."""
        s = self.start if start is None else start
        if _start_set(s) is not None:
            i = self.seeds.index(seed)
            return f"start {i} of start.{'poses' if 'poses' in s else 'grid'}"
        fixed = "pose" in s or not any(isinstance(s.get(c), Mapping)
                                       for c in ("x", "y", "theta"))
        return "the fixed start" if fixed else f"the start of seed {seed}"

    def _check_plant_obstacles(self) -> None:
        """Refuse a start inside an obstacle of the kinematic plant (radius + margin)."""
        seen = set()
        for v in self._variants:
            kin = v.plant["kinematic"]
            key = json.dumps([v.dt, plain(v.reference), v.start, kin], sort_keys=True,
                             default=str)
            if not kin.get("obstacles") or key in seen:
                continue
            seen.add(key)
            decls = parse_constraints(kin["obstacles"])
            for seed, start in self._starts(v.dt, v.reference, v.start):
                try:
                    check_start(decls, start[:2])
                except ValidationError as exc:
                    raise ValidationError(
                        f"plant.kinematic.obstacles{exc.field[len('constraints'):]}",
                        f"{self._start_name(seed, v.start)}: "
                        f"{str(exc)[len(exc.field) + 2:]}"
                    ) from None

    def _parse_report(self, rep: dict[str, Any]) -> ReportConfig:

        _check_keys("report", rep, REPORT_KEYS)

        def names(key: str, valid: Sequence[str] | None) -> tuple[str, ...] | None:
            if key not in rep:
                return None
            v = rep[key]
            if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
                raise ValidationError(f"report.{key}", "expected a list of names")
            for x in v:
                if valid is not None and x not in valid:
                    raise unknown_name(f"report.{key}", x, valid)
            return tuple(v)

        labels = [v.label for v in self._variants]
        columns = [*DESCRIPTOR_COLUMNS, *[a for a in self.axes if a not in DESCRIPTOR_COLUMNS]]
        hue = rep.get("ablation_hue")
        if hue is not None and (not isinstance(hue, str) or hue not in columns):
            raise unknown_name("report.ablation_hue", str(hue), columns)
        claims = []
        for i, c in enumerate(rep.get("claims", [])):
            where = f"report.claims[{i}]"
            c = _table(where, c)
            _check_keys(where, c, CLAIM_KEYS)
            for k in ("metric", "lhs", "op", "rhs"):
                if k not in c:
                    raise ValidationError(f"{where}.{k}", "required")
            if c["metric"] not in METRIC_COLUMNS:
                raise unknown_name(f"{where}.metric", c["metric"], METRIC_COLUMNS)
            if c["op"] not in CLAIM_OPS:
                raise unknown_name(f"{where}.op", c["op"], CLAIM_OPS)
            for side in ("lhs", "rhs"):
                if side == "rhs" and _is_number(c[side]):
                    continue  # a threshold: "FBC's e_p RMSE > 0.5 m"
                if c[side] not in labels:
                    raise unknown_name(f"{where}.{side}", c[side], labels)
            if "factor" in c:
                check_positive(f"{where}.factor", c["factor"])
            claims.append(dict(c))
        for key in ("ss_last", "converge_e_p", "converge_e_R"):
            if key in rep:
                check_positive(f"report.{key}", rep[key])
        abl = rep.get("ablation_metric", "e_p_rmse")
        abl = [abl] if isinstance(abl, str) else abl
        if not isinstance(abl, list) or not abl:
            raise ValidationError("report.ablation_metric", "a metric name or a list of them")
        for metric in abl:
            if metric not in METRIC_COLUMNS:
                raise unknown_name("report.ablation_metric", metric, METRIC_COLUMNS)
        if not isinstance(rep.get("log_errors", False), bool):
            raise ValidationError("report.log_errors", "must be true or false")
        return ReportConfig(
            group_by=names("group_by", columns) or ("label",),
            metrics=names("metrics", METRIC_COLUMNS) or SUMMARY_METRICS,
            figures=names("figures", FIGURE_KINDS),
            ss_last=float(rep.get("ss_last", 2.0)),
            converge_e_p=float(rep.get("converge_e_p", 0.01)),
            converge_e_R=float(rep.get("converge_e_R", 0.05)),
            log_errors=bool(rep.get("log_errors", False)),
            ablation_axes=names("ablation_axes", columns),
            ablation_metrics=tuple(abl),
            ablation_hue=rep.get("ablation_hue"),
            claims=tuple(claims),
        )

    # -------------------------------------------------------------- constructors
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str = "") -> Experiment:
        """Parse and validate a dict of the TOML schema (see the module docstring)."""
        return cls(data, source)

    @classmethod
    def from_toml(cls, text_or_path: str | Path) -> Experiment:
        """Parse TOML text or a ``.toml`` file (its stem is the default name)."""
        text, source, name = str(text_or_path), "<text>", None
        if isinstance(text_or_path, Path) or (text.endswith(".toml") and "\n" not in text):
            path = Path(text_or_path)
            text, source, name = read_text("experiment", path), str(path), path.stem
        data = parse_toml(text, source)  # a deep nesting is one error, not a RecursionError
        if name and "name" not in data:
            data["name"] = name
        return cls(data, source)

    def to_dict(self) -> dict[str, Any]:
        """The experiment's data (a deep copy), as it would be written in TOML."""
        return copy.deepcopy(self._data)

    def with_overrides(self, overrides: Mapping[str, Any]) -> Experiment:
        """A new experiment with ``overrides`` merged in.

        Overrides are deep-merged into the reference, plant, start, sweep and report
        tables; other keys are replaced. For keys named by dotted paths see
        :meth:`with_settings`.
        """
        return Experiment(_merge(self._data, overrides), self.source)

    def with_settings(self, settings: Mapping[str, Any]) -> Experiment:
        """A new experiment with keys set by their dotted paths (``--set``).

        Args:
            settings: Path -> value. A path into the experiment's tables
                (``reference.mu``, ``start.pose.1``, ``plant.kinematic.delay``) sets it
                there; a spec field (``horizon``) or a path into one (``Q.0``,
                ``constraints.2.radius``) is set on every MPC controller.

        Raises:
            ValidationError: An unknown path (the valid roots and the nearest path), or
                a value the experiment refuses.

        """
        data = self.to_dict()
        for raw, value in settings.items():
            path = check_root(f"--set {raw}", raw)
            if not _is_spec(path):
                set_path(data, path, value, where=f"--set {path}")
                continue
            entries = [dict(c) for c in data["controllers"]]
            for c in entries:
                if c.get("controller") in problems.FORMULATIONS:
                    c[path] = value
            data["controllers"] = entries
        return Experiment(data, self.source)

    def quick_version(self) -> Experiment:
        """The experiment with its ``[quick]`` overrides applied (itself if none)."""
        if not self.quick:
            return self
        data = _merge(self._data, self.quick)
        data.pop("quick", None)
        data["title"] = f"{data.get('title', self.name)} (quick)"
        return Experiment(data, self.source)

    # -------------------------------------------------------------- expansion
    @property
    def variants(self) -> list[Variant]:
        """Controller variants (entries × their grid points), in order."""
        return list(self._variants)

    @property
    def labels(self) -> list[str]:
        """Variant labels, in order."""
        return [v.label for v in self._variants]

    def reference_table(self, dt: float, reference: Mapping[str, Any] | None = None
                        ) -> dict[str, Any]:
        """The resolved reference table for a control period ``dt`` (s).

        Args:
            dt: Control period (s).
            reference: A parsed reference table (default: the experiment's; a variant's
                own when a sweep axis changes it).

        Raises:
            ValidationError: A file or object reference of another period, or shorter
                than the ``duration`` / ``steps`` asked for.

        """
        src = self.reference if reference is None else reference
        kind = src["kind"]
        ref = {k: v for k, v in src.items() if k not in ("duration", "steps")}
        if kind in GENERATED:
            if "steps" in src:
                steps = int(src["steps"])
            else:
                duration = src.get("duration", ref.get("period", 50.0))
                steps = max(1, int(round(float(duration) / dt)))
            return {**ref, "dt": float(dt), "steps": steps}
        if kind == "file":
            file_dt, available, _ = self._file_info(src["path"])
            if not np.isclose(dt, file_dt, rtol=1e-9, atol=0):
                raise ValidationError("dt", f"{dt!r} s differs from the spacing of column 't' "
                                            f"of the reference file {src['path']!r} "
                                            f"({file_dt!r} s); leave dt unset to take the "
                                            "file's")
            what = f"the file {src['path']!r}"
        elif kind == "plan":
            r = planned(src, self.robot, dt).reference
            available, what = r.steps, "the plan"
            ref.update(robot=self.robot, sha256=reference_sha256(r))
        else:
            r = src["object"].at(dt)
            available, what = r.steps, f"the reference {src['object'].name!r}"
            ref.update(object=ReferenceSource(r), name=r.name, sha256=reference_sha256(r))
        if "steps" in src:
            steps, field = int(src["steps"]), "reference.steps"
        elif "duration" in src:
            steps = max(1, int(round(float(src["duration"]) / dt)))
            field = "reference.duration"
        else:
            steps, field = available, ""
        if steps > available:
            raise ValidationError(field, f"{steps} steps exceed the {available} steps of "
                                         f"{what}")
        return {**ref, "dt": float(dt), "steps": steps}

    def sample_start(self, seed: int, reference_start: np.ndarray,
                     start: Mapping[str, Any] | None = None) -> tuple[float, float, float]:
        """Start pose ``(x, y, θ)`` of the run with ``seed``.

        Args:
            seed: Seed of :func:`numpy.random.default_rng`; coordinates drawn in order
                x, y, θ (only those given as distributions). With a start set
                (``poses`` or ``grid``) the seed's position in :attr:`seeds` picks the
                pose.
            reference_start: The reference's first pose, 3x3.
            start: A parsed start table (default: the experiment's).

        """
        s = self.start if start is None else start
        rel = bool(s.get("relative", False))
        base = np.zeros(3) if rel else se2.to_xytheta(reference_start)
        poses = _start_set(s)
        if poses is not None:
            q = base.copy()
            for i, v in enumerate(poses[self.seeds.index(seed)]):
                if v is not None:
                    q[i] = v
        elif "pose" in s:
            q = np.asarray(s["pose"], float)
        else:
            rng = np.random.default_rng(seed)
            q = base.copy()
            for i, c in enumerate(("x", "y", "theta")):
                v = s.get(c)
                if isinstance(v, Mapping):
                    kind, (a, b) = next(iter(v.items()))
                    q[i] = rng.uniform(a, b) if kind == "uniform" else rng.normal(a, b)
                elif v is not None:
                    q[i] = v
        if rel:
            q = se2.to_xytheta(reference_start @ se2.from_xytheta(q))
        q[:2] += float(s.get("offset", 0.0))
        q[2] = math.atan2(math.sin(q[2]), math.cos(q[2]))
        return (float(q[0]), float(q[1]), float(q[2]))

    def tasks(self, plant: str | None = None) -> list[RunTask]:
        """One :class:`RunTask` per variant and seed (variant-major order).

        Args:
            plant: Override of the plant kind (``kinematic`` | ``mujoco``).

        """
        if plant is not None and plant not in PLANT_KINDS:
            raise unknown_name("plant", plant, PLANT_KINDS)
        tasks = []
        for v in self._variants:
            kind = plant or v.plant["kind"]
            plant_d = {"kind": kind, **v.plant[kind]}
            ref_d = self.reference_table(v.dt, v.reference)
            X0 = _reference(ref_d).poses[0]
            for seed in self.seeds:
                tasks.append(RunTask(
                    run_id=f"{v.slug or _slug(v.label)}__s{seed:03d}", experiment=self.name,
                    label=v.label, variant=v.index, controller=v.controller, spec=v.spec,
                    options=dict(v.options), reference=dict(ref_d), robot=self.robot,
                    plant=dict(plant_d), start=self.sample_start(seed, X0, v.start),
                    seed=int(seed), params=dict(v.params)))
        return tasks

    @property
    def axes(self) -> list[str]:
        """Every sweep axis of the experiment (columns of its run table), in order."""
        out: list[str] = []
        for v in self._variants:
            out += [a for a in v.params if a not in out]
        return out

    def __repr__(self) -> str:
        return (f"Experiment({self.name!r}, {len(self._variants)} variants x "
                f"{len(self.seeds)} seeds, reference {self.reference['kind']})")


#: Studies whose TOML (top-level ``runner = "<name>"``) has its own schema and runner module.
STUDY_RUNNERS: dict[str, Callable[[list[str]], int]] = {"mismatch": mismatch.main,
                                                      "lie_learning": learning.main}


def study_runner(name: str) -> Callable[[list[str]], int] | None:
    """The runner (``main(argv) -> exit code``) of a study with its own schema, else None."""
    path = EXPERIMENTS_DIR / f"{name}.toml"
    if not path.is_file():
        return None
    runner = tomllib.loads(path.read_text()).get("runner")
    if runner is not None and runner not in STUDY_RUNNERS:
        raise unknown_name(f"{path.name}: runner", runner, STUDY_RUNNERS)
    return None if runner is None else STUDY_RUNNERS[runner]


def list_experiments() -> list[str]:
    """Names of the experiment files in :data:`EXPERIMENTS_DIR` (studies excluded)."""
    return sorted(p.stem for p in EXPERIMENTS_DIR.glob("*.toml") if study_runner(p.stem) is None)


def load_experiment(name_or_path: str | Path | Experiment) -> Experiment:
    """An experiment by name (``experiments/<name>.toml``) or TOML path.

    Raises:
        UnknownNameError: Neither a file nor a known name (lists the known names).

    """
    if isinstance(name_or_path, Experiment):
        return name_or_path
    p = Path(name_or_path)
    if p.is_file():
        return Experiment.from_toml(p)
    candidate = EXPERIMENTS_DIR / f"{name_or_path}.toml"
    if candidate.is_file():
        return Experiment.from_toml(candidate)
    raise unknown_name("experiment", str(name_or_path), list_experiments())


def evaluate_claims(claims: Sequence[Mapping[str, Any]], by_label: pd.DataFrame
                    ) -> list[dict[str, Any]]:
    """Check claims ``mean(metric | lhs) op factor · mean(metric | rhs)`` per label.

    Args:
        claims: Tables with ``metric``, ``lhs``, ``op``, ``rhs`` (a label, or a number:
            a threshold in the metric's unit), optional ``factor`` (default 1: ``lhs >
            10 · rhs`` reads "ten times") and ``text``.
        by_label: :func:`~analysis.tables.summarize` grouped by ``label``.

    Returns:
        Per claim: its fields, ``lhs_value``, ``rhs_value`` and ``holds`` (False when a
        value is missing).

    """
    ops = {"<": np.less, "<=": np.less_equal, ">": np.greater, ">=": np.greater_equal}
    means = by_label.set_index("label")
    out = []
    for c in claims:
        col = f"{c['metric']}_mean"
        a = float(means[col].get(c["lhs"], math.nan)) if col in means else math.nan
        if _is_number(c["rhs"]):
            b = float(c["rhs"])
        else:
            b = float(means[col].get(c["rhs"], math.nan)) if col in means else math.nan
        b *= float(c.get("factor", 1.0))
        holds = bool(ops[c["op"]](a, b)) if not (math.isnan(a) or math.isnan(b)) else False
        out.append({**c, "text": c.get("text") or f"{c['lhs']} {c['op']} {c['rhs']} on "
                    f"{c['metric']}", "lhs_value": a, "rhs_value": b, "holds": holds})
    return out
