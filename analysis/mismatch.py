"""Model-mismatch study: controllers against a plant whose gains and lag they do not know.

``experiments/mismatch.toml`` sets a butterfly, a grid of actuator gains ``(g_μ, g_ω)``
(the kinematic plant's ``gain``) and of first-order input lags (its ``input_lag``), and
the controllers: GMPC (official weights), GMPC with the input-lag model
(``Spec(input_lag=model_lag)``), the Euler NMPC (IPOPT) and the Lie-group NMPC (SQP
real-time iteration: with IPOPT it needs about 0.1 s a step on the mismatched plant), both
with the official weights, and FBC. :func:`run_mismatch` runs every controller on every
grid point and returns one row per run (``e_p_rmse``, ``e_R_rmse``, ``failed``);
:func:`heatmap` draws e_p RMSE over ``(g_μ, g_ω)`` per controller, failed cells marked.

Measured (full grid, 50 s): FBC fails in every cell with ``g_ω = 0.1`` (0.90 m RMSE at the
paper's ``(0.46, 0.1)``), the MPCs only where ``g_μ = 0.1`` makes the butterfly's speed
unreachable (GMPC 0.044 m, Euler NMPC 0.17 m, Lie NMPC 0.042 m at ``(0.46, 0.1)``).

``experiments/mismatch_mujoco.toml`` (``plant = "mujoco"``) runs the same on the
``official_scout_mini`` MuJoCo model: its command stage
(:attr:`dm_tasks.official.OfficialParams.command_gain`, ``command_lag``) scales the
command by ``g / native_gain`` (the grid is in effective gains; ``native_gain`` = the
model's own gains from rest, 0.463 and 0.112) and lags it, in front of the model's own
slip and yaw creep. Measured (12 lag-free cells, 50 s): FBC fails in every cell with
``g_ω = 0.112`` (1.00 m at the paper's robot), GMPC and the Euler NMPC in none (0.057 m
and 0.167 m there); a 50 ms command lag on the paper's robot makes GMPC fail (3.3 m)
but not GMPC with the lag model (0.071 m).

Why Fig. 8's FBC fails: the error-feedback law has fixed gains; with ``g_ω ≈ 0.1`` its
heading loop has a tenth of its designed gain and the heading error it needs to turn
grows until the robot leaves the curve. The MPCs re-plan from the measured pose every
step, so a weak yaw response shows up as a persistent error that the next plan asks
more ω for (up to the 5 rad/s limit): they track with a larger error but do not fail.

Command line::

    gmpc experiment mismatch [--quick] --out DIR     (or python -m analysis.mismatch)
    gmpc experiment mismatch_mujoco [--quick] --out DIR
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gmpc.controllers import make_controller
from gmpc.errors import ValidationError, unknown_name
from gmpc.loop import closed_loop
from gmpc.plants import KinematicPlant
from gmpc.references import butterfly
from gmpc.robots import get_robot
from gmpc.spec import Spec

__all__ = ["CONTROLLERS", "load_config", "grid", "run_mismatch", "heatmap", "main"]

#: Controller labels the study knows.
CONTROLLERS = ("GMPC", "GMPC + lag model", "NMPC (Euler)", "NMPC (Lie)", "FBC")
_KEYS = ("runner", "title", "description", "robot", "plant", "native_gain", "scale",
         "duration", "gain_mu", "gain_omega", "lag", "at_lags", "model_lag", "fail_e_p_rmse",
         "controllers", "quick")
#: Plants a study runs on.
PLANTS = ("kinematic", "mujoco")
_DEFAULT = Path(__file__).resolve().parent.parent / "experiments" / "mismatch.toml"


def load_config(path: str | Path = _DEFAULT, quick: bool = False) -> dict[str, Any]:
    """Read the study's TOML (``quick`` applies its ``[quick]`` table).

    Raises:
        ValidationError: An unknown key or controller.

    """
    cfg = tomllib.loads(Path(path).read_text())
    for k in cfg:
        if k not in _KEYS:
            raise unknown_name("mismatch key", k, _KEYS)
    q = cfg.pop("quick", {})
    if quick:
        cfg.update(q)
    for c in cfg["controllers"]:
        if c not in CONTROLLERS:
            raise unknown_name("controllers", c, CONTROLLERS)
    cfg.setdefault("plant", "kinematic")
    if cfg["plant"] not in PLANTS:
        raise unknown_name("plant", cfg["plant"], PLANTS)
    if cfg["plant"] == "mujoco":
        from dm_tasks.official import is_official  # MuJoCo is an extra: imported when used

        robot = get_robot(cfg["robot"])
        if not is_official(robot):
            raise ValidationError("robot", "the MuJoCo study sweeps the command stage of an "
                                           f"official_* model, got {robot.name!r}")
        native = np.asarray(cfg.get("native_gain", ()), dtype=float)
        if native.shape != (2,) or not np.all(native > 0):
            raise ValidationError("native_gain", "the MuJoCo study needs the model's own "
                                                 "(g_mu, g_omega) > 0, e.g. [0.463, 0.112]")
    return cfg


def grid(cfg: dict[str, Any]) -> list[tuple[float, float, float]]:
    """Grid points ``(g_μ, g_ω, lag)`` of a study.

    Every gain pair at lag 0; every lag at each gain pair of ``at_lags`` (default ``(1, 1)``
    and the official Scout mini's ``(0.46, 0.1)``) that is on the gain grid.
    """
    pts = [(gm, go, 0.0) for gm, go in itertools.product(cfg["gain_mu"], cfg["gain_omega"])]
    for g in [tuple(map(float, g)) for g in cfg.get("at_lags", ((1.0, 1.0), (0.46, 0.1)))]:
        if g[0] in cfg["gain_mu"] and g[1] in cfg["gain_omega"]:
            pts += [(g[0], g[1], float(lag)) for lag in cfg["lag"] if lag > 0]
    return pts


def _controller(label: str, ref: Any, robot: str, model_lag: float) -> Any:

    if label == "FBC":
        return make_controller("fbc", ref)
    form = {"GMPC": "gmpc", "GMPC + lag model": "gmpc", "NMPC (Euler)": "nmpc_euler",
            "NMPC (Lie)": "nmpc_lie"}[label]
    extra = {"solver": "sqp_rti"} if form == "nmpc_lie" else {}  # IPOPT: ~0.1 s a step here
    spec = Spec.preset("official", formulation=form, robot=robot, dt=ref.dt, **extra)
    if label == "GMPC + lag model":
        spec = dataclasses.replace(spec, input_lag=model_lag)
    return make_controller(form, ref, spec)


def _plant(cfg: dict[str, Any], ref: Any, gm: float, go: float, lag: float) -> Any:
    """The plant of one grid point: kinematic, or the official MuJoCo model's command stage.

    On MuJoCo the grid's gains are the *effective* ones: the model already has its own
    ``native_gain`` (the paper's simulated Scout mini: 0.463 forward, 0.112 yaw, from
    rest), so the command stage multiplies by ``g / native_gain``.
    """
    robot = get_robot(cfg["robot"])
    if cfg["plant"] == "kinematic":
        return KinematicPlant(robot, dt=robot.dt, start=ref.poses[0], gain=(gm, go),
                              input_lag=lag)
    from dm_tasks.official import official_params_for  # MuJoCo is an extra
    from dm_tasks.plant import MujocoPlant

    native = np.asarray(cfg["native_gain"], dtype=float)
    params = dataclasses.replace(official_params_for(robot),
                                 command_gain=(gm / native[0], go / native[1]),
                                 command_lag=float(lag))
    return MujocoPlant(robot, ref, start=ref.poses[0], model_params=params)


def run_mismatch(cfg: dict[str, Any]) -> pd.DataFrame:
    """Run every controller on every :func:`grid` point; one row per run.

    The plant is ``cfg["plant"]``: the kinematic plant with actuator gains and an input
    lag, or (``"mujoco"``) the official MuJoCo robot whose command stage
    (:attr:`dm_tasks.official.OfficialParams.command_gain`, ``command_lag``) sets the
    effective gains and adds the lag in front of its own dynamics.

    Returns:
        Columns ``plant, controller, gain_mu, gain_omega, lag, e_p_rmse, e_R_rmse, e_p_max,
        saturation_fraction, failed`` (``failed``: e_p RMSE above ``fail_e_p_rmse`` or
        not finite).

    """
    robot = get_robot(cfg["robot"])
    steps = int(round(cfg["duration"] / robot.dt))
    ref = butterfly(cfg["scale"], robot.dt, steps)
    rows = []
    for label in cfg["controllers"]:
        ctrl = _controller(label, ref, robot.name, float(cfg["model_lag"]))
        for gm, go, lag in grid(cfg):
            plant = _plant(cfg, ref, gm, go, lag)
            s = closed_loop(ctrl, plant, ref, start=ref.poses[0]).summary()
            rmse = s["e_p_rmse"]
            rows.append({"plant": cfg["plant"], "controller": label, "gain_mu": gm,
                         "gain_omega": go, "lag": lag,
                         "e_p_rmse": rmse, "e_R_rmse": s["e_R_rmse"],
                         "e_p_max": s["e_p_max"],
                         "saturation_fraction": s["saturation_fraction"],
                         "failed": bool(not np.isfinite(rmse) or rmse > cfg["fail_e_p_rmse"])})
    return pd.DataFrame(rows)


def heatmap(runs: pd.DataFrame, out: str | Path) -> Path:
    """Write ``out/mismatch_heatmap.png`` and return its path.

    e_p RMSE over ``(g_μ, g_ω)`` at lag 0, one panel per controller (log colour scale; a
    cross marks a failed run).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    df = runs[runs["lag"] == 0.0]
    labels = list(dict.fromkeys(df["controller"]))
    if not labels:
        raise ValidationError("runs", "no lag-0 runs to draw")
    fig, axes = plt.subplots(1, len(labels), figsize=(3.2 * len(labels), 3.2), squeeze=False)
    vmin, vmax = max(df["e_p_rmse"].min(), 1e-5), max(df["e_p_rmse"].max(), 1e-4)
    im = None
    for ax, label in zip(axes[0], labels, strict=True):
        p = df[df["controller"] == label].pivot(index="gain_omega", columns="gain_mu",
                                                values="e_p_rmse")
        f = df[df["controller"] == label].pivot(index="gain_omega", columns="gain_mu",
                                                values="failed")
        shown = np.clip(p.to_numpy(), vmin, vmax)  # an exact 0 at the colour scale's floor
        im = ax.imshow(shown, origin="lower", norm=LogNorm(vmin, vmax), cmap="viridis")
        for (i, j), bad in np.ndenumerate(f.to_numpy()):
            if bad:
                ax.text(j, i, "×", ha="center", va="center", color="w", fontsize=14)
        ax.set_xticks(range(p.shape[1]), [f"{v:g}" for v in p.columns])
        ax.set_yticks(range(p.shape[0]), [f"{v:g}" for v in p.index])
        ax.set_xlabel("forward gain g_μ")
        if ax is axes[0][0]:
            ax.set_ylabel("yaw gain g_ω")
        ax.set_title(label)
    assert im is not None  # at least one panel
    fig.colorbar(im, ax=axes[0].tolist(), label="e_p RMSE [m]")
    path = Path(out) / "mismatch_heatmap.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _markdown(runs: pd.DataFrame) -> str:
    cols = list(runs.columns)
    fmt = [(f"{v:.4g}" if isinstance(v, float) else str(v)) for v in runs.to_numpy().ravel()]
    rows = [fmt[i:i + len(cols)] for i in range(0, len(fmt), len(cols))]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows]) + "\n"


def main(argv: list[str] | None = None) -> int:
    """``python -m analysis.mismatch [--quick] [--config FILE] --out DIR``."""
    p = argparse.ArgumentParser(prog="python -m analysis.mismatch")
    p.add_argument("--out", required=True)
    p.add_argument("--config", default=str(_DEFAULT))
    p.add_argument("--quick", action="store_true")
    a = p.parse_args(argv)
    cfg = load_config(a.config, quick=a.quick)
    runs = run_mismatch(cfg)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    runs.to_csv(out / "mismatch.csv", index=False)
    md = _markdown(runs)
    (out / "mismatch.md").write_text(md)
    heatmap(runs, out)
    print(md, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
