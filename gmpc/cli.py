"""Command line: ``gmpc run``, ``gmpc list``, ``gmpc demo``.

User errors print one line (``gmpc: error: <field>: <what to fix>``) and exit with status 2,
before any work: output paths are checked first (:func:`gmpc.errors.check_output`), and
warnings raised on the way are not printed with the error. An I/O failure (a full disk)
is one line with status 1; the previous results are left intact (:mod:`gmpc.fsio`).

``gmpc run`` resolves every setting in one order: an option given on the command line,
else the ``--spec`` file's value (its top-level spec fields and its ``[run]`` table),
else the built-in default (shown in ``--help``). The run folder gets the resolved settings
as ``spec.toml``: the complete controller spec (:meth:`gmpc.spec.Spec.resolved`: every
default filled in, so it pins weights, bounds and solver) and a ``[run]`` table with the
reference, its parameters, the step count, the plant and the start pose when one was
given. ``gmpc run --spec RUN/spec.toml --out OTHER`` repeats the run: every column of
``steps.csv`` except the wall-clock times comes out bit-identical. A file reference is
pinned by its content too (``reference_sha256``, the SHA-256 of its bytes): a repeat
refuses a file that changed since, naming both hashes. When ``--reference``
names another kind than the file's, the file's reference parameters and step count are
not used.

References (``--reference``): ``circle`` (``--mu``, ``--omega``, ``--ref-start``),
``butterfly`` (``--scale``, ``--period``, ``--ref-start``, ``--official-feedforward``),
``pose_regulation`` (``--goal``), ``from_inputs`` (``--inputs``, ``--ref-start``), and
``file:PATH`` — a CSV or parquet file of poses ``t, x, y, theta`` or inputs
``t, mu, omega`` (:mod:`gmpc.reference_files`: the inputs of a pose file are the SE(2)
logarithms of consecutive poses divided by dt; the file's ``t`` spacing is the run's dt).
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import tomli_w

import problems
from analysis.cli import register as register_analysis
from analysis.reference_sources import file_sha256
from analysis.result_schema import schema_text
from analysis.schema import REFERENCE_PARAMS, build_reference
from gmpc import references
from gmpc.backends.registry import (
    CASADI_NLP_SOLVERS,
    CASADI_QP_SOLVERS,
    CVXPY_SOLVERS,
    available_solvers,
)
from gmpc.bench import register as register_bench
from gmpc.budget import check_steps, lift_limits
from gmpc.controllers import FEEDBACK, controller_names, make_controller
from gmpc.demo import main as demo_main
from gmpc.errors import (
    GMPCError,
    ValidationError,
    check_number,
    check_numbers,
    check_output,
    check_positive,
    unknown_name,
)
from gmpc.fsio import OutputLock, check_replaceable, lock_path
from gmpc.headline import register as register_headline
from gmpc.kinds.describe import help_lines as kind_help_lines
from gmpc.loop import closed_loop
from gmpc.plan_command import register as register_plan
from gmpc.plants import KinematicPlant, Plant
from gmpc.reference_files import read_reference
from gmpc.robots import ROBOTS, Robot, get_robot
from gmpc.spec import PRESETS, RUN_TABLE, Spec, load_toml, preset_fields

__all__ = ["main", "build_run", "resolve_run", "RunSettings", "REFERENCE_KINDS", "DT_RANGE",
           "MAX_MAGNITUDE", "check_dt"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, status 2
        self.exit(2, f"{self.prog}: error: {message}\n")


#: Reference kinds of ``gmpc run --reference`` -> the run options that are their
#: parameters (``ref_start`` is the generator's ``start``). ``file:PATH`` reads a file.
REFERENCE_KINDS: dict[str, tuple[str, ...]] = {
    "circle": ("mu", "omega", "ref_start"),
    "butterfly": ("scale", "period", "ref_start", "official_feedforward"),
    "pose_regulation": ("goal",),
    "from_inputs": ("inputs", "ref_start"),
}
#: Default step counts per kind (butterfly: one period, ``round(period / dt)``).
_DEFAULT_STEPS = {"circle": 1000, "pose_regulation": 500, "from_inputs": 1000}
_FILE = "file:"

#: Run options (the spec file's ``[run]`` table) -> kind of value.
_RUN_KEYS: dict[str, str] = {
    "reference": "str", "mu": "number", "omega": "number", "scale": "number",
    "period": "number", "official_feedforward": "bool", "goal": "pose", "ref_start": "pose",
    "inputs": "pairs", "steps": "int", "x0": "pose", "plant": "str", "strict": "bool",
    "time_budget": "number", "no_limits": "bool", "reference_sha256": "str",
}
_REF_PARAMS = {p for ps in REFERENCE_KINDS.values() for p in ps}
#: Spec fields ``gmpc run`` sets from options (``--record-predictions`` too).
_SPEC_KEYS = ("formulation", "scheme", "integrator", "horizon", "robot", "dt", "Q", "R", "Qf",
              "u_min", "u_max", "backend", "solver", "input_lag", "record_predictions")
#: Spec fields a feedback law takes (it has no MPC spec).
_FEEDBACK_KEYS = ("formulation", "robot", "dt", "record_predictions")
#: Options that only an MPC takes (a feedback law rejects them).
_MPC_ONLY_RUN = ("strict", "time_budget")
#: Allowed control period (s): from 1 us to 10 s (outside, the products with dt in the
#: model and the cost underflow or overflow; a reference file's spacing is checked too).
DT_RANGE = (1e-6, 10.0)
#: Largest magnitude of a coordinate or velocity given as a run option (m, rad, m/s,
#: rad/s, s: ``--x0``, ``--ref-start``, ``--goal``, ``--inputs``, ``--mu``, ``--omega``,
#: ``--scale``, ``--period``).
MAX_MAGNITUDE = 1e6
#: Run options that a spec file may not set (only the command line may).
_CLI_ONLY_RUN = ("no_limits",)


def _option(name: str) -> str:
    return f"--{name.replace('_', '-')}"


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


def _pairs(text: str, field: str) -> list[tuple[float, ...]]:
    """``"MU,OMEGA;MU,OMEGA"`` -> pairs."""
    return [_floats(part, 2, field) for part in text.split(";") if part.strip()]


def check_dt(field: str, dt: Any) -> float:
    """A control period (s) within :data:`DT_RANGE`; an error names ``field`` and the range."""
    dt = check_positive(field, dt)
    lo, hi = DT_RANGE
    if not lo <= dt <= hi:
        raise ValidationError(field, f"{dt!r} s is outside the allowed range [{lo:g}, {hi:g}] s")
    return dt


def _check_magnitude(where: str, value: Any, arr: np.ndarray) -> None:
    if arr.size and float(np.max(np.abs(arr))) > MAX_MAGNITUDE:
        raise ValidationError(where, f"{value!r} is outside the allowed range: every value "
                                     f"within +-{MAX_MAGNITUDE:g}")


def _check_run_value(name: str, value: Any, where: str) -> Any:
    """A run option's value of the right kind (from the command line or a spec file)."""
    kind = _RUN_KEYS[name]
    if kind == "str":
        if not isinstance(value, str) or not value:
            raise ValidationError(where, f"expected a name, got {value!r}")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise ValidationError(where, f"must be true or false, got {value!r}")
        return value
    if kind == "int":
        return check_positive(where, value, integer=True)
    if kind == "number":
        v = check_number(where, value)
        if name != "time_budget":
            _check_magnitude(where, value, np.array([v]))
        return v
    arr = check_numbers(where, value)
    _check_magnitude(where, value, arr)
    if kind == "pose" and arr.shape != (3,):
        raise ValidationError(where, f"expected a pose [x, y, theta], got {value!r}")
    if kind == "pairs" and (arr.ndim != 2 or arr.shape[1] != 2 or not len(arr)):
        raise ValidationError(where, f"expected inputs [[mu, omega], ...], got {value!r}")
    return [float(v) for v in arr] if kind == "pose" else [[float(a), float(b)]
                                                              for a, b in arr]


@dataclass
class RunSettings:
    """Every setting of one ``gmpc run``, resolved (command line > ``--spec`` > defaults).

    Attributes:
        formulation: An MPC formulation or a feedback law.
        robot: The robot.
        dt: Control period given (s), or ``None``: the robot's, or a reference file's
            ``t`` spacing.
        spec: The MPC spec (``None`` for a feedback law).
        run: Run options: ``reference`` (a kind or ``file:PATH``), the kind's parameters,
            ``steps``, ``x0`` (when given), ``plant``, ``strict``, ``time_budget`` (the
            spec file's ``[run]`` table) and ``no_limits`` (the command line only; not
            written to ``spec.toml``).
        record_predictions: Keep the predicted horizons (:mod:`gmpc.horizons`).
        where: Option or spec-file key each run option came from, for errors.

    """

    formulation: str
    robot: Robot
    dt: float | None
    spec: Spec | None
    run: dict[str, Any]
    record_predictions: bool
    where: dict[str, str] = field(default_factory=dict)

    def spec_toml(self, reference: references.Reference, steps: int) -> str:
        """The run folder's ``spec.toml``: the resolved spec and the ``[run]`` table."""
        run = {k: v for k, v in self.run.items()
               if v is not None and v is not False and k not in _CLI_ONLY_RUN}
        run["steps"] = steps
        if not run.get("reference", "").startswith(_FILE):
            kind = run.setdefault("reference", "circle")
            for k, v in _reference_params(kind, self.run, self.robot).items():
                run[k] = v
        head = self.spec.resolved().to_toml() if self.spec is not None else tomli_w.dumps(
            {"formulation": self.formulation, "robot": self.robot.name, "dt": reference.dt,
             **({"record_predictions": True} if self.record_predictions else {})})
        return head + "\n" + tomli_w.dumps({RUN_TABLE: run})


def _cli_values(args: argparse.Namespace) -> tuple[dict[str, Any], dict[str, Any]]:
    """The spec fields and run options given on the command line (typed)."""
    spec: dict[str, Any] = {}
    for name in _SPEC_KEYS:
        v = getattr(args, name)
        if v is None:
            continue
        if name in ("Q", "R", "Qf"):
            v = _weight(v, f"--{name}")
        elif name in ("u_min", "u_max"):
            v = _floats(v, 2, _option(name))
        spec[name] = v
    if "u_min" in spec and "u_max" in spec and any(
            lo > hi for lo, hi in zip(spec["u_min"], spec["u_max"], strict=True)):
        raise ValidationError("--u-min", f"{','.join(map(str, spec['u_min']))} exceeds "
                                         f"--u-max {','.join(map(str, spec['u_max']))} "
                                         "(each of mu, omega: u_min <= u_max)")
    run: dict[str, Any] = {}
    for name, kind in _RUN_KEYS.items():
        v = getattr(args, name, None)  # reference_sha256: spec files only
        if v is None:
            continue
        if kind == "pose":
            v = list(_floats(v, 3, _option(name)))
        elif kind == "pairs":
            v = [list(p) for p in _pairs(v, _option(name))]
        run[name] = _check_run_value(name, v, _option(name))
    return spec, run


def _read_spec_file(path: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """Top-level spec fields and the ``[run]`` table of a ``--spec`` file (run values checked)."""
    p = Path(path)
    if not p.is_file():
        raise ValidationError("--spec", f"{path!r} is not a file")
    data = load_toml(p)
    run = data.pop(RUN_TABLE, {})
    if not isinstance(run, dict):
        raise ValidationError(RUN_TABLE, f"expected a table of run options, got {run!r}")
    for key, value in run.items():
        if key in _CLI_ONLY_RUN:
            raise ValidationError(f"{RUN_TABLE}.{key} (--spec {path})",
                                  "a spec file cannot lift the caps; only the command line "
                                  "can (--no-limits, or GMPC_NO_LIMITS=1): remove the key")
        if key not in _RUN_KEYS:
            raise unknown_name(f"{RUN_TABLE}.{key} (--spec {path})", key,
                               [k for k in _RUN_KEYS if k not in _CLI_ONLY_RUN])
        run[key] = _check_run_value(key, value, f"{RUN_TABLE}.{key}")
    ref = run.get("reference", "")
    if ref.startswith(_FILE) and not Path(ref[len(_FILE):]).expanduser().is_absolute():
        # a relative file path in a spec file is relative to the spec file's folder
        run["reference"] = f"{_FILE}{p.parent / Path(ref[len(_FILE):]).expanduser()}"
    return data, run


def resolve_run(args: argparse.Namespace) -> RunSettings:
    """The settings of ``gmpc run`` from parsed arguments and the ``--spec`` file.

    Raises:
        ValidationError: Any bad value, naming the option or the spec-file key.

    """
    file_spec, file_run = _read_spec_file(args.spec) if args.spec else ({}, {})
    cli_spec, cli_run = _cli_values(args)
    where = {k: f"{RUN_TABLE}.{k}" for k in file_run} | {k: _option(k) for k in cli_run}
    kind_cli, kind_file = cli_run.get("reference"), file_run.get("reference")
    if kind_cli is not None and kind_file is not None and kind_cli != kind_file:
        # another kind: the file's parameters and length were the old kind's
        file_run = {k: v for k, v in file_run.items()
                    if k not in _REF_PARAMS | {"steps", "reference_sha256"}}
    run = {**file_run, **cli_run}
    formulation = cli_spec.get("formulation", file_spec.get("formulation", "gmpc"))
    if not isinstance(formulation, str) or formulation not in controller_names():
        raise unknown_name("formulation", str(formulation), controller_names())
    robot = get_robot(cli_spec.get("robot", file_spec.get("robot", "turtlebot3")))
    dt = cli_spec.get("dt", file_spec.get("dt"))
    if dt is not None:
        where["dt"] = "--dt" if "dt" in cli_spec else f"dt (--spec {args.spec})"
        dt = check_dt(where["dt"], dt)
    record = cli_spec.get("record_predictions", file_spec.get("record_predictions", False))
    if not isinstance(record, bool):
        raise ValidationError("record_predictions", f"must be true or false, got {record!r}")
    if formulation in FEEDBACK:
        given = [_option(n) for n in cli_spec if n not in _FEEDBACK_KEYS] + \
                [_option(n) for n in _MPC_ONLY_RUN if run.get(n) not in (None, False)]
        if args.preset:
            given.insert(0, "--preset")
        extra = [k for k in file_spec if k not in _FEEDBACK_KEYS]
        if given or extra:
            what = given[0] if given else f"{extra[0]} (--spec {args.spec})"
            raise ValidationError(what, f"{formulation!r} is a feedback law; "
                                        f"{', '.join(given + extra)} apply to MPC "
                                        "formulations only")
        spec = None
    else:
        fields = dict(file_spec)
        if args.preset:
            fields.update(preset_fields(args.preset, formulation))
        fields.update(cli_spec)
        fields.update(formulation=formulation, robot=robot.name, record_predictions=record)
        fields.pop("dt", None)
        spec = Spec.from_dict({**fields, "dt": dt if dt is not None else robot.dt})
    return RunSettings(formulation, robot, dt, spec, run, record, where)


def _reference_params(kind: str, run: dict[str, Any], robot: Robot) -> dict[str, Any]:
    """The parameters of reference ``kind``: given values over the defaults."""
    if kind not in REFERENCE_KINDS:
        raise unknown_name("--reference", kind, [*REFERENCE_KINDS, f"{_FILE}PATH"])
    defaults: dict[str, Any] = {
        ("ref_start" if k == "start" else k): v
        for k, v in REFERENCE_PARAMS.get(kind, {}).items()}
    if kind in references.PAPER_REFERENCE_DEFAULTS:
        defaults.update(references.paper_defaults(kind, robot))
    if kind == "from_inputs":
        defaults["ref_start"] = (0.0, 0.0, 0.0)
    out = {}
    for name in REFERENCE_KINDS[kind]:
        v = run.get(name, defaults.get(name))
        if v is None and name == "inputs":
            raise ValidationError("--inputs", "the reference 'from_inputs' needs its inputs: "
                                              "--inputs MU,OMEGA[;MU,OMEGA...]")
        if v is not None:
            out[name] = list(v) if isinstance(v, tuple) else v
    return out


def _build_reference(settings: RunSettings) -> references.Reference:
    """The reference of the resolved settings (parameters not taken by its kind are errors)."""
    run, robot = settings.run, settings.robot
    kind = run.get("reference", "circle")
    steps = run.get("steps")
    foreign = [n for n in run if n in _REF_PARAMS
               and (kind.startswith(_FILE) or n not in REFERENCE_KINDS.get(kind, ()))]
    if foreign and (kind.startswith(_FILE) or kind in REFERENCE_KINDS):
        takes = ", ".join(_option(n) for n in REFERENCE_KINDS.get(kind, ())) or "none"
        name = settings.where.get(foreign[0], _option(foreign[0]))
        raise ValidationError(name, f"the reference {kind!r} does not take it; its "
                                    f"parameters: {takes}")
    pinned = run.get("reference_sha256")
    if pinned is not None and not kind.startswith(_FILE):
        raise ValidationError(settings.where.get("reference_sha256", "reference_sha256"),
                              f"pins a reference file's content; the reference {kind!r} is "
                              "not a file")
    if kind.startswith(_FILE):
        path = Path(kind[len(_FILE):]).expanduser()
        sha = file_sha256(path) if path.is_file() else None
        if pinned is not None and sha is not None and sha != pinned:
            raise ValidationError(settings.where.get("reference_sha256", "reference_sha256"),
                                  f"the reference file {str(path)!r} changed since the run: "
                                  f"its sha256 is {sha}, the run was made with {pinned}; "
                                  "restore the file or drop reference_sha256 from the spec "
                                  "file to run on the new content")
        try:
            ref = read_reference(path, settings.dt, start=run.get("x0"))
        except ValidationError as exc:  # name the option where the CLI's own is meant
            ours = {"reference": settings.where.get("reference", "--reference"),
                    "dt": settings.where.get("dt", "--dt")}
            if exc.field not in ours:
                raise
            raise ValidationError(ours[exc.field], str(exc).split(": ", 1)[1]) from exc
        check_dt(settings.where.get("reference", "--reference") + " (the spacing of its t)",
                 ref.dt)
        run["reference"] = f"{_FILE}{path.resolve()}"
        if sha is not None:
            after = file_sha256(path)
            if after != sha:
                raise ValidationError(settings.where.get("reference", "--reference"),
                                      f"{str(path)!r} changed while it was read; run again")
            run["reference_sha256"] = sha  # spec.toml pins the content, not only the path
        if steps is not None and steps > ref.steps:
            raise ValidationError(settings.where.get("steps", "--steps"),
                                  f"{steps} exceeds the file's {ref.steps} steps")
        return ref
    p = _reference_params(kind, run, robot)
    dt = settings.dt if settings.dt is not None else robot.dt
    if steps is None:
        steps = (int(round(p["period"] / dt)) if kind == "butterfly"
                 else _DEFAULT_STEPS[kind])
    if kind == "from_inputs":
        u = np.asarray(p["inputs"], dtype=float)
        check_steps("--steps", steps, dt)
        seg = (np.arange(steps) * len(u)) // steps  # the pairs split the run evenly
        return references.from_inputs(u[seg], dt, p["ref_start"], name="from_inputs",
                                      params={"inputs": u.tolist(), "dt": dt,
                                              "steps": steps})
    table = {"kind": kind, "dt": dt, "steps": steps,
             **{("start" if k == "ref_start" else k): v for k, v in p.items()}}
    return build_reference(table)


def build_run(args: argparse.Namespace | RunSettings
              ) -> tuple[Any, Any, Any, dict[str, Any]]:
    """Controller, plant, reference and ``{"spec", "start", "settings"}`` of ``gmpc run``."""
    settings = args if isinstance(args, RunSettings) else resolve_run(args)
    ref = _build_reference(settings)
    if settings.spec is not None and not np.isclose(settings.spec.dt, ref.dt, rtol=1e-9,
                                                    atol=0):
        # a file reference without --dt sets the period
        settings.spec = Spec.from_dict({**settings.spec.to_dict(), "dt": ref.dt})
    run = settings.run
    x0 = tuple(run["x0"]) if run.get("x0") is not None else tuple(
        float(v) for v in ref.xytheta[0])
    if settings.spec is not None:  # a start inside an obstacle: refused before the build
        settings.spec.check_start(x0, settings.where.get("x0", "the reference's first pose"))
    if settings.spec is None:
        controller = make_controller(settings.formulation, ref)
    else:
        controller = make_controller(settings.formulation, ref, settings.spec,
                                     strict=bool(run.get("strict", False)),
                                     time_budget_s=run.get("time_budget"))
    plant: Plant
    kind = run.get("plant", "kinematic")
    if kind == "kinematic":
        plant = KinematicPlant(settings.robot, dt=ref.dt, start=x0)
    elif kind == "mujoco":
        try:
            from dm_tasks.plant import MujocoPlant
        except ImportError as exc:
            raise ValidationError("--plant", f"mujoco plant unavailable: {exc}") from exc
        plant = MujocoPlant(settings.robot, ref)
        plant.reset(x0)
    else:
        raise unknown_name(settings.where.get("plant", "--plant"), kind, ("kinematic", "mujoco"))
    return controller, plant, ref, {"spec": settings.spec, "start": x0, "settings": settings}


def run_lock(out: Path) -> Path:
    """Lock file of a ``gmpc run`` folder: :func:`gmpc.fsio.lock_path`, as every writer's."""
    return lock_path(out)


def check_run_out(out: Path, force: bool = False) -> None:
    """Refuse ``--out`` when replacing it whole would delete what ``gmpc run`` did not write.

    A missing or empty folder, or a run folder written whole by gmpc, passes. Refused
    unless ``force``: a folder holding the user's own files, an experiment's folder (its
    ``runs/`` and tables) or its ``runs/``, and one run folder of an experiment (its
    ``task.json``: the experiment owns it).

    Raises:
        ValidationError: Naming ``--out``, what it holds and ``--force``.

    """
    if force or not out.is_dir():
        return
    if (out / "task.json").is_file():
        raise ValidationError("--out", f"{str(out)!r} is a run of an experiment (task.json); "
                                       "gmpc run would replace it: choose another folder, or "
                                       "pass --force to replace it")
    if (out / "runs").is_dir() or (out / "experiment.json").is_file():
        raise ValidationError("--out", f"{str(out)!r} is an experiment's folder; gmpc run "
                                       "would replace it whole, deleting its runs/ and tables: "
                                       "choose another folder, or pass --force to replace it")
    check_replaceable(out, "--out")


def _show_progress(flag: bool | None) -> bool:
    """``--progress/--no-progress``; by default on when stdout and stderr are terminals."""
    if flag is not None:
        return flag
    return sys.stdout.isatty() and sys.stderr.isatty()


def _run(args: argparse.Namespace) -> int:

    out = check_output("--out", args.out)  # before any work
    check_run_out(out, force=bool(args.force))
    settings = resolve_run(args)
    if args.no_limits:  # the command line only: a spec file's no_limits is refused
        lift_limits()
    with OutputLock.of(out, "--out"):
        check_run_out(out, force=bool(args.force))  # again, now that no one else writes
        controller, plant, ref, info = build_run(settings)
        rec = closed_loop(controller, plant, ref, steps=settings.run.get("steps"),
                          start=info["start"], progress=_show_progress(args.progress),
                          predictions=settings.record_predictions)
        out = rec.save(out, extra={"spec.toml": settings.spec_toml(ref, rec.steps)},
                       force=True)  # checked above
    s = rec.summary()
    kind = getattr(controller, "step_kind", None)  # MPC: compiled / interpreted / steps
    step = f", {kind} step" if kind else ""
    print(f"{controller.name}{step} on {plant.robot.name}/{ref.name} ({rec.steps} steps): "
          f"e_p RMSE {s['e_p_rmse']:.3e} m, ss {s['e_p_ss']:.3e} m, "
          f"e_R RMSE {s['e_R_rmse']:.3e} rad, controller median "
          f"{s['controller_time_median_s'] * 1e3:.3f} ms, failures {s['failures']}"
          + (f", collision steps {s['collision_steps']}" if "collision_steps" in s else "")
          + f" -> {out}")
    return 0


def _reference_help() -> list[str]:
    """One line per reference kind: its parameters and their defaults."""
    lines = []
    for kind, params in REFERENCE_KINDS.items():
        d = {("ref_start" if k == "start" else k): v
             for k, v in REFERENCE_PARAMS.get(kind, {}).items()}
        parts = []
        for n in params:
            v = d.get(n, (0.0, 0.0, 0.0) if n == "ref_start" else None)
            shown = ("required" if n == "inputs" else "the curve's own" if v is None
                     else ",".join(f"{x:g}" for x in v) if isinstance(v, tuple) else str(v))
            parts.append(f"{_option(n)} ({shown})")
        lines.append(f"  {kind:16s} {', '.join(parts)}")
    lines.append(f"  {_FILE + 'PATH':16s} CSV or parquet: t, x, y, theta (poses) or "
                 "t, mu, omega (inputs)")
    return lines


def _list(args: argparse.Namespace) -> int:
    if getattr(args, "what", None) == "columns":  # the result schema, from its definitions
        print(schema_text())
    what = getattr(args, "what", None)
    if what in ("constraints", "costs"):
        role = what[:-1]
        caps = {n: problems.get(n).capabilities for n in problems.names()}
        print(f"{what} (spec.{what} / [[{what}]] tables: kind, then its keys; "
              f"key, default, meaning):")
        print("\n".join(kind_help_lines(role, caps)))
        return 0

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
    print(f"references: {', '.join(REFERENCE_KINDS)}, {_FILE}PATH (gmpc run --reference; "
          "parameters, defaults):")
    print("\n".join(_reference_help()))
    return 0


def _demo(args: argparse.Namespace) -> int:
    demo_main(record=args.record)
    return 0


def _add_run_options(r: argparse.ArgumentParser) -> None:
    """The options of ``gmpc run``; every default is ``None`` so a ``--spec`` file can set it."""
    gmpc_form = problems.get("gmpc")
    forms = ", ".join(controller_names())
    r.add_argument("--spec", metavar="FILE.toml",
                   help="a spec file (Spec.to_toml(), or a run folder's spec.toml with its "
                        "[run] table); options given here override it; default: none")
    r.add_argument("--formulation", metavar="NAME", choices=controller_names(),
                   help=f"controller: an MPC formulation or a feedback law (default: gmpc; "
                        f"valid: {forms})")
    schemes = "; ".join(f"{n}: {', '.join(problems.get(n).schemes)}" for n in problems.names())
    r.add_argument("--scheme", help=f"formulation variant (default: the formulation's "
                                    f"first; valid: {schemes})")
    r.add_argument("--preset", choices=list(PRESETS),
                   help="named spec preset (default: none; valid: %(choices)s); its fields "
                        "override the --spec file's, other options override it")
    integ = "; ".join(f"{n}: {', '.join(problems.get(n).integrators)}"
                      for n in problems.names())
    r.add_argument("--integrator", help=f"discretization (default: the formulation's first; "
                                        f"valid: {integ})")
    r.add_argument("--horizon", type=int, metavar="N",
                   help="prediction horizon in steps (default: 10; valid: >= 1)")
    r.add_argument("--robot", metavar="NAME", choices=sorted(ROBOTS),
                   help=f"robot model: limits, rate, drive (default: turtlebot3; valid: "
                        f"{', '.join(sorted(ROBOTS))})")
    kinds = ", ".join([*REFERENCE_KINDS, f"{_FILE}PATH"])
    r.add_argument("--reference", metavar="KIND",
                   help=f"reference trajectory (default: circle; valid: {kinds}; "
                        "file:PATH reads a CSV or parquet of t,x,y,theta poses or t,mu,omega "
                        "inputs, see gmpc.reference_files)")
    c, b = REFERENCE_PARAMS["circle"], REFERENCE_PARAMS["butterfly"]
    r.add_argument("--mu", type=float, help=f"circle: linear velocity (m/s; default: "
                                            f"{c['mu']})")
    r.add_argument("--omega", type=float, help=f"circle: angular velocity (rad/s; default: "
                                               f"{c['omega']})")
    skid = references.paper_defaults("butterfly", "scout_mini")["scale"]
    r.add_argument("--scale", type=float,
                   help=f"butterfly: size s (m; default: {b['scale']}, {skid} on a skid-steer "
                        "robot; valid: > 0)")
    r.add_argument("--period", type=float,
                   help=f"butterfly: period T (s; default: {b['period']}; valid: > 0)")
    r.add_argument("--official-feedforward", action=argparse.BooleanOptionalAction,
                   dest="official_feedforward",
                   help="butterfly: the official code's feed-forward (first input zero, "
                        "inputs lagged one sample); default: off")
    r.add_argument("--goal", metavar="X,Y,THETA",
                   help="pose_regulation: the goal pose (m, m, rad; default: 0,0,0)")
    r.add_argument("--inputs", metavar="MU,OMEGA[;MU,OMEGA...]",
                   help="from_inputs: input pairs (m/s, rad/s) splitting the run into equal "
                        "segments, integrated on SE(2) from --ref-start (required for "
                        "from_inputs)")
    r.add_argument("--ref-start", metavar="X,Y,THETA", dest="ref_start",
                   help="circle, from_inputs, butterfly: the reference's start pose (m, m, "
                        "rad; default: 0,0,0; butterfly: the curve's own, heading "
                        "atan2(1, 2))")
    r.add_argument("--x0", help="robot start pose X,Y,THETA (m, m, rad; default: the "
                                "reference's first pose; an inputs file: also its start; "
                                f"valid: each within +-{MAX_MAGNITUDE:g})")
    r.add_argument("--steps", type=int,
                   help="control steps (default: circle 1000, butterfly one period, "
                        "pose_regulation 500, from_inputs 1000, a file its length; valid: "
                        ">= 1)")
    r.add_argument("--dt", type=float,
                   help="control period (s; default: the robot's, a reference file's t "
                        f"spacing; valid: {DT_RANGE[0]:g} to {DT_RANGE[1]:g})")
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
    tb = get_robot("turtlebot3")
    r.add_argument("--u-min", metavar="MU,OMEGA", dest="u_min",
                   help=f"lower input bound (m/s, rad/s; default: the robot's, turtlebot3 "
                        f"{tb.mu_min:g},{tb.omega_min:g}; valid: <= --u-max)")
    r.add_argument("--u-max", metavar="MU,OMEGA", dest="u_max",
                   help=f"upper input bound (m/s, rad/s; default: the robot's, turtlebot3 "
                        f"{tb.mu_max:g},{tb.omega_max:g}; valid: >= --u-min)")
    # the supported names, not a probe of what loads (that imports CVXPY and every CasADi
    # plugin: seconds on each start); `gmpc list` probes
    solvers = (f"casadi (QP): {', '.join(CASADI_QP_SOLVERS)}; casadi (NLP): "
               f"{', '.join(CASADI_NLP_SOLVERS)}; cvxpy: {', '.join(CVXPY_SOLVERS)}")
    r.add_argument("--backend", help="modelling backend (default: casadi; valid: casadi, "
                                     "cvxpy)")
    r.add_argument("--solver", help=f"solver of the backend (default: daqp for a CasADi QP, "
                                    f"ipopt for an NLP, clarabel for CVXPY; supported: "
                                    f"{solvers}; `gmpc list` shows those installed)")
    r.add_argument("--input-lag", type=float, dest="input_lag",
                   help="time constant (s) of an input lag put into the MPC model "
                        "(default: 0 = none; MuJoCo wheel servos: 0.057 Turtlebot 3, 0.039 "
                        "Scout mini)")
    r.add_argument("--plant", choices=["kinematic", "mujoco"],
                   help="simulated robot (default: kinematic; valid: %(choices)s)")
    r.add_argument("--strict", action=argparse.BooleanOptionalAction,
                   help="first solver failure is fatal (default: off: fall back)")
    r.add_argument("--time-budget", type=float, dest="time_budget",
                   help="per-step wall-time budget (s; default: none; valid: > 0)")
    r.add_argument("--record-predictions", action=argparse.BooleanOptionalAction,
                   dest="record_predictions",
                   help="keep every step's planned inputs and predicted poses in "
                        "RUN/predictions.npz (gmpc.horizons; NaN rows for a feedback law "
                        "or a fallback step); default: off")
    r.add_argument("--progress", action=argparse.BooleanOptionalAction,
                   help="progress bar (default: on when stdout and stderr are terminals)")
    r.add_argument("--no-limits", action="store_const", const=True, dest="no_limits",
                   help="lift the caps on run length and horizon (gmpc.budget; default: "
                        "capped)")
    r.add_argument("--out", required=True, help="output folder (required; replaced whole: "
                                                "a folder holding files gmpc run did not "
                                                "write is refused)")
    r.add_argument("--force", action="store_true",
                   help="replace --out even when it holds files gmpc run did not write (a "
                        "folder of your own, an experiment's folder): they are deleted "
                        "(default: off: such a folder is refused)")


#: ``gmpc run --help``'s description: the module docstring from its third paragraph on.
_RUN_DESCRIPTION = (__doc__ or "").split("\n\n", 2)[-1]


def _parser() -> argparse.ArgumentParser:

    p = _Parser(prog="gmpc", description="Geometric MPC for wheeled robots on SE(2).")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="one closed loop; writes steps.csv, summary.json, "
                                   "spec.toml", description=_RUN_DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_run_options(r)
    r.set_defaults(func=_run)
    lst = sub.add_parser("list", help="formulations, solvers, robots, references; "
                                      "'gmpc list columns': every output column and key; "
                                      "'gmpc list constraints' / 'gmpc list costs': the kinds")
    lst.add_argument("what", nargs="?", choices=["columns", "constraints", "costs"],
                     help="columns: the result schema (every column of steps.csv, "
                          "summary.json, steps/runs.parquet and summary.csv: unit, meaning, "
                          "which runs fill it); constraints / costs: the kinds with their keys "
                          "(default: the overview)")
    lst.set_defaults(func=_list)
    d = sub.add_parser("demo", help="the README demo")
    d.add_argument("--record", metavar="FILE.json", help="also write the summary tables "
                   "and claims (gmpc headline renders the README's demo tables from "
                   "benchmarks/demo.json); default: not written")
    d.set_defaults(func=_demo)

    register_bench(sub)
    register_headline(sub)
    register_plan(sub)
    register_analysis(sub)  # experiment / sweep subcommands live beside what they drive
    return p


#: Options whose value may start with "-" ("--x0 -0.06,-0.06,0", "--u-min -0.2,-2").
_SIGNED = ("--x0", "--ref-start", "--goal", "--u-min", "--u-max", "--inputs", "--mu",
           "--omega", "--Q", "--R", "--Qf", "--start", "--bounds")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``gmpc`` command; returns the exit status."""
    args_in = list(sys.argv[1:] if argv is None else argv)
    argv, i = [], 0
    while i < len(args_in):  # a negative value, not an option
        if args_in[i] in _SIGNED and i + 1 < len(args_in) and args_in[i + 1].startswith("-"):
            argv.append(f"{args_in[i]}={args_in[i + 1]}")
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
