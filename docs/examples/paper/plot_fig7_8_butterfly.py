"""
Figs. 7 and 8: the butterfly on both robots
===========================================

**Paper claim** (section IV-A, "Butterfly-shaped Trajectory Tracking Comparison",
Figs. 7–8): on the Turtlebot 3 all three controllers track the figure-eight well. On the
Scout mini FBC fails (the same gains cannot cope with the four-wheel model's residuals),
NMPC does not follow the reference velocities closely, which gives large position and
orientation errors and a rough path, while GMPC tracks the reference velocities closely and
its path is smooth.

**Experiments** ``experiments/fig7.toml`` and ``experiments/fig8.toml``, one 50 s period of
:math:`x = s\\sin(4\\pi t/T)`, :math:`y = s\\sin(2\\pi t/T)` (:math:`s = 0.2` m for the
Turtlebot 3, 1.8 m for the Scout mini), starting on the reference. On the exact kinematic
plant every controller tracks a reference it starts on perfectly, so the comparison is run
on the **MuJoCo** models of :mod:`dm_tasks` (wheel servos, tyre contacts, skid steering),
which play the role of the paper's robots. A first docs build runs the experiments'
``[quick]`` form (the first 12.5 s of the period); a build with ``GMPC_DOCS_FULL=1`` runs
the whole period once and later builds reuse it (``docs/examples/paper/_results.py``).
"""

# %%
# Besides the three controllers of the experiment files we run GMPC two more ways (see
# the verdict for why): with the official weights and the wheel servos' lag in its
# prediction model (``Spec(input_lag=τ)``, τ identified from a simulated step response by
# :func:`dm_tasks.identify.input_lag`), and with a 100× larger input weight,
# :math:`R = 30\,I`, by adding controller entries to the experiment's TOML data.
import tomllib

import matplotlib.pyplot as plt
import pandas as pd
from _results import results as experiment_results

from analysis import plots, style, tables
from analysis.experiment import EXPERIMENTS_DIR, Experiment
from dm_tasks.identify import input_lag

results = {}
for name in ("fig7", "fig8"):
    data = tomllib.loads((EXPERIMENTS_DIR / f"{name}.toml").read_text())
    tau = input_lag(data["robot"])
    print(f"{data['robot']}: identified input lag tau = {tau:.4f} s")
    data["controllers"] += [
        {"label": "GMPC + servo lag", "controller": "gmpc", "preset": "official",
         "input_lag": round(tau, 4)},
        {"label": "GMPC R=30", "controller": "gmpc", "preset": "official", "R": [30.0, 30.0]},
    ]
    data["name"] = name  # the results folder: fig7-variants, fig8-variants
    results[name] = experiment_results(Experiment.from_dict(data), plant="mujoco",
                                       tag="variants")
    res = results[name]
    print(res.experiment.title, f"({res.steps.t.max():.1f} s of the butterfly, "
          f"{res.executed} runs executed now, {res.reused} reused)")

# %%
# Results
# -------

metrics = ["e_p_rmse", "e_p_max", "e_R_rmse", "e_R_max", "tv_omega", "saturation_fraction"]
rows = []
for res in results.values():
    s = tables.means(res.summary, metrics)
    rows.append(s.assign(robot=res.experiment.robot).set_index("robot", append=True))
pd.concat(rows)

# %%
claims = pd.concat([pd.DataFrame(r.claims).assign(experiment=n) for n, r in results.items()])
claims[["experiment", "text", "lhs_value", "op", "rhs_value", "holds"]]

# %%
# One figure per robot, its panels split so that none overlays more than three
# controllers: left the paper's three, right GMPC with the official weights against its
# two variants. Colours are per controller label (:mod:`analysis.style`, which knows
# "GMPC + servo lag"); the new label gets one there too, so that a colour means the same
# controller in every panel.
style.CONTROLLER_COLORS["GMPC R=30"] = "tab:olive"
PAPER = ["GMPC", "NMPC", "FBC"]
VARIANTS = ["GMPC", "GMPC + servo lag", "GMPC R=30"]
for res in results.values():
    fig, axes = plt.subplots(2, 2, figsize=(9, 7.2), layout="constrained")
    for col, (labels, what) in enumerate([(PAPER, "the paper's controllers"),
                                          (VARIANTS, "GMPC variants")]):
        sub = res.steps[res.steps["label"].isin(labels)]
        plots.plot_paths(axes[0, col], sub, order=labels)
        plots.plot_errors(axes[1, col], sub, "e_p", order=labels, log=True)
        axes[0, col].set_title(what)
    fig.suptitle(f"{res.experiment.paper}: {res.experiment.robot} (MuJoCo)")
    plt.show()

# %%
# **Verdict.** Partly reproduced, and the MuJoCo models add a lesson of their own.
#
# * With the official weights (:math:`Q = \mathrm{diag}(2\cdot10^4, 2\cdot10^4,
#   2\cdot10^3)`, :math:`R = 0.3\,I`) GMPC makes the angular velocity chatter on both
#   MuJoCo robots (look at ``tv_omega``): the weights are tuned for a robot that applies
#   the commanded twist instantly, and the servo lag of the simulated wheels is not in the
#   model. The paper's heading claim (GMPC's heading RMSE below the NMPC's) then does not
#   hold: ``fig7.toml`` keeps it as a claim of the exact kinematic plant, and it fails here;
#   on the Scout mini the two tie, and ``fig8.toml`` states the tie as measured.
# * Putting the lag into the model fixes the cause with the same weights: the applied
#   input becomes two more states of the (still convex) QP, ``Spec(input_lag=τ)``
#   (:func:`gmpc.lag.with_input_lag`), with τ from a step response of the simulated
#   robot. On the Turtlebot 3 the chatter is gone and the lag-aware GMPC has by far the
#   smallest errors (``experiments/servo_lag.toml`` runs this case with its claims). On
#   the Scout mini it cuts GMPC's errors and its ``tv_omega`` by more than half, but the
#   skid-steered base's slip, which none of the kinematic models has, keeps some chatter.
# * Detuning instead, :math:`R = 30\,I`, removes the chatter on both robots, with larger
#   errors than the lag-aware GMPC on the Turtlebot 3 and the smoothest GMPC on the Scout
#   mini, where the NMPC keeps the smallest position error (the lines printed below say
#   which controller is best on each metric in this build).
# * The paper's Fig. 8 contrast — FBC failing on the Scout mini — is **not** reproduced on
#   our model: FBC tracks it. Our skid-steer model is an idealization (one
#   effective-track factor, Coulomb contacts; :mod:`gmpc.robots`, :mod:`dm_tasks.models`)
#   without the residuals of the real robot.

table = pd.concat(rows)
for robot, group in table.groupby(level="robot", sort=False):
    best = {m: group[m].droplevel("robot").idxmin() for m in ("e_p_rmse", "e_R_rmse")}
    print(f"{robot}: smallest e_p RMSE {best['e_p_rmse']}, smallest e_R RMSE {best['e_R_rmse']}")
