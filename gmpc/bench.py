"""Timing harness: every formulation x backend x solver side by side, in one process.

All controllers see the same reference (the paper's Fig. 5 circle) and the same sequence
of measured poses (recorded once from a GMPC closed loop started off the reference), so
the per-step numbers are comparable. For each combination and horizon N it records the
build time, the first-call time, the per-step wall time of the whole controller call
(parameters, warm start, solve, unpacking) — median, p95, max — and the solver-reported
time. NLP formulations are measured at N = 10 and 20 only. ``mode="official"`` rebuilds
a CasADi Opti problem every step as the paper's official code does
(:class:`~gmpc.backends.opti_rebuild.OptiRebuildProblem`).

Run it with ``gmpc bench [--quick] --out FILE.json`` (also writes ``FILE.md``) or
``python benchmarks/run.py``.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from gmpc.backends.opti_rebuild import OptiRebuildProblem
from gmpc.backends.registry import available_solvers
from gmpc.backends.rti import RICCATI_MIN_HORIZON
from gmpc.batch import batch_closed_loop
from gmpc.compile import compile_problem
from gmpc.controllers import MPC
from gmpc.errors import ValidationError, check_output
from gmpc.fsio import dumps, write_file
from gmpc.lie import se2
from gmpc.loop import closed_loop
from gmpc.plants import KinematicPlant
from gmpc.references import Reference, circle
from gmpc.spec import Spec

__all__ = ["machine_info", "bench_one", "run", "to_markdown", "register", "closed_loop_wall",
           "constrained_specs", "constrained_rows", "targets", "RTI_C_LIE"]

RESULT_KEYS = ("formulation", "scheme", "backend", "solver", "mode", "horizon", "build_s",
               "first_call_s", "median_s", "p95_s", "max_s", "solver_median_s", "steps")


def machine_info() -> dict[str, Any]:
    """CPU, core count, Python and package versions."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    pkgs: dict[str, str | None] = {}
    for name in ("numpy", "casadi", "cvxpy", "clarabel", "osqp", "scs", "mujoco", "dm-control"):
        try:
            pkgs[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pkgs[name] = None
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(), "packages": pkgs}


def _scenario(steps: int) -> tuple[Reference, np.ndarray]:
    """The Fig. 5 circle and the poses of one GMPC closed loop on it (the shared states)."""
    ref = circle(0.15, 0.15, 0.02, steps + 60)
    rec = closed_loop(MPC(Spec(), ref), KinematicPlant("turtlebot3"), ref, steps=steps,
                      start=(-0.06, -0.06, 0.0))
    return ref, se2.from_xytheta(rec.pose)


#: Runs of the batch targets' workload (100 Fig. 6 runs of 20 s).
BATCH_TARGET_RUNS = 100
#: Passes over the poses of a row whose median step is below :data:`REPEAT_BELOW_S`.
PASSES = 3
REPEAT_BELOW_S = 1e-3


def bench_one(spec: Spec, ref: Reference, poses: np.ndarray, mode: str = "built_once",
              max_seconds: float = 8.0, passes: int = PASSES) -> dict[str, Any]:
    """Time one controller on the shared poses; returns one result record.

    Stops after ``max_seconds`` of stepping (slow NLPs at N = 50); ``steps`` in the record
    says how many steps were measured. A row whose median step is under 1 ms is run
    ``passes`` times over the same poses (reset between passes, so every pass does the
    same work) and each step's time is its fastest pass: the host's sporadic delays (this
    2-core machine is shared) leave the median and the p95, which then measure the
    controller's own step-to-step variation. The first pass's own median and p95 are in
    ``median_single_s`` and ``p95_single_s``.
    """
    r = spec.resolved()
    t0, c0 = time.perf_counter(), time.process_time()
    if mode == "official":
        problem = compile_problem(dataclasses.replace(r, solver_options={}),
                                  backend=OptiRebuildProblem.backend)
        ctrl = MPC(r, ref, problem=problem)
    else:
        ctrl = MPC(r, ref)
    build, build_cpu = time.perf_counter() - t0, time.process_time() - c0
    walls, solver, cpu = [], [], []
    t1, c1 = time.perf_counter(), time.process_time()
    ctrl(0, poses[0])
    first, first_cpu = time.perf_counter() - t1, time.process_time() - c1
    t_end = time.perf_counter() + max_seconds
    failures = int(not ctrl.info.status.ok)
    for k in range(1, len(poses)):
        c0 = time.thread_time()
        ctrl(k, poses[k])
        cpu.append(time.thread_time() - c0)
        walls.append(ctrl.info.wall_time_s)
        solver.append(ctrl.info.solver_time_s)
        failures += int(not ctrl.info.status.ok)
        if time.perf_counter() > t_end and len(walls) >= 20:
            break
    single = np.array(walls)
    w = single.copy()
    fs = getattr(ctrl.problem, "fused_step", None)
    counts = {"fallbacks": int(getattr(fs, "fallbacks", 0)),
              "capped": int(getattr(fs, "capped", 0))}
    if mode == "built_once" and np.median(single) < REPEAT_BELOW_S:
        for _ in range(passes - 1):
            ctrl.reset()
            ctrl(0, poses[0])
            for k in range(1, len(single) + 1):
                ctrl(k, poses[k])
                w[k - 1] = min(w[k - 1], ctrl.info.wall_time_s)
    return {
        "formulation": r.formulation, "scheme": r.scheme,
        "backend": "casadi" if mode == "official" else r.backend, "solver": r.solver,
        "transcription": _transcription(ctrl), "fused": ctrl.fused,
        "compiled": bool(getattr(getattr(ctrl.problem, "fused_step", None), "compiled", False)),
        "mode": mode, "horizon": r.horizon, "build_s": build, "first_call_s": first,
        "median_s": float(np.median(w)), "p95_s": float(np.percentile(w, 95)),
        "max_s": float(w.max()), "solver_median_s": float(np.nanmedian(solver))
        if np.any(np.isfinite(solver)) else float("nan"), "steps": len(w),
        "failures": failures,
        # CPU time of the calling thread per step: tails that show here too are work,
        # not the scheduler (the machine is shared)
        "cpu_median_s": float(np.median(cpu)), "cpu_p95_s": float(np.percentile(cpu, 95)),
        "build_cpu_s": build_cpu, "first_call_cpu_s": first_cpu,
        "median_single_s": float(np.median(single)),
        "p95_single_s": float(np.percentile(single, 95)),
        **counts,  # of the first pass
        "variant": _variant(spec),
    }


def _transcription(ctrl: MPC) -> str:
    """``condensed`` / ``multiple`` for CasADi problems, ``-`` otherwise."""
    return str(getattr(ctrl.problem, "transcription", "-"))


def horizon_scaling(results: list[dict[str, Any]], lo: int = 10,
                    hi: int = 50) -> list[dict[str, Any]]:
    """Median-time growth ``t(hi) / t(lo)`` per GMPC built-once configuration.

    Linear growth (or better) is a ratio ``<= hi / lo``.
    """
    by: dict[tuple[str, str, str], dict[int, float]] = {}
    for r in results:
        if r["formulation"] == "gmpc" and r["mode"] == "built_once":
            key = (r["backend"], r["solver"], r.get("transcription", "-"))
            by.setdefault(key, {})[r["horizon"]] = r["median_s"]
    out = []
    for (backend, solver, tr), t in by.items():
        if lo in t and hi in t:
            out.append({"backend": backend, "solver": solver, "transcription": tr,
                        f"median_{lo}_s": t[lo], f"median_{hi}_s": t[hi],
                        "ratio": t[hi] / t[lo], "linear": t[hi] / t[lo] <= hi / lo})
    return sorted(out, key=lambda d: d[f"median_{hi}_s"])


def _combos(quick: bool) -> list[tuple[Spec, str]]:
    avail = available_solvers()
    qp = avail["casadi (QP)"] if not quick else ["daqp", "qpoases", "osqp"]
    # the fused RTI has rows of its own below (interpreted and compiled, per formulation)
    nlp = [s for s in avail["casadi (NLP)"] if s != "rti"]
    cvx = avail["cvxpy"] if not quick else ["clarabel"]
    out: list[tuple[Spec, str]] = []
    # what a user gets with no options (variant "defaults"): the gap to the best rows
    out += [(Spec(formulation=f), "built_once") for f in ("gmpc", "nmpc_lie", "nmpc_euler")]
    out += [(Spec(solver=s), "built_once") for s in qp]
    # sparse (multiple-shooting) QPs for the structure-exploiting solvers: linear in N
    out += [(Spec(solver=s, transcription="multiple"), "built_once")
            for s in ("piqp", "osqp") if s in qp]
    out += [(Spec(backend="cvxpy", solver=s), "built_once") for s in cvx]
    if not quick:  # the QP through the NLP solvers (they accept it): what generality costs
        out += [(Spec(solver=s), "built_once") for s in nlp]
    out += [(Spec(formulation="nmpc_lie", solver=s), "built_once") for s in nlp]
    # the fused real-time iteration (issue 14), interpreted and compiled to C
    # (qpsol "auto": condensed DAQP below N = 20, the Riccati active-set step from N = 20)
    out += [(Spec(formulation=f, solver="rti", solver_options={"codegen": cg}), "built_once")
            for f in ("nmpc_lie", "nmpc_euler", "gmpc") for cg in (False, True)]
    # the bounded-work Riccati step (long horizons only): unsettled QPs end in the clipped
    # feedback law after 4 sweeps instead of going to the sparse QP
    out += [(RTI_C_LIE_CLIPPED, "built_once")]
    out += [(Spec.preset("official", formulation="nmpc_euler", solver=s), "built_once")
            for s in nlp]
    out += [(Spec.preset("official", formulation="gmpc"), "official"),
            (Spec.preset("official", formulation="nmpc_euler"), "official")]
    return out


def constrained_specs(ref: Reference) -> dict[str, Spec]:
    """The constrained benchmark: rate limits, a corridor and two obstacles on the path.

    Obstacles of radius 4 cm (margin 5 mm) 3 cm left and right of the reference at
    t = 2 s and 4 s, rate limits ``(2 m/s², 20 rad/s²)``, corridor half width 15 cm; GMPC
    (affine, fused DAQP) and both NMPCs (exact constraint, SQP-RTI), N = 10.
    """
    q = ref.xytheta

    def on_path(k: int, left: float) -> list[float]:
        return (q[k, :2] + left * np.array([-np.sin(q[k, 2]), np.cos(q[k, 2])])).tolist()

    cons = ({"kind": "rate_limit", "max_rate": [2.0, 20.0]},
            {"kind": "corridor", "half_width": 0.15},
            {"kind": "obstacle", "centre": on_path(100, 0.03), "radius": 0.04, "margin": 0.005},
            {"kind": "obstacle", "centre": on_path(200, -0.03), "radius": 0.04,
             "margin": 0.005})
    return {"gmpc": Spec(constraints=cons),
            "nmpc_euler": Spec(formulation="nmpc_euler", solver="sqp_rti", constraints=cons),
            "nmpc_lie": Spec(formulation="nmpc_lie", solver="sqp_rti", constraints=cons)}


def constrained_rows(steps: int = 300) -> list[dict[str, Any]]:
    """Per-step times of :func:`constrained_specs`, each in its own closed loop.

    Replaying another controller's poses would break the rate limits' continuity (the
    last applied input is the controller's own), so each controller runs its own closed
    loop on the kinematic plant from ``(-0.06, -0.06, 0)`` (mode ``constrained``); the
    row also counts failed solves (``failures``) and the plant's minimum clearance (m).
    """
    ref = circle(0.15, 0.15, 0.02, max(steps, 300) + 60)  # the obstacles sit at 2 s and 4 s
    rows = []
    for spec in constrained_specs(ref).values():
        r = spec.resolved()
        t0 = time.perf_counter()
        ctrl = MPC(r, ref)
        build = time.perf_counter() - t0
        rec = closed_loop(ctrl, KinematicPlant("turtlebot3"), ref, steps=steps,
                          start=(-0.06, -0.06, 0.0))
        w = rec.controller_time_s[1:]
        rows.append({
            "formulation": r.formulation, "scheme": r.scheme, "backend": r.backend,
            "solver": r.solver, "transcription": _transcription(ctrl), "fused": ctrl.fused,
            "mode": "constrained", "horizon": r.horizon, "build_s": build,
            "first_call_s": float(rec.controller_time_s[0]), "median_s": float(np.median(w)),
            "p95_s": float(np.percentile(w, 95)), "max_s": float(w.max()),
            "solver_median_s": float(np.nanmedian(rec.solver_time_s))
            if np.any(np.isfinite(rec.solver_time_s)) else float("nan"),
            "steps": len(w), "failures": rec.failures,
            "clearance_min_m": rec.summary()["clearance_min"],
        })
    return rows


def closed_loop_wall(steps: int = 1000, repeats: int = 3) -> float:
    """Best wall time (s) of a GMPC closed loop of ``steps`` on the kinematic plant."""
    ref = circle(0.15, 0.2, 0.02, steps)
    ctrl = MPC(Spec(), ref)
    plant = KinematicPlant("turtlebot3")
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        closed_loop(ctrl, plant, ref, start=(-0.06, -0.06, 0.0))
        best = min(best, time.perf_counter() - t0)
    return float(best)


def mujoco_loop_wall(robot: str = "turtlebot3", steps: int = 1000) -> float:
    """Wall time (s) of a GMPC closed loop of ``steps`` on a MuJoCo robot (incl. physics)."""
    from dm_tasks.plant import MujocoPlant

    ref = circle(0.15, 0.2, 0.02, steps)
    ctrl = MPC(Spec(robot=robot), ref)
    plant = MujocoPlant(robot, ref)
    t0 = time.perf_counter()
    closed_loop(ctrl, plant, ref, start=(-0.06, -0.06, 0.0))
    return time.perf_counter() - t0


def step_shares(spec: Spec, ref: Reference, poses: np.ndarray, repeats: int = 3
                ) -> dict[str, Any]:
    """Where one fused RTI step's wall time goes (medians over the shared poses, us).

    The controller call is split by timers around the parts: the compiled call (shift,
    linearization, condensing, QP, new plan: one C or CasADi call), the copies into its
    buffers and the checks of :meth:`RTIStep.solve <gmpc.backends.rti.RTIStep.solve>`,
    and the controller's own Python (reference window, input saturation, the step
    record). The timers themselves add about 0.1 us each.
    """
    ctrl = MPC(spec, ref)
    st = ctrl.problem.fused_step
    if st is None:
        raise ValidationError("spec", "step_shares needs a fused rti step")
    calls: list[float] = []
    solves: list[float] = []
    total: list[float] = []

    def timed(f: Any) -> Any:
        def g() -> None:
            t = time.perf_counter()
            f()
            calls.append(time.perf_counter() - t)
        return g

    st._eval_warm, st._eval_cold = timed(st._eval_warm), timed(st._eval_cold)
    st._use("cold")
    solve = st.solve

    def timed_solve(*a: Any, **k: Any) -> Any:
        t = time.perf_counter()
        out = solve(*a, **k)
        solves.append(time.perf_counter() - t)
        return out

    st.solve = timed_solve  # type: ignore[method-assign]
    for _ in range(repeats):
        ctrl.reset()
        for k, X in enumerate(poses):
            t = time.perf_counter()
            ctrl(k, X)
            total.append(time.perf_counter() - t)
    n = len(poses)  # the first pass warms the caches: medians of the later ones
    med = [1e6 * float(np.median(v[n:] if repeats > 1 else v)) for v in (total, solves, calls)]
    return {"formulation": spec.formulation, "compiled": st.compiled, "horizon": spec.horizon,
            "call_us": med[0], "compiled_call_us": med[2], "copies_us": med[1] - med[2],
            "python_us": med[0] - med[1]}


def batch_monte_carlo(runs: int = 100, steps: int = 1000, sequential: int = 10,
                      spec: Spec | None = None, repeats: int = 3) -> dict[str, Any]:
    """Runs per second of ``runs`` Monte Carlo circle runs, batched vs one by one.

    Fig. 6 setting: circle μ = 0.15, ω = 0.2, starts x, y ~ U[-0.2, 0], θ ~ U[-π/6, 0].
    The one-by-one rate is measured on ``sequential`` of the runs (same controller reused).
    ``spec`` defaults to GMPC's. The batch is timed ``repeats`` times and the best rate
    counts (as ``timeit`` takes the minimum: on this shared 2-core machine one batch's rate
    varies up to 3x with the host's load); every rate is in ``batch_runs_per_s_all``.
    """
    spec = spec or Spec()
    ref = circle(0.15, 0.2, 0.02, steps)
    rng = np.random.default_rng(0)
    starts = np.stack([rng.uniform(-0.2, 0, runs), rng.uniform(-0.2, 0, runs),
                       rng.uniform(-np.pi / 6, 0, runs)], 1)
    rates = []
    for _ in range(max(1, repeats)):
        res = batch_closed_loop(spec, ref, starts)
        rates.append(runs / res.wall_s)
    ctrl = MPC(spec, ref)
    t0 = time.perf_counter()
    for s in starts[:sequential]:
        closed_loop(ctrl, KinematicPlant("turtlebot3"), ref, start=s)
    seq_rate = sequential / (time.perf_counter() - t0)
    batch_rate = max(rates)
    return {"runs": runs, "formulation": spec.formulation, "solver": spec.resolved().solver,
            "batch_runs_per_s": batch_rate, "batch_runs_per_s_all": rates,
            "sequential_runs_per_s": seq_rate, "speedup": batch_rate / seq_rate}


def run(quick: bool = False, horizons: tuple[int, ...] | None = None,
        steps: int | None = None, progress: bool = True) -> dict[str, Any]:
    """Run the benchmark; returns ``{"machine": ..., "results": [...], "extra": ...}``."""
    horizons = horizons or ((10,) if quick else (10, 20, 50))
    steps = steps or (60 if quick else 300)
    ref, poses = _scenario(steps)
    # The official mode runs at N = 10 (the paper's horizon); the NLPs run up to N = 20:
    # at N = 50 the SQP with dense qpOASES takes seconds per step on hard steps.
    jobs = [(s, m, n) for n in horizons for s, m in _combos(quick)
            if not (m == "official" and n != 10)
            and not (_variant(s).startswith("clip") and n < RICCATI_MIN_HORIZON["compiled"])
            and (s.is_convex or n <= 20 or s.solver == "rti")]
    it: Any = jobs
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(jobs, desc="bench")
    results = []
    for spec, mode, n in it:
        spec_n = dataclasses.replace(spec, horizon=n)
        nsteps = min(len(poses), 40) if mode == "official" else len(poses)
        results.append(bench_one(spec_n, ref, poses[:nsteps], mode))
    results += constrained_rows(120 if quick else 300)
    extra = {"closed_loop_1000_steps_s": closed_loop_wall(1000, 1 if quick else 3),
             "mujoco_turtlebot3_1000_steps_s": mujoco_loop_wall("turtlebot3"),
             "mujoco_scout_mini_1000_steps_s": mujoco_loop_wall("scout_mini"),
             # the batch targets' workload (100 runs) also in the quick bench: with fewer
             # runs a batch's fixed cost is a larger share and the rate is not the target's
             "batch_monte_carlo": batch_monte_carlo(100, repeats=1 if quick else 3),
             "batch_monte_carlo_gmpc_rti": batch_monte_carlo(20 if quick else 100,
                                                             spec=RTI_C_GMPC),
             "batch_monte_carlo_rti": batch_monte_carlo(100, spec=RTI_LIE,
                                                        repeats=1 if quick else 3),
             "step_shares": [step_shares(s, ref, poses, 1 if quick else 3)
                             for s in (RTI_C_LIE, RTI_C_EULER, RTI_C_GMPC)]}
    return {"machine": machine_info(), "results": results, "extra": extra}


#: The fused real-time iteration's step compiled to C, Lie-group NMPC.
RTI_C_LIE = Spec(formulation="nmpc_lie", solver="rti", solver_options={"codegen": True})
#: The Lie-group NMPC's RTI with no options (compiled when a C compiler is present): the
#: batch target's spec.
RTI_LIE = Spec(formulation="nmpc_lie", solver="rti")
#: GMPC's QP through the same fused step compiled to C (its fastest batch setup).
RTI_C_GMPC = Spec(formulation="gmpc", solver="rti", solver_options={"codegen": True})
#: The Euler NMPC's fused RTI compiled to C.
RTI_C_EULER = Spec(formulation="nmpc_euler", solver="rti", solver_options={"codegen": True})
#: The Lie NMPC's RTI with bounded work per step (``unsettled = "clip"``, 4 sweeps per QP),
#: benchmarked at the long horizons, where the Riccati step is used.
RTI_C_LIE_CLIPPED = Spec(formulation="nmpc_lie", solver="rti",
                         solver_options={"codegen": True, "unsettled": "clip",
                                         "active_set_sweeps": 4})


def _variant(spec: Spec) -> str:
    """A label for setups that differ from a row's (formulation, solver, ...) otherwise.

    ``defaults``: the spec names no solver and no option (what ``MPC(Spec(formulation=f),
    ref)`` runs).
    """
    o = spec.solver_options
    if o.get("unsettled") == "clip":
        return f"clip({o.get('active_set_sweeps', 15)})"
    if spec.solver is None and not o:
        return "defaults"
    return ""


def _rows(res: list[dict[str, Any]], n: int, formulation: str, solver: str | None = None,
          compiled: bool | None = None) -> list[dict[str, Any]]:
    return [r for r in res if r["mode"] == "built_once" and r["horizon"] == n
            and r["formulation"] == formulation and (solver is None or r["solver"] == solver)
            and (compiled is None or r.get("compiled") == compiled)]


def _label(r: dict[str, Any]) -> str:
    """A result row's setup in a few words (formulation, solver, C, transcription, variant)."""
    return (f"{r['formulation']} {r['solver']}{' C' if r.get('compiled') else ''} "
            f"{r.get('transcription', '-')}{' ' + r['variant'] if r.get('variant') else ''}")


def targets(data: dict[str, Any]) -> list[dict[str, Any]]:
    """The speed targets of the fused step and the RTI (issue 14), met or not.

    Each entry: ``target`` (text), ``row`` (which measurement), ``value``, ``limit``
    (same unit as ``value``), ``met`` (``None`` when not measured in this run). For a
    target over several configurations the best one counts (the fastest solver setup),
    except "every formulation" targets, which take the worst.
    """
    res = data["results"]
    out: list[dict[str, Any]] = []

    def add(target: str, rows: list[dict[str, Any]], key: str, limit: float,
            worst: bool = False, scale: float = 1e3, unit: str = "ms",
            tail: bool = False) -> None:
        if not rows:
            out.append({"target": target, "row": "not measured", "value": float("nan"),
                        "limit": limit, "unit": unit, "met": None})
            return
        pick = (max if worst else min)(rows, key=lambda r: r.get(key, r["build_s"]))
        label = _label(pick)
        v = scale * pick.get(key, float("nan"))
        out.append({"target": target, "row": label, "value": v, "limit": limit, "unit": unit,
                    "met": bool(v <= limit)})
        if tail:  # p95 <= 2x median, of the setup with the best tail that meets the median
            ok = [r for r in rows if scale * r[key] <= limit] or [pick]
            t = min(ok, key=lambda r: r["p95_s"] / r["median_s"])
            ratio = t["p95_s"] / t["median_s"]
            out.append({"target": f"  p95 <= 2x median ({target.split(' median')[0]})",
                        "row": _label(t), "value": ratio, "limit": 2.0, "unit": "x",
                        "met": bool(ratio <= 2.0)})

    add("GMPC N=10 median <= 0.03 ms", _rows(res, 10, "gmpc"), "median_s", 0.03, tail=True)
    for f in ("nmpc_lie", "nmpc_euler"):
        add(f"{f} RTI N=10 median <= 0.04 ms", _rows(res, 10, f, "rti"), "median_s", 0.04,
            tail=True)
    add("GMPC N=50 median <= 0.2 ms", _rows(res, 50, "gmpc"), "median_s", 0.2, tail=True)
    # what MPC(Spec(horizon=N), ref) gives with no options (the "defaults" rows, issue 29)
    d10, d50 = ([r for r in _rows(res, n, "gmpc") if r.get("variant") == "defaults"]
                for n in (10, 50))
    add("GMPC defaults N=10 median <= 0.025 ms", d10, "median_s", 0.025)
    if d10 and d50:
        ratio = d50[0]["median_s"] / d10[0]["median_s"]
        out.append({"target": "GMPC defaults N=50 median <= 2.5x N=10", "row": _label(d50[0]),
                    "value": ratio, "limit": 2.5, "unit": "x", "met": bool(ratio <= 2.5)})
    else:
        out.append({"target": "GMPC defaults N=50 median <= 2.5x N=10", "row": "not measured",
                    "value": float("nan"), "limit": 2.5, "unit": "x", "met": None})
    add("nmpc_lie RTI N=50 median <= 0.25 ms", _rows(res, 50, "nmpc_lie", "rti"), "median_s",
        0.25, tail=True)
    # every formulation's RTI (interpreted) and GMPC's default setup (the fused DAQP QP)
    rti50 = [r for r in res if r["mode"] == "built_once" and r["horizon"] == 50
             and not r.get("compiled")
             and (r["solver"] == "rti" or (r["formulation"] == "gmpc" and r["solver"] == "daqp"
                                           and r.get("transcription") == "condensed"))]
    # build and first call in CPU time of the process: on the shared machine the wall
    # times of both are mostly waiting (both are in the row table)
    add("build N=50 <= 0.1 s CPU, every formulation (RTI; GMPC's default daqp)", rti50,
        "build_cpu_s", 100.0, worst=True)
    add("first call N=50 <= 5 ms CPU, every formulation (RTI; GMPC's default daqp)", rti50,
        "first_call_cpu_s", 5.0, worst=True)
    extra = data.get("extra", {})
    # the batch targets are of the default specs (GMPC's Spec(), the Lie NMPC's RTI
    # with no options)
    for mc, label, limit in ((extra.get("batch_monte_carlo"), "GMPC defaults ({})", 150.0),
                             (extra.get("batch_monte_carlo_rti"), "nmpc_lie RTI", 100.0)):
        if mc:
            label = label.format(mc.get("solver", "?"))
            v = mc["batch_runs_per_s"]
            # judged on the workload the target names only (100 runs: with fewer, the
            # batch's fixed cost is a larger share of each run)
            named = mc["runs"] == BATCH_TARGET_RUNS
            out.append({"target": f"batch {label}: 100 Fig. 6 runs of 20 s >= {limit:.0f} runs/s",
                        "row": f"{mc['runs']} runs" + ("" if named else " (not the target's "
                                                       "workload)"),
                        "value": v, "limit": limit, "unit": "runs/s",
                        "met": bool(v >= limit) if named else None})
    return out


def _num(v: float | None) -> float:
    """A stored number; ``None`` (a NaN in strict JSON) reads as NaN."""
    return float("nan") if v is None else float(v)


def to_markdown(data: dict[str, Any]) -> str:
    """A Markdown table of the results (times in ms) plus the headline ratios."""
    rows = ["| formulation | scheme | backend | solver | transcription | mode | N | build [ms] "
            "| first [ms] | median [ms] | p95 [ms] | max [ms] | solver median [ms] |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in data["results"]:
        rows.append(
            f"| {r['formulation']} | {r['scheme']} | {r['backend']} | {r['solver']} | "
            f"{r.get('transcription', '-')}{', ' + r['variant'] if r.get('variant') else ''} | "
            f"{r['mode']} | {r['horizon']} | {1e3 * r['build_s']:.1f} | "
            f"{1e3 * r['first_call_s']:.2f} | {1e3 * r['median_s']:.3f} | "
            f"{1e3 * r['p95_s']:.3f} | {1e3 * r['max_s']:.3f} | "
            f"{1e3 * _num(r.get('solver_median_s')):.3f} |")
    res = data["results"]
    off = [r for r in res if r["mode"] == "official" and r["formulation"] == "gmpc"]
    fast = [r for r in res if r["mode"] == "built_once" and r["formulation"] == "gmpc"
            and r["backend"] == "casadi" and r["horizon"] == 10]
    m = data["machine"]
    lines = [f"Machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, "
             f"casadi {m['packages'].get('casadi')}, cvxpy {m['packages'].get('cvxpy')}.", ""]
    lines += rows
    if off and fast:
        best = min(fast, key=lambda r: r["median_s"])
        lines += ["", f"GMPC N=10: best built-once ({best['solver']}) median "
                      f"{1e3 * best['median_s']:.3f} ms vs official rebuild-per-step "
                      f"{1e3 * off[0]['median_s']:.2f} ms: "
                      f"{off[0]['median_s'] / best['median_s']:.0f}x faster."]
    scaling = horizon_scaling(res)
    if scaling:
        lines += ["", "GMPC horizon scaling, median N=10 -> N=50 (linear = at most 5x):", ""]
        lines += ["| backend | solver | transcription | N=10 [ms] | N=50 [ms] | ratio | linear |",
                  "|---|---|---|---|---|---|---|"]
        lines += [f"| {d['backend']} | {d['solver']} | {d['transcription']} | "
                  f"{1e3 * d['median_10_s']:.3f} | {1e3 * d['median_50_s']:.3f} | "
                  f"{d['ratio']:.2f} | {'yes' if d['linear'] else 'no'} |" for d in scaling]
        lines += [""]
    if "closed_loop_1000_steps_s" in data.get("extra", {}):
        lines += [f"GMPC closed loop, 1000 steps on the kinematic plant: "
                  f"{data['extra']['closed_loop_1000_steps_s']:.3f} s wall."]
    for robot in ("turtlebot3", "scout_mini"):
        key = f"mujoco_{robot}_1000_steps_s"
        if key in data.get("extra", {}):
            lines += [f"GMPC closed loop, 1000 steps (20 s) on MuJoCo {robot}: "
                      f"{data['extra'][key]:.3f} s wall (physics included)."]
    for key in ("batch_monte_carlo", "batch_monte_carlo_gmpc_rti", "batch_monte_carlo_rti"):
        mc = data.get("extra", {}).get(key)
        if mc:
            who = f" ({mc['formulation']} {mc['solver']})" if "formulation" in mc else ""
            lines += [f"Batch Monte Carlo{who}, {mc['runs']} circle runs of 20 s: "
                      f"{mc['batch_runs_per_s']:.1f} runs/s batched (best of "
                      f"{len(mc.get('batch_runs_per_s_all', [0]))}) vs "
                      f"{mc['sequential_runs_per_s']:.1f} runs/s one by one "
                      f"({mc['speedup']:.1f}x)."]
    goals = targets(data)
    if goals:
        lines += ["", "Targets of the fused step and the RTI (issue 14; medians of this run, "
                      "the machine's load included):", "",
                  "| met | target | measured on | value | limit |", "|---|---|---|---|---|"]
        for g in goals:
            met = "not measured" if g["met"] is None else ("yes" if g["met"] else "no")
            lines.append(f"| {met} | {g['target']} | {g['row']} | {g['value']:.4g} {g['unit']} | "
                         f"{g['limit']:g} {g['unit']} |")
    return "\n".join(lines) + "\n"


def _cmd(args: argparse.Namespace) -> int:

    out = check_output("--out", args.out, kind="file")  # before the 30 s of work
    data = run(quick=args.quick)
    md = to_markdown(data)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_file(out, dumps(data))  # strict JSON: NaN (a solver without a time) is null
    write_file(out.with_suffix(".md"), md)
    print(md)
    print(f"wrote {out} and {out.with_suffix('.md')}")
    return 0


def register(sub: Any) -> None:
    """Add ``gmpc bench`` to the CLI's subparsers."""
    b = sub.add_parser("bench", help="solve-time benchmark (JSON + Markdown)")
    b.add_argument("--quick", action="store_true", help="N = 10, fewer solvers and steps")
    b.add_argument("--out", default="benchmarks/results.json")
    b.set_defaults(func=_cmd)
