"""Lie-algebra learning of the wheel parameters: the Monte Carlo and the tracking study.

``experiments/lie_learning.toml`` (a study with its own schema, ``runner = "lie_learning"``)
sets three parts, run by :func:`run_study`:

1. **Monte Carlo** (:func:`monte_carlo`), the GMPC authors' CASE 2025 experiment: a plant
   whose wheels are ``r = 0.036`` m, ``l = 0.23`` m, per seed an initial guess
   ``r ~ U[0.03, 0.05]``, ``l ~ U[0.15, 0.30]``, 3 iterations of off-policy Q-learning
   (:func:`gmpc.learning.learn_wheels`) on 2000 noisy steps each along the circle
   ``v = 0.02`` m/s, ``ω = 0.2`` rad/s, and after every iteration (0 = the guess) a
   noise-free 299-step evaluation from the origin. One row per seed and iteration in
   ``learning.csv``.
2. **Learning on mismatched plants** (:func:`learn_on_plants`): the kinematic plant and
   the MuJoCo Turtlebot 3, each built with wheels that differ from the nominal robot's,
   learned from the nominal values with the route each plant's table names. One row per
   plant and iteration in ``plants.csv``.
3. **Tracking** (:func:`tracking`): GMPC and both NMPCs on those plants with the nominal,
   the learned and the true parameters (the wheel map that mixes the controller's
   ``(μ, ω)`` into wheel speeds, :class:`gmpc.learning.WheelDrive`), from each start of
   the ``starts`` list. One row per run in ``tracking.csv``.

:func:`report` compares the Monte Carlo with the reference table (the authors' published
arrays) and checks the claims; ``lie_learning.md`` holds it. The four files are published
together under one manifest (:func:`gmpc.fsio.publish_files`).

Measured (50 seeds, 18 min on a loaded 2-core machine): learned ``l = 0.2298 ± 0.0004`` m,
``r = 0.03599 ± 0.00004`` m (iterations 1–3), position RMSE 4.08e-3 m for the guesses and
3.16e-5 m (max 1.33e-4) after learning; the reference table has 0.2298 ± 0.0003 m,
0.0360 m, 3.98e-3 m and 2.92e-5 m. On the kinematic plant with r, l off the learned wheels
remove more than 98 % of the mismatch's error for every controller; the MuJoCo numbers and
their caveats are in ``docs/reproducing.rst``.

Command line::

    gmpc experiment lie_learning [--quick] --out DIR     (or python -m analysis.learning)
"""

from __future__ import annotations

import argparse
import copy
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

import problems
from gmpc.controllers import make_controller
from gmpc.errors import ValidationError, require_extra, unknown_name
from gmpc.fsio import publish_files
from gmpc.learning import (
    ErrorModel,
    LearningIteration,
    NotIdentifiableError,
    WheelDrive,
    evaluate,
    learn_wheels,
)
from gmpc.learning.data import WHEEL_INPUTS
from gmpc.learning.qlearning import METHODS
from gmpc.lie import se2
from gmpc.loop import closed_loop
from gmpc.plants import KinematicPlant
from gmpc.references import Reference, butterfly
from gmpc.robots import Robot, get_robot
from gmpc.spec import Spec

__all__ = ["load_config", "monte_carlo", "learn_on_plants", "tracking", "report",
           "run_study", "main", "PLANTS", "PARAMETERS"]

_DEFAULT = Path(__file__).resolve().parent.parent / "experiments" / "lie_learning.toml"
_TOP = ("runner", "title", "description", "monte_carlo", "plants", "tracking", "reference_table",
        "targets", "quick")
_MC = ("seeds", "robot", "true_wheel_radius", "true_track", "guess_wheel_radius", "guess_track",
       "v_d", "omega_d", "dt", "q", "r", "steps", "iterations", "noise_std", "tol",
       "max_inner", "evaluation_steps")
_PLANT = ("name", "plant", "robot", "true_wheel_radius", "true_track", "method", "noise_std",
          "noise_hold", "wheel_input", "seed")
_TRACK = ("reference", "scale", "period", "duration", "starts", "claim_start", "controllers",
          "fail_e_p_rmse")
_CTRL = ("label", "controller", "preset", "solver")
#: Plant kinds a study runs on.
PLANTS = ("kinematic", "mujoco")
#: The parameter sets every controller runs with.
PARAMETERS = ("nominal", "learned", "true")
#: Iteration whose parameters the tracking uses (the last one).
_LAST = -1


def _check_keys(table: dict[str, Any], valid: tuple[str, ...], where: str) -> None:
    if not isinstance(table, dict):
        raise ValidationError(where, f"expected a table, got {table!r}")
    for k in table:
        if k not in valid:
            raise unknown_name(f"{where} key", k, valid)


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def load_config(path: str | Path = _DEFAULT, quick: bool = False) -> dict[str, Any]:
    """Read and validate the study's TOML (``quick`` merges its ``[quick]`` table).

    Raises:
        ValidationError: An unknown key, plant kind, method, wheel input or robot, a
            range that is not ``[low, high]`` with ``0 < low < high``, or no seeds.

    """
    cfg = tomllib.loads(Path(path).read_text())
    _check_keys(cfg, _TOP, "lie_learning")
    q = cfg.pop("quick", {})
    if quick:
        cfg = _merge(cfg, q)
    mc = cfg.get("monte_carlo", {})
    _check_keys(mc, _MC, "monte_carlo")
    missing = [k for k in _MC if k not in mc and k != "max_inner"]
    if missing:
        raise ValidationError("monte_carlo", f"missing keys {missing}")
    for k in ("guess_wheel_radius", "guess_track"):
        lo_hi = np.asarray(mc[k], dtype=float)
        if lo_hi.shape != (2,) or not 0 < lo_hi[0] < lo_hi[1]:
            raise ValidationError(f"monte_carlo.{k}", f"expected [low, high] with 0 < low < "
                                                      f"high (m), got {mc[k]!r}")
    if not isinstance(mc["seeds"], int) or mc["seeds"] < 1:
        raise ValidationError("monte_carlo.seeds", f"must be an integer >= 1, got {mc['seeds']!r}")
    get_robot(mc["robot"])
    for p in cfg.get("plants", []):
        _check_keys(p, _PLANT, "plants")
        if p.get("plant") not in PLANTS:
            raise unknown_name("plants.plant", str(p.get("plant")), PLANTS)
        if p.get("method", "q_learning") not in METHODS:
            raise unknown_name("plants.method", str(p.get("method")), METHODS)
        if p.get("wheel_input", "applied") not in WHEEL_INPUTS:
            raise unknown_name("plants.wheel_input", str(p.get("wheel_input")), WHEEL_INPUTS)
        for k in ("name", "robot", "true_wheel_radius", "true_track"):
            if k not in p:
                raise ValidationError(f"plants.{k}", "required in every [[plants]] table")
        _plant_robots(p)  # the true wheels: finite and > 0
        if p["plant"] == "mujoco":
            require_extra("mujoco", "the lie_learning study's MuJoCo plant")
    tr = cfg.get("tracking", {})
    _check_keys(tr, _TRACK, "tracking")
    if tr:
        if tr.get("reference") != "butterfly":
            raise unknown_name("tracking.reference", str(tr.get("reference")), ("butterfly",))
        for c in tr["controllers"]:
            _check_keys(c, _CTRL, "tracking.controllers")
            if c.get("controller") not in problems.FORMULATIONS:
                raise unknown_name("tracking.controllers.controller", str(c.get("controller")),
                                   sorted(problems.FORMULATIONS))
            _spec(c, get_robot(mc["robot"]).name, mc["dt"])  # preset and solver, checked now
        starts = np.asarray(tr["starts"], dtype=float)
        if starts.ndim != 2 or starts.shape[1] != 3:
            raise ValidationError("tracking.starts", "expected a list of (x, y, θ) offsets")
        if not 0 <= int(tr.get("claim_start", 0)) < len(starts):
            raise ValidationError("tracking.claim_start", f"must index tracking.starts "
                                                          f"(0..{len(starts) - 1})")
    return cfg


def _spec(c: dict[str, Any], robot: str, dt: float) -> Spec:
    extra = {"solver": c["solver"]} if "solver" in c else {}
    return Spec.preset(c.get("preset", "official"), formulation=c["controller"], robot=robot,
                       dt=dt, **extra)


def _model(mc: dict[str, Any]) -> ErrorModel:
    return ErrorModel.circle(mc["v_d"], mc["omega_d"], mc["dt"], q=mc["q"], r=mc["r"])


def _make_plant(kind: str, robot: Robot, dt: float) -> Any:
    """A plant of ``kind`` whose wheels are ``robot``'s."""
    if kind == "kinematic":
        return KinematicPlant(robot, dt=dt)
    from dm_tasks.plant import MujocoPlant  # MuJoCo is an extra: imported when used

    if not np.isclose(dt, robot.dt):
        raise ValidationError("dt", f"the MuJoCo plant runs at the robot's {robot.dt} s")
    return MujocoPlant(robot)


def _learn_kwargs(mc: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    return {"iterations": mc["iterations"], "steps": mc["steps"],
            "noise_std": float(over.get("noise_std", mc["noise_std"])), "tol": mc["tol"],
            "max_inner": int(mc.get("max_inner", 50)),
            "noise_hold": int(over.get("noise_hold", 1)),
            "wheel_input": over.get("wheel_input", "applied"),
            "method": over.get("method", "q_learning")}


def monte_carlo(cfg: dict[str, Any], progress: bool = False) -> pd.DataFrame:
    """The Monte Carlo: one row per seed and iteration.

    Seed ``s`` draws the initial guess and the exploration noise from
    ``numpy.random.default_rng(s)``. A seed whose data cannot identify the parameters
    (:class:`~gmpc.learning.NotIdentifiableError`) keeps its iteration-0 row and gets
    its error message in ``error``; it is counted by :func:`report`, never dropped.

    Returns:
        Columns ``seed, iteration, r, l, e_p_rmse, e_p_final`` (m), then
        ``inner_iterations, converged, saturation_fraction`` (of the iteration's data
        steps), ``error``.

    """
    mc = cfg["monte_carlo"]
    model = _model(mc)
    truth = get_robot(mc["robot"]).with_wheels(mc["true_wheel_radius"], mc["true_track"])
    drive = WheelDrive(_make_plant("kinematic", truth, mc["dt"]))
    rows = []
    for seed in range(mc["seeds"]):
        rng = np.random.default_rng(seed)
        r0 = float(rng.uniform(*mc["guess_wheel_radius"]))
        l0 = float(rng.uniform(*mc["guess_track"]))
        error = ""
        try:
            hist = learn_wheels(drive, model, r0, l0, rng, **_learn_kwargs(mc, {}))
        except NotIdentifiableError as exc:
            error = str(exc)
            hist = [LearningIteration(0, r0, l0, model.lqr(model.B(r0, l0)))]
        for h in hist:
            e = evaluate(drive, model, h.policy, steps=mc["evaluation_steps"])
            rows.append({"seed": seed, "iteration": h.iteration, "r": h.wheel_radius,
                         "l": h.track, "e_p_rmse": float(np.sqrt(np.mean(e ** 2))),
                         "e_p_final": float(e[-1]), "inner_iterations": h.inner_iterations,
                         "converged": h.converged,
                         "saturation_fraction": h.saturation_fraction, "error": error})
        if progress:
            last = rows[-1]
            print(f"seed {seed}: r {last['r']:.5f} m, l {last['l']:.4f} m, "
                  f"e_p RMSE {last['e_p_rmse']:.2e} m {error}", flush=True)
    return pd.DataFrame(rows)


def _plant_robots(p: dict[str, Any]) -> tuple[Robot, Robot]:
    """``(nominal, true)`` robots of a plant table."""
    nominal = get_robot(p["robot"])
    return nominal, nominal.with_wheels(p["true_wheel_radius"], p["true_track"])


def learn_on_plants(cfg: dict[str, Any], progress: bool = False
                    ) -> tuple[pd.DataFrame, dict[str, tuple[float, float]]]:
    """Learn ``(r, l)`` on each mismatched plant, starting from the nominal robot's wheels.

    Each plant table names its route (``method``), exploration (``noise_std``,
    ``noise_hold``) and recorded input (``wheel_input``); the rest (circle, dt, weights,
    steps, iterations, tolerance) is the Monte Carlo's. Both routes run on every plant
    (the other one with the same settings) and both are recorded; the table's route gives
    the learned parameters. A route the data cannot support records its error.

    Returns:
        ``(rows, learned)``: rows with columns ``plant, method, used, iteration, r, l,
        inner_iterations, converged, saturation_fraction, error``; ``learned[name] = (r, l)``
        of the used route's last iteration.

    Raises:
        NotIdentifiableError: The used route of a plant cannot identify its parameters
            (the tracking would have no learned parameters).

    """
    mc = cfg["monte_carlo"]
    model = _model(mc)
    rows: list[dict[str, Any]] = []
    learned: dict[str, tuple[float, float]] = {}
    for p in cfg.get("plants", []):
        nominal, true = _plant_robots(p)
        used = p.get("method", "q_learning")
        for method in (used, *[m for m in METHODS if m != used]):
            drive = WheelDrive(_make_plant(p["plant"], true, mc["dt"]))
            rng = np.random.default_rng(int(p.get("seed", 0)))
            t0 = time.perf_counter()
            try:
                hist = learn_wheels(drive, model, nominal.wheel_radius, nominal.effective_track,
                                    rng, **_learn_kwargs(mc, {**p, "method": method}))
                error = ""
            except NotIdentifiableError as exc:
                if method == used:
                    raise
                hist, error = [], str(exc)
            for h in hist:
                rows.append({"plant": p["name"], "method": method, "used": method == used,
                             "iteration": h.iteration, "r": h.wheel_radius, "l": h.track,
                             "inner_iterations": h.inner_iterations, "converged": h.converged,
                             "saturation_fraction": h.saturation_fraction, "error": ""})
            if error:
                rows.append({"plant": p["name"], "method": method, "used": False,
                             "iteration": -1, "r": np.nan, "l": np.nan, "inner_iterations": 0,
                             "converged": False, "saturation_fraction": np.nan,
                             "error": error})
            if method == used:
                learned[p["name"]] = (hist[_LAST].wheel_radius, hist[_LAST].track)
            if progress:
                got = "failed" if error else f"r {hist[_LAST].wheel_radius:.5f} m, " \
                                             f"l {hist[_LAST].track:.4f} m"
                print(f"{p['name']} ({method}): {got} in {time.perf_counter() - t0:.1f} s",
                      flush=True)
    return pd.DataFrame(rows), learned


def _tracking_reference(tr: dict[str, Any], dt: float) -> Reference:
    return butterfly(tr["scale"], dt, int(round(tr["duration"] / dt)), period=tr["period"])


def tracking(cfg: dict[str, Any], learned: dict[str, tuple[float, float]],
             progress: bool = False) -> pd.DataFrame:
    """Every controller × parameter set × plant × start; one row per closed-loop run.

    The plant has the true wheels; the controller's ``(μ, ω)`` is mixed into wheel speeds
    with the wheels of the parameter set (:class:`gmpc.learning.WheelDrive`), the
    controller's limits are the nominal robot's. A step whose solver failed is counted in
    ``failed_steps`` (the controller's fallback drove it).

    Returns:
        Columns ``controller, parameters, plant, e_p_rmse`` (m), then ``start, e_p_max``
        (m), ``failed_steps``, ``wall_time_s``.

    """
    tr = cfg["tracking"]
    rows = []
    for p in cfg.get("plants", []):
        nominal, true = _plant_robots(p)
        ref = _tracking_reference(tr, nominal.dt)
        models = {"nominal": nominal, "learned": nominal.with_wheels(*learned[p["name"]]),
                  "true": true}
        for c in tr["controllers"]:
            ctrl = make_controller(c["controller"], ref, _spec(c, nominal.name, ref.dt))
            for si, offset in enumerate(tr["starts"]):
                start = ref.poses[0] @ se2.from_xytheta(offset)
                for name in PARAMETERS:
                    t0 = time.perf_counter()
                    drive = WheelDrive(_make_plant(p["plant"], true, ref.dt), model=models[name])
                    rec = closed_loop(ctrl, drive, ref, start=start)
                    s = rec.summary()
                    rows.append({"controller": c["label"], "parameters": name,
                                 "plant": p["name"], "e_p_rmse": s["e_p_rmse"],
                                 "start": si, "e_p_max": s["e_p_max"],
                                 "failed_steps": int(s["failures"]),
                                 "wall_time_s": time.perf_counter() - t0})
                    if progress:
                        print(f"{p['name']} {c['label']} start {si} {name}: e_p RMSE "
                              f"{s['e_p_rmse']:.3g} m", flush=True)
    return pd.DataFrame(rows)


def _fmt(v: Any) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (float, np.floating)):
        return "nan" if not np.isfinite(v) else f"{v:.4g}"
    return str(v)


def _markdown(df: pd.DataFrame) -> str:
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(_fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines) + "\n"


def _stats(mc_rows: pd.DataFrame) -> dict[str, dict[str, float]]:
    """Mean, std and max per quantity over the guess, iterations 1–3 pooled, the last."""
    ok = mc_rows[mc_rows["error"] == ""]
    last = int(ok["iteration"].max()) if len(ok) else 0
    groups = {"initial": ok[ok["iteration"] == 0], "learned": ok[ok["iteration"] >= 1],
              "final": ok[ok["iteration"] == last]}
    out: dict[str, dict[str, float]] = {}
    for g, d in groups.items():
        for q in ("r", "l", "e_p_rmse", "e_p_final"):
            out[f"{q}_{g}"] = {"mean": float(d[q].mean()), "std": float(d[q].std(ddof=0)),
                               "max": float(d[q].max())}
    return out


def report(cfg: dict[str, Any], mc_rows: pd.DataFrame, plant_rows: pd.DataFrame,
           track_rows: pd.DataFrame) -> tuple[str, list[dict[str, Any]]]:
    """The study's Markdown report and its claims (each ``{"text", "holds", "value"}``).

    Claims (the ``[targets]`` table): the learned ``l`` and ``r`` (iterations 1–3 pooled
    over the seeds) have mean within ``±tol`` of the target and a spread no larger; the
    position RMSE of the guesses is within one standard deviation (over the seeds) of the
    reference table's mean, the learned ones' mean is at most the target; every seed
    learned; on every plant and for every controller, from the ``claim_start``, the
    learned parameters beat the nominal ones and come within ``tracking_within`` (relative)
    of the true ones.
    """
    tg, ref = cfg.get("targets", {}), cfg.get("reference_table", {})
    st = _stats(mc_rows)
    seeds = int(mc_rows["seed"].nunique())
    failed = sorted(set(mc_rows.loc[mc_rows["error"] != "", "seed"]))
    claims: list[dict[str, Any]] = []

    def claim(text: str, holds: bool, value: str) -> None:
        claims.append({"text": text, "holds": bool(holds), "value": value})

    claim(f"every seed learned ({seeds} seeds)", not failed, f"failed seeds: {failed}")
    for q, key in (("l", "track"), ("r", "wheel_radius")):
        if key in tg:
            target, tol = map(float, tg[key])
            for g in ("learned", "final"):
                m, s = st[f"{q}_{g}"]["mean"], st[f"{q}_{g}"]["std"]
                claim(f"learned {q} ({'iterations 1-3' if g == 'learned' else 'last iteration'}"
                      f") = {target} ± {tol} m", abs(m - target) <= tol and s <= tol,
                      f"{m:.5f} ± {s:.5f} m")
    if "e_p_rmse_initial" in ref:
        m, s = st["e_p_rmse_initial"]["mean"], st["e_p_rmse_initial"]["std"]
        r0 = float(ref["e_p_rmse_initial"][0])
        claim(f"position RMSE of the guesses ≈ {r0:.3g} m (within one std over the seeds)",
              abs(m - r0) <= s, f"{m:.3g} ± {s:.3g} m")
    if "e_p_rmse_learned_max" in tg:
        m = st["e_p_rmse_learned"]["mean"]
        claim(f"position RMSE after learning <= {tg['e_p_rmse_learned_max']:g} m (mean)",
              m <= float(tg["e_p_rmse_learned_max"]), f"{m:.3g} m (max "
                                                      f"{st['e_p_rmse_learned']['max']:.3g})")
    within = float(tg.get("tracking_within", 0.1))
    tr = cfg.get("tracking", {})
    piv = None
    if len(track_rows):
        piv = track_rows.pivot_table(index=["plant", "controller", "start"],
                                     columns="parameters", values="e_p_rmse").reset_index()
        piv = piv[["plant", "controller", "start", *PARAMETERS]]
        removed = (piv["nominal"] - piv["learned"]) / (piv["nominal"] - piv["true"])
        piv["mismatch_removed"] = removed
        cs = int(tr.get("claim_start", 0))
        for _, row in piv[piv["start"] == cs].iterrows():
            claim(f"{row['plant']}, {row['controller']}: learned beats nominal and is within "
                  f"{within:.0%} of true (start {cs})",
                  row["learned"] < row["nominal"] and row["learned"] <= (1 + within) * row["true"],
                  f"nominal {row['nominal']:.4g}, learned {row['learned']:.4g}, true "
                  f"{row['true']:.4g} m")
    lines = [f"# {cfg.get('title', 'Lie-algebra learning')}", "",
             str(cfg.get("description", "")).strip(), "",
             f"## Monte Carlo ({seeds} seeds)", "",
             "| quantity | reference: initial | ours: initial | reference: learned (it. 1-3) "
             "| ours: learned (it. 1-3) | ours: last iteration |", "|---|---|---|---|---|---|"]

    def ms(q: str, g: str, digits: int = 4) -> str:
        return f"{st[f'{q}_{g}']['mean']:.{digits}f} ± {st[f'{q}_{g}']['std']:.{digits}f}"

    def mm(q: str, g: str) -> str:
        return f"{st[f'{q}_{g}']['mean']:.3g} ({st[f'{q}_{g}']['max']:.3g})"

    def refv(key: str, fmt: str) -> str:
        v = ref.get(key)
        if v is None:
            return "-"
        return fmt.format(*v) if isinstance(v, list) else fmt.split(" ")[0].format(v)

    lines += [
        f"| track l (m), mean ± std | {refv('l_initial', '{:.4f} ± {:.4f}')} | {ms('l', 'initial')}"
        f" | {refv('l_learned', '{:.4f} ± {:.4f}')} | {ms('l', 'learned')} | {ms('l', 'final')} |",
        f"| wheel radius r (m), mean ± std | {refv('r_initial', '{:.4f} ± {:.4f}')} | "
        f"{ms('r', 'initial')} | {refv('r_learned', '{:.4f} ± {:.4f}')} | {ms('r', 'learned')}"
        f" | {ms('r', 'final')} |",
        f"| position RMSE (m), mean (max) | {refv('e_p_rmse_initial', '{:.3g} ({:.3g})')} | "
        f"{mm('e_p_rmse', 'initial')} | {refv('e_p_rmse_learned', '{:.3g} ({:.3g})')} | "
        f"{mm('e_p_rmse', 'learned')} | {mm('e_p_rmse', 'final')} |",
        f"| final position error (m), mean (max) | {refv('e_p_final_initial', '{:.3g}')} | "
        f"{mm('e_p_final', 'initial')} | {refv('e_p_final_learned', '{:.3g}')} | "
        f"{mm('e_p_final', 'learned')} | {mm('e_p_final', 'final')} |", ""]
    if len(plant_rows):
        lines += ["## Learning on the mismatched plants", "", _markdown(plant_rows)]
    if piv is not None:
        starts = ", ".join(f"{i} = {list(map(float, s))}" for i, s in enumerate(tr["starts"]))
        lines += ["## Tracking: e_p RMSE (m) with each parameter set", "",
                  f"Starts (offsets (x, y, θ) from the reference start): {starts}. "
                  "`mismatch_removed` = (nominal − learned) / (nominal − true).", "",
                  _markdown(piv)]
    lines += ["## Claims", ""]
    lines += [f"- {'holds' if c['holds'] else 'does NOT hold'}: {c['text']} ({c['value']})"
              for c in claims]
    return "\n".join(lines) + "\n", claims


def run_study(cfg: dict[str, Any], out: str | Path, progress: bool = False) -> dict[str, Any]:
    """Run the three parts; publish their tables and the report into ``out`` together.

    ``learning.csv``, ``plants.csv``, ``tracking.csv`` and ``lie_learning.md`` are
    published under one manifest (none is read back half-written).

    Returns:
        ``{"learning", "plants", "tracking"}`` DataFrames, ``"report"`` (Markdown) and
        ``"claims"``.

    """
    mc_rows = monte_carlo(cfg, progress=progress)
    plant_rows, learned = learn_on_plants(cfg, progress=progress)
    track_rows = tracking(cfg, learned, progress=progress) if cfg.get("tracking") else \
        pd.DataFrame(columns=["controller", "parameters", "plant", "e_p_rmse"])
    md, claims = report(cfg, mc_rows, plant_rows, track_rows)
    publish_files(out, {"learning.csv": mc_rows.to_csv(index=False),
                        "plants.csv": plant_rows.to_csv(index=False),
                        "tracking.csv": track_rows.to_csv(index=False),
                        "lie_learning.md": md})
    return {"learning": mc_rows, "plants": plant_rows, "tracking": track_rows, "report": md,
            "claims": claims}


def main(argv: list[str] | None = None) -> int:
    """``python -m analysis.learning [--quick] [--config FILE] --out DIR``.

    Exit status 1 when a Monte Carlo seed could not be learned (its row says why).
    """
    p = argparse.ArgumentParser(prog="python -m analysis.learning")
    p.add_argument("--out", required=True)
    p.add_argument("--config", default=str(_DEFAULT))
    p.add_argument("--quick", action="store_true")
    p.add_argument("--progress", action="store_true")
    a = p.parse_args(argv)
    cfg = load_config(a.config, quick=a.quick)
    res = run_study(cfg, a.out, progress=a.progress)
    print(res["report"], end="")
    print(f"tables: {Path(a.out) / 'learning.csv'}, {Path(a.out) / 'plants.csv'}, "
          f"{Path(a.out) / 'tracking.csv'}; report: {Path(a.out) / 'lie_learning.md'}")
    return 1 if (res["learning"]["error"] != "").any() else 0


if __name__ == "__main__":
    raise SystemExit(main())
