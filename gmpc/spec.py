"""The controller spec: a frozen, self-validating, TOML/dict round-trippable dataclass.

A :class:`Spec` names everything that defines an MPC controller: formulation and scheme,
integrator, horizon, weights, bounds, backend and solver. It is data: an ablation is
``dataclasses.replace(spec, scheme="naive")``. Fields left ``None`` take the formulation's
or robot's default; :meth:`Spec.resolved` returns the concrete spec a controller uses.

Example:
    >>> spec = Spec(formulation="gmpc", scheme="improved")
    >>> spec.resolved().solver
    'daqp'
    >>> Spec.from_toml(spec.to_toml()) == spec
    True

"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import tomli_w

import problems
from gmpc import kinds as constraint_decls
from gmpc.backends.codegen_policy import CODEGEN_OPTION, split_codegen
from gmpc.backends.kkt import KKT_TOL_OPTION, tolerance
from gmpc.backends.registry import (
    CASADI_QP_SOLVERS,
    default_solver,
    default_transcription,
    solvers_for,
)
from gmpc.backends.rti import RTI_OPTIONS
from gmpc.budget import check_horizon
from gmpc.errors import (
    ValidationError,
    check_numbers,
    check_positive,
    check_time_constant,
    read_text,
    unknown_name,
)
from gmpc.kinds.keepout import check_start
from gmpc.kinds.rate_cost import from_constraints
from gmpc.kinds.rate_limit import check_from_rest
from gmpc.references import as_pose
from gmpc.robots import get_robot

__all__ = ["Spec", "PRESETS", "RUN_TABLE", "load_toml", "parse_toml", "MAX_TOML_DEPTH",
           "preset_fields", "check_solver_options"]

#: A weight as given: a scalar s (s I), the diagonal, or the matrix (stored as tuples).
Weight = float | tuple[float, ...] | tuple[tuple[float, ...], ...]


#: Size n of each weight field (an n x n matrix).
_WEIGHT_SIZES = {"Q": 3, "R": 2, "Qf": 3}


def _as_weight(name: str, value: Any, n: int) -> np.ndarray:
    """A weight as an n x n matrix, checked symmetric PSD.

    Args:
        name: Field name for errors.
        value: A scalar ``s`` (the weight ``s I``), a length-n diagonal or an n x n matrix.
        n: Size of the weight.

    Returns:
        The weight, shape (n, n).

    Raises:
        ValidationError: Any other shape, non-numbers, or a non-symmetric or indefinite
            matrix, naming ``name``.

    """
    W = check_numbers(name, value)
    if W.ndim == 0:
        W = np.full(n, float(W))
    if W.shape == (n,):
        W = np.diag(W)
    if W.shape != (n, n):
        raise ValidationError(name, f"expected a scalar (a multiple of I), {n} diagonal "
                                    f"entries or a {n}x{n} matrix, got shape {W.shape}")
    if not np.allclose(W, W.T, atol=1e-12):
        raise ValidationError(name, "must be symmetric")
    if np.linalg.eigvalsh(W).min() < -1e-9 * max(1.0, np.abs(W).max()):
        raise ValidationError(name, "must be positive semidefinite")
    return W


def _tuple(name: str, value: Any) -> Any:
    """A vector or matrix of numbers as (nested) float tuples; strings are not numbers."""
    if value is None:
        return None
    arr = check_numbers(name, value)
    if arr.ndim == 1:
        return tuple(float(v) for v in arr)
    if arr.ndim == 2:
        return tuple(tuple(float(v) for v in row) for row in arr)
    raise ValidationError(name, f"expected a list or a matrix of numbers, got shape {arr.shape}")


def _weight_field(name: str, value: Any) -> Any:
    """A weight field as stored, checked by :func:`_as_weight`.

    ``None`` stays ``None``; a scalar ``s`` becomes the diagonal ``(s,) * n``; a diagonal or
    a matrix becomes float tuples.
    """
    if value is None:
        return None
    n = _WEIGHT_SIZES[name]
    W = check_numbers(name, value)
    _as_weight(name, W, n)
    return _tuple(name, np.full(n, float(W)) if W.ndim == 0 else W)


_OPTION_SCALARS = (bool, int, float, str)


def _solver_options(value: Any) -> dict[str, Any]:
    """Check ``solver_options``: a table of option names to values.

    Values are numbers, strings, booleans, lists of them, or nested tables (a plugin's
    own sub-options).
    """
    if not isinstance(value, dict):
        raise ValidationError("solver_options", f"expected a table of option = value, got "
                                                f"{value!r}")

    def check(path: str, v: Any) -> None:
        if isinstance(v, dict):
            for k, x in v.items():
                if not isinstance(k, str) or not k:
                    raise ValidationError(path, f"option names are non-empty strings, got {k!r}")
                check(f"{path}.{k}", x)
        elif isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                check(f"{path}[{i}]", x)
        elif not isinstance(v, _OPTION_SCALARS) or (isinstance(v, float) and np.isnan(v)):
            raise ValidationError(path, f"expected a number, string, boolean, list or table, "
                                        f"got {v!r}")

    check("solver_options", value)
    return dict(value)


#: CasADi options every plugin of a family takes (besides its own, listed by
#: ``casadi.nlpsol_options`` / ``casadi.conic_options``), named in the error of an unknown one.
_COMMON_CASADI_OPTIONS = ("print_time", "record_time", "error_on_fail", "verbose")


@functools.lru_cache(maxsize=256)
def _casadi_option_known(family: str, plugin: str, key: str) -> bool | None:
    """Whether CasADi's ``family`` plugin takes option ``key``; ``None``: plugin unavailable.

    Reads CasADi's option tables only (no solver is built).
    """
    listing = ca.conic_options if family == "conic" else ca.nlpsol_options
    kind = ca.conic_option_type if family == "conic" else ca.nlpsol_option_type
    try:
        listing(plugin)  # loads the plugin: a missing one is the build's to report
    except RuntimeError:
        return None
    try:
        kind(plugin, key)
    except RuntimeError:
        return False
    return True


def check_solver_options(backend: str, solver: str, options: dict[str, Any]) -> None:
    """Refuse an option key the solver does not take, before anything is built.

    ``rti`` takes the keys of :data:`gmpc.backends.rti.RTI_OPTIONS`; a CasADi plugin
    (``sqp_rti`` is ``sqpmethod``) the options in CasADi's own tables (its plugin's and
    those every plugin takes), a QP plugin also ``codegen`` (a boolean: compile the fused
    step to C, :mod:`gmpc.backends.codegen_policy`), and every plugin ``kkt_tol`` (the
    tolerance of the KKT residual check, :mod:`gmpc.backends.kkt`); CVXPY options go to the solver
    unchecked (``fast`` and the solver's keyword arguments).

    Raises:
        ValidationError: An unknown key, naming it (``solver_options.<key>``) and listing
            the solver's options.
    """
    if backend != "casadi":
        return
    if solver == "rti":
        for key in options:
            if key not in RTI_OPTIONS:
                raise unknown_name("solver_options (solver 'rti')", key, RTI_OPTIONS)
        return
    family = "conic" if solver in CASADI_QP_SOLVERS else "nlpsol"
    plugin = "sqpmethod" if solver == "sqp_rti" else solver
    for key in options:
        if key == CODEGEN_OPTION and family == "conic":  # the library's, not the plugin's
            split_codegen(options)  # a boolean
            continue
        if key == KKT_TOL_OPTION:  # the library's: the KKT residual check (a number > 0)
            tolerance(options)
            continue
        if _casadi_option_known(family, plugin, key) is False:
            own = sorted((ca.conic_options if family == "conic" else ca.nlpsol_options)(plugin))
            valid = sorted({*own, *_COMMON_CASADI_OPTIONS})
            close = difflib.get_close_matches(key, valid, n=1)
            hint = f" Did you mean {close[0]!r}?" if close else ""
            if plugin in own:  # e.g. IPOPT's tol: solver_options = {ipopt = {tol = ...}}
                hint += f" The plugin's own settings go in the table solver_options.{plugin}."
            raise ValidationError(
                f"solver_options.{key}",
                f"unknown option of solver {solver!r} (CasADi {family} plugin {plugin!r}); "
                f"its own options: {', '.join(own) or 'none'}; with any CasADi {family} "
                f"option ({', '.join(_COMMON_CASADI_OPTIONS)}, ...).{hint}")


_STR_FIELDS = ("formulation", "robot", "backend")
_OPTIONAL_STR_FIELDS = ("scheme", "integrator", "solver", "transcription")


@dataclass(frozen=True)
class Spec:
    """Everything that defines an MPC controller.

    Attributes:
        formulation: Registered formulation (``gmpc``, ``nmpc_euler``, ``nmpc_lie``).
        scheme: Formulation variant: GMPC linearization ``improved`` | ``naive`` |
            ``naive-code``; Euler NMPC angle error ``raw`` | ``wrapped`` | ``1-cos``;
            ``exact`` for ``nmpc_lie``. ``None`` = the formulation's first.
        integrator: ``euler`` (paper), ``zoh`` (exact), ``rk4``; ``None`` = default.
        horizon: Prediction horizon N (steps), >= 1; paper T = 10.
        dt: Step (s), > 0.
        Q: State weight: a scalar ``s`` (``s I``, stored as the diagonal), 3 diagonal
            entries or a 3x3 PSD matrix; ``None`` = formulation default.
        R: Input weight: a scalar, 2 diagonal entries or a 2x2 PSD matrix; ``None`` =
            formulation default.
        Qf: Terminal weight, as ``Q``; ``None`` = ``100 Q`` (official code).
        scale_by_dt: Use ``Q dt``, ``R dt`` as stage weights (paper Remark 1); the
            official code does not.
        robot: Robot whose limits are the default bounds.
        u_min: Lower input bound ``(μ, ω)`` (m/s, rad/s); ``None`` = the robot's.
        u_max: Upper input bound; ``None`` = the robot's.
        backend: ``casadi`` or ``cvxpy``.
        solver: Solver name for the backend; ``None`` = the default for the backend and
            the problem class (daqp for a CasADi QP; from N = 20, without
            ``constraints``, the fused real-time iteration ``rti``, whose QP is then the
            compiled Riccati step, linear in N,
            :data:`gmpc.backends.registry.RTI_FROM_HORIZON`; piqp on the
            multiple-shooting QP when ``horizon`` exceeds
            :data:`gmpc.backends.registry.LONG_HORIZON`; ipopt for an NLP; clarabel for
            CVXPY; a formulation may prefer another, e.g. sqpmethod for ``nmpc_lie``).
        solver_options: Options passed to the solver plugin.
        warm_start: Warm-start each solve from the shifted previous solution.
        transcription: CasADi only: ``multiple`` shooting or ``condensed`` (states
            eliminated); ``None`` = condensed for QP solvers except HPIPM, else multiple.
        input_lag: Time constant τ (s) of a first-order lag between the commanded and
            the applied input, put into the prediction model (the applied input becomes
            two more states, :func:`gmpc.lag.with_input_lag`); 0 = no lag. For the
            MuJoCo robots' wheel servos :func:`dm_tasks.identify.input_lag` measures it
            (0.057 s Turtlebot 3, 0.039 s Scout mini).
        constraints: Constraints beyond the input box (:mod:`gmpc.kinds`): declarations
            or tables with a ``kind`` of the registry (``gmpc list constraints``), each
            hard or soft; ``()`` = none.
        costs: Cost terms beyond the tracking cost of ``Q``, ``R``, ``Qf``
            (:mod:`gmpc.kinds`; ``gmpc list costs``): ``input_rate``, ``lateral``,
            ``tracking``, ``input``, ``terminal`` or your own; ``()`` = none. A
            ``rate_cost`` among the constraints (the old spelling) is moved here as an
            ``input_rate`` with a DeprecationWarning.
        record_predictions: Keep every step's planned inputs and predicted poses in the
            run record (:mod:`gmpc.horizons`; ``predictions.npz`` in the run folder).
            Recording only: the controller's numbers are the same either way.

    """

    formulation: str = "gmpc"
    scheme: str | None = None
    integrator: str | None = None
    horizon: int = 10
    dt: float = 0.02
    Q: Weight | None = None
    R: Weight | None = None
    Qf: Weight | None = None
    scale_by_dt: bool = False
    robot: str = "turtlebot3"
    u_min: tuple[float, float] | None = None
    u_max: tuple[float, float] | None = None
    backend: str = "casadi"
    solver: str | None = None
    solver_options: dict[str, Any] = field(default_factory=dict)
    warm_start: bool = True
    transcription: str | None = None
    input_lag: float = 0.0
    constraints: tuple[Any, ...] = ()
    costs: tuple[Any, ...] = ()
    record_predictions: bool = False

    def __post_init__(self) -> None:
        for name in _STR_FIELDS + _OPTIONAL_STR_FIELDS:
            v = getattr(self, name)
            if not (isinstance(v, str) and v) and not (v is None and name in _OPTIONAL_STR_FIELDS):
                raise ValidationError(name, f"expected a name (a non-empty string), got {v!r}")
        for name in _WEIGHT_SIZES:
            object.__setattr__(self, name, _weight_field(name, getattr(self, name)))
        for name in ("u_min", "u_max"):
            object.__setattr__(self, name, _tuple(name, getattr(self, name)))
        object.__setattr__(self, "solver_options", _solver_options(self.solver_options))
        form = problems.get(self.formulation)
        if self.scheme is not None and self.scheme not in form.schemes:
            raise unknown_name(f"scheme (formulation {self.formulation!r})", self.scheme,
                               form.schemes)
        if self.integrator is not None and self.integrator not in form.integrators:
            raise unknown_name(f"integrator (formulation {self.formulation!r})",
                               self.integrator, form.integrators)
        check_horizon("horizon", check_positive("horizon", self.horizon, integer=True))
        check_positive("dt", self.dt)
        robot = get_robot(self.robot)
        if self.Q is None:
            _as_weight("Q", form.default_Q, 3)
        if self.R is None:
            _as_weight("R", form.default_R, 2)
        lo = check_numbers("u_min", self.u_min if self.u_min is not None else robot.u_min)
        hi = check_numbers("u_max", self.u_max if self.u_max is not None else robot.u_max)
        if lo.shape != (2,) or hi.shape != (2,):
            raise ValidationError("u_min/u_max", "expected 2 entries (mu, omega)")
        if np.any(lo > hi):
            raise ValidationError("u_min", f"u_min {lo.tolist()} exceeds u_max {hi.tolist()}")
        valid = solvers_for(self.backend, form.convex, form.name)
        if self.solver is not None and self.solver not in valid:
            raise unknown_name(f"solver (backend {self.backend!r}, formulation "
                               f"{self.formulation!r})", self.solver, valid)
        if self.transcription not in (None, "multiple", "condensed"):
            raise unknown_name("transcription", self.transcription, ["multiple", "condensed"])
        object.__setattr__(self, "input_lag", check_time_constant("input_lag", self.input_lag))
        kept, moved = from_constraints(self.constraints)  # the old rate_cost spelling
        object.__setattr__(self, "constraints", constraint_decls.parse(kept))
        constraint_decls.check_formulation(self.constraints, form)
        check_from_rest(self.constraints, lo, hi, self.dt)  # contradicting hard limits
        costs = self.costs if not moved else [*moved, *(self.costs or ())]
        object.__setattr__(self, "costs", constraint_decls.parse(costs, role="cost"))
        constraint_decls.check_formulation(self.costs, form, field="costs")
        for flag in ("scale_by_dt", "warm_start", "record_predictions"):
            if not isinstance(getattr(self, flag), bool):
                raise ValidationError(flag, f"must be true or false, got {getattr(self, flag)!r}")

    # ------------------------------------------------------------------ resolution
    def resolved(self) -> Spec:
        """A copy with every ``None`` field replaced by its default.

        ``solver_options`` get the formulation's defaults for the resolved solver
        (:attr:`problems.base.Formulation.default_solver_options`) under the spec's own.

        Raises:
            ValidationError: A ``solver_options`` key the resolved solver does not take
                (:func:`check_solver_options`; nothing is built).
        """
        form = problems.get(self.formulation)
        robot = get_robot(self.robot)
        Q = self.Q if self.Q is not None else form.default_Q
        solver, transcription = self.solver, self.transcription
        if solver is None:
            solver = ((form.default_solver if self.backend == "casadi" else None)
                      or default_solver(self.backend, form.convex, self.horizon,
                                        separable=not self.constraints))
            transcription = transcription or default_transcription(self.backend, solver,
                                                                   self.horizon)
        options = {**form.default_solver_options.get(solver, {}), **self.solver_options}
        check_solver_options(self.backend, solver, options)
        return dataclasses.replace(
            self, solver_options=options,
            scheme=self.scheme or form.schemes[0],
            integrator=self.integrator or form.integrators[0],
            Q=Q,
            R=self.R if self.R is not None else form.default_R,
            Qf=self.Qf if self.Qf is not None else _tuple("Qf", 100.0 * _as_weight("Q", Q, 3)),
            u_min=self.u_min if self.u_min is not None else _tuple("u_min", robot.u_min),
            u_max=self.u_max if self.u_max is not None else _tuple("u_max", robot.u_max),
            solver=solver, transcription=transcription,
        )

    def weights(self, unscaled: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stage ``Q_k``, ``R_k`` (scaled by dt if ``scale_by_dt``) and terminal ``Q_f``.

        With ``unscaled`` the stage weights are returned as given (the OCP's cost terms
        apply the dt scaling themselves).
        """
        r = self.resolved()
        s = r.dt if r.scale_by_dt and not unscaled else 1.0
        return (s * _as_weight("Q", r.Q, 3), s * _as_weight("R", r.R, 2),
                _as_weight("Qf", r.Qf, 3))

    @property
    def is_convex(self) -> bool:
        """Whether the formulation is a convex QP."""
        return problems.get(self.formulation).convex

    def check_start(self, start: Any, field: str = "start") -> None:
        """Refuse a start pose inside one of the declared obstacles, before any work.

        Args:
            start: The robot's start pose ``(x, y, θ)`` (m, m, rad) or a 3x3 matrix.
            field: Where the start was given, for the message.

        Raises:
            ValidationError: The start is not a pose (naming ``field``), or its position
                is closer to an obstacle's centre (at ``t = 0``) than radius + margin
                (naming ``constraints[i].centre``, with the overlap).

        Example:
            >>> spec = Spec(constraints=[{"kind": "obstacle", "centre": [0.05, 0.0],
            ...                           "radius": 0.04, "margin": 0.02}])
            >>> spec.check_start((0.0, 0.0, 0.0))
            Traceback (most recent call last):
              ...
            gmpc.errors.ValidationError: constraints[0].centre: obstacle at [0.05, 0.0] ...
            overlaps the start position [0.0, 0.0] by 0.01 m; move the obstacle or the start

        """
        pose = as_pose(start, field)
        try:
            check_start(self.constraints, pose[:2, 2])
        except ValidationError as exc:
            if field == "start":
                raise
            raise ValidationError(exc.field, f"{exc.message} (the start from {field})") from None

    # ------------------------------------------------------------------ presets
    @classmethod
    def preset(cls, name: str, formulation: str = "gmpc", **overrides: Any) -> Spec:
        """A named preset for a formulation, with overrides.

        Presets: ``official`` (the official code: official weights, terminal ``100 Q``, no
        dt scaling, Euler, N = 10, qpOASES for GMPC / IPOPT for NMPC), ``paper`` (as
        official but stage weights scaled by dt, paper Remark 1), ``realtime`` (the fused
        real-time iteration, solver ``rti``, compiled to C when a compiler is present:
        one call of a few tens of microseconds per step, :mod:`gmpc.backends.rti`).

        ``realtime`` against the converged NLP (IPOPT), N = 10, kinematic Turtlebot 3,
        e_p RMSE of the RTI minus IPOPT's (``python benchmarks/rti_accuracy.py``): Lie
        NMPC +2.2e-5 m on the Fig. 5 circle (33 s), -6.5e-9 m on the butterfly (20 s),
        +7.5e-6 m on Fig. 6's mean over its 50 starts (single starts up to 3.7e-4 m, 5
        of 50 above 1e-4); Euler NMPC +5.8e-6, +6.0e-5 and -4.1e-6 m (single starts up to
        4.7e-4 m, 1 of 50 above 1e-4). GMPC's QP is convex and its linearization exact:
        its RTI solves the same QP (equal to the fused DAQP step to ~1e-13). Use it where
        the per-step time matters (a real robot's loop, batches, long horizons); the
        NMPCs' default stays the converged NLP, which the experiments' recorded claims
        and the pinned trajectories are of.
        """
        base = preset_fields(name, formulation)
        base.update(formulation=formulation)
        base.update(overrides)
        return cls.from_dict(base)

    # ------------------------------------------------------------------ dict / TOML
    def to_dict(self) -> dict[str, Any]:
        """Plain-data dict (lists for tuples).

        ``None`` fields are omitted, and so are the defaults that are off (no
        ``constraints`` or ``costs``, ``record_predictions`` false), so specs written before those
        fields existed give the same dict.
        """
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is None or (f.name in ("constraints", "costs", "record_predictions")
                             and not v):
                continue
            if f.name in ("constraints", "costs"):
                v = constraint_decls.to_dicts(v)
            elif isinstance(v, tuple):
                v = [list(r) if isinstance(r, tuple) else r for r in v]
            out[f.name] = v
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Spec:
        """Build from a dict; an unknown key is an error naming the nearest valid key."""
        if not isinstance(data, dict):
            raise ValidationError("spec", f"expected a table of spec fields, got {data!r}")
        valid = [f.name for f in dataclasses.fields(cls)]
        for key in data:
            if not isinstance(key, str):
                raise ValidationError("spec", f"keys are field names (strings), got {key!r} "
                                              f"({type(key).__name__}); valid: "
                                              f"{', '.join(valid)}")
            if key not in valid:
                close = difflib.get_close_matches(key, valid, n=1)
                hint = f" Did you mean {close[0]!r}?" if close else ""
                raise ValidationError(key, f"unknown spec key; valid: {', '.join(valid)}.{hint}")
        return cls(**data)

    def to_toml(self) -> str:
        """TOML text of :meth:`to_dict` (solver options as a ``[solver_options]`` table).

        Written by ``tomli_w``: any string (newlines, quotes, backslashes) in a key or value
        reads back unchanged with :meth:`from_toml`.

        Raises:
            ValidationError: A solver option has no TOML form (e.g. ``None``).

        """
        d = self.to_dict()
        if not d.get("solver_options"):
            d.pop("solver_options", None)
        try:
            return tomli_w.dumps(_plain(d))
        except (TypeError, ValueError) as exc:
            raise ValidationError("solver_options", f"cannot write as TOML: {exc}") from exc

    @classmethod
    def from_toml(cls, text_or_path: str | Path) -> Spec:
        """Parse TOML text or a ``.toml`` file path.

        A ``[run]`` table (:data:`RUN_TABLE`: the run options ``gmpc run`` writes beside
        the spec in a run folder's ``spec.toml`` — reference, steps, start, plant) is not
        part of the controller spec and is skipped here.
        """
        data = load_toml(text_or_path)
        data.pop(RUN_TABLE, None)
        return cls.from_dict(data)


#: The table of a spec file that holds ``gmpc run``'s run options (not spec fields).
RUN_TABLE = "run"


#: Deepest nesting of tables and arrays accepted in a TOML file (a spec or an experiment
#: needs about 6: ``variants.x.spec.constraints[0].vertices[1]``).
MAX_TOML_DEPTH = 32


def _nesting(data: Any) -> tuple[int, str]:
    """Depth of nested tables and arrays in ``data`` and the key path of the deepest.

    Stops beyond :data:`MAX_TOML_DEPTH` (no recursion: any depth is safe to measure).
    """
    deepest, where = 0, ""
    stack: list[tuple[Any, int, str]] = [(data, 0, "")]
    while stack:
        v, depth, path = stack.pop()
        if depth > deepest:
            deepest, where = depth, path
            if deepest > MAX_TOML_DEPTH:
                break
        if isinstance(v, dict):
            stack.extend((x, depth + 1, f"{path}.{k}" if path else str(k)) for k, x in v.items())
        elif isinstance(v, list):
            stack.extend((x, depth + 1, f"{path}[{i}]") for i, x in enumerate(v))
    return deepest, where


def parse_toml(text: str, source: str = "") -> dict[str, Any]:
    """The tables of TOML ``text``, nested at most :data:`MAX_TOML_DEPTH` levels.

    Args:
        text: TOML text.
        source: Where the text comes from (a file name), for errors.

    Raises:
        ValidationError: The text does not parse, or nests too deep (field ``toml``; a
            deep nesting is refused, never a ``RecursionError``).

    """
    of = f" {source}" if source else ""
    allowed = f"allowed: at most {MAX_TOML_DEPTH} levels of tables and arrays"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValidationError("toml", f"cannot parse{of}: {exc}") from exc
    except RecursionError:
        raise ValidationError("toml", f"cannot parse{of}: tables or arrays nest too deep; "
                                      f"{allowed}") from None
    depth, where = _nesting(data)
    if depth > MAX_TOML_DEPTH:
        shown = where if len(where) <= 60 else where[:57] + "..."
        raise ValidationError("toml", f"{source or 'the text'} nests more than {MAX_TOML_DEPTH} "
                                      f"levels (at {shown}); {allowed}")
    return data


def load_toml(text_or_path: str | Path) -> dict[str, Any]:
    """The tables of TOML text or of a ``.toml`` file (a path ending in ``.toml``).

    Raises:
        ValidationError: The file cannot be read or parsed, or nests deeper than
            :data:`MAX_TOML_DEPTH` (field ``toml``).

    """
    text = str(text_or_path)
    source = ""
    if isinstance(text_or_path, Path) or (text.endswith(".toml") and "\n" not in text):
        text = read_text("toml", Path(text_or_path))
        source = repr(str(text_or_path))
    return parse_toml(text, source)


def preset_fields(name: str, formulation: str = "gmpc") -> dict[str, Any]:
    """The spec fields preset ``name`` sets for ``formulation`` (see :meth:`Spec.preset`).

    Raises:
        UnknownNameError: ``name`` is not a preset.

    """
    if name not in PRESETS:
        raise unknown_name("preset", name, PRESETS)
    return dict(PRESETS[name].get(formulation, PRESETS[name]["*"]))


def _plain(v: Any) -> Any:
    """``v`` with NumPy scalars and arrays and tuples turned into Python values and lists."""
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


#: Named presets: preset -> formulation (or "*") -> spec fields.
PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "official": {
        "gmpc": dict(scheme="improved", integrator="euler", horizon=10, dt=0.02,
                     Q=(20000.0, 20000.0, 2000.0), R=(0.3, 0.3), scale_by_dt=False,
                     solver="qpoases"),
        "nmpc_euler": dict(scheme="raw", integrator="euler", horizon=10, dt=0.02,
                           Q=(200.0, 200.0, 0.0), R=(0.8, 0.8), scale_by_dt=False,
                           solver="ipopt"),
        "*": dict(horizon=10, dt=0.02, Q=(20000.0, 20000.0, 2000.0), R=(0.3, 0.3),
                  scale_by_dt=False),
    },
    "paper": {
        "gmpc": dict(scheme="improved", integrator="euler", horizon=10, dt=0.02,
                     Q=(20000.0, 20000.0, 2000.0), R=(0.3, 0.3), scale_by_dt=True),
        "nmpc_euler": dict(scheme="raw", integrator="euler", horizon=10, dt=0.02,
                           Q=(200.0, 200.0, 0.0), R=(0.8, 0.8), scale_by_dt=True),
        "*": dict(horizon=10, dt=0.02, scale_by_dt=True),
    },
    # the fused real-time iteration, compiled by default (accuracy: Spec.preset)
    "realtime": {"*": dict(solver="rti")},
}
