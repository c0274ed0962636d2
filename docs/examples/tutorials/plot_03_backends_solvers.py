"""
Switching backend and solver
============================

The formulation is written once, symbolically; a backend turns it into a solver problem.
Switching is two spec fields, ``backend`` and ``solver``. This tutorial checks that every
installed QP solver returns the same plan for the same GMPC problem, compares their speed in
closed loop, and shows what happens when a combination does not make sense.
"""

# %%
import dataclasses

import casadi as ca
import cvxpy as cp
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

import problems
from gmpc import KinematicPlant, Spec, closed_loop
from gmpc.compile import compile_problem
from gmpc.controllers import MPC
from gmpc.errors import ValidationError
from gmpc.lie import se2
from gmpc.references import circle

ref = circle(mu=0.15, omega=0.15, dt=0.02, steps=250)  # 5 s
base = Spec()  # GMPC, improved, casadi/daqp

# %%
# Which solvers are installed
# ---------------------------
# CasADi's conic (QP) plugins, its NLP plugins (which also accept a QP) and CVXPY's solvers.

candidates = [("casadi", s) for s in ("daqp", "qpoases", "osqp", "hpipm", "piqp", "proxqp")
              if ca.has_conic(s)]
candidates += [("casadi", s) for s in ("ipopt",) if ca.has_nlpsol(s)]
installed = {s.lower() for s in cp.installed_solvers()}
candidates += [("cvxpy", s) for s in ("clarabel", "osqp") if s in installed]
candidates

# %%
# The same QP, every solver
# -------------------------
# Solve one problem instance (the error at the start of the Fig. 5 run) with each
# combination and compare the first planned input and the whole plan with DAQP's.

form = problems.get("gmpc")
start = se2.from_xytheta(np.array([-0.06, -0.06, 0.0]))
x_init = form.initial_state(start, ref.poses[0])          # psi_0 = Log(X_d^-1 X)
params = form.reference_params(ref)[: base.horizon + 1]   # p_k = (zeta_d, u_d), k = 0..N

plans, rows = {}, []
for backend, solver in candidates:
    spec = dataclasses.replace(base, backend=backend, solver=solver)
    problem = compile_problem(spec)
    res = problem.solve(x_init, params)
    plans[f"{backend}/{solver}"] = res.u
    rows.append({"backend": backend, "solver": solver, "status": res.status.value,
                 "u0_mu": res.u[0, 0], "u0_omega": res.u[0, 1], "cost": res.cost,
                 "build_s": problem.build_time_s})
ref_plan = plans["casadi/daqp"]
single = pd.DataFrame(rows)
single["max |u - u_daqp|"] = [np.abs(p - ref_plan).max() for p in plans.values()]
single

# %%
# The solvers agree to their tolerances (the first-order OSQP loosest). A check you can
# put in a test:

assert (single["max |u - u_daqp|"] < 1e-4).all()

# %%
# Closed loop with each
# ---------------------
# Same run, one row per solver; ``controller_time_median_s`` is the controller's wall time per
# step including the backend's Python work.

loop_rows = []
for backend, solver in candidates:
    spec = dataclasses.replace(base, backend=backend, solver=solver)
    run = closed_loop(MPC(spec, ref), KinematicPlant("turtlebot3"), ref,
                      start=(-0.06, -0.06, 0.0))
    s = run.summary()
    loop_rows.append({"solver": f"{backend}/{solver}", "e_p_rmse": s["e_p_rmse"],
                      "median_ms": 1e3 * s["controller_time_median_s"],
                      "p95_ms": 1e3 * s["controller_time_p95_s"], "failures": s["failures"]})
loop = pd.DataFrame(loop_rows).set_index("solver")
loop

# %%
fig, ax = plt.subplots(figsize=(6, 3.2), layout="constrained")
ax.barh(loop.index, loop["median_ms"], xerr=[np.zeros(len(loop)),
                                              loop["p95_ms"] - loop["median_ms"]])
ax.set(xlabel="controller time per step [ms] (median, bar to p95)", xscale="log",
       title="GMPC on a 5 s circle")
plt.show()

# %%
# Transcription (CasADi)
# ----------------------
# CasADi QP solvers get the *condensed* QP (states eliminated) by default, HPIPM and the
# NLP solvers the multiple-shooting one. The spec can force either; the solution is the
# same problem's.

for transcription in ("condensed", "multiple"):
    spec = dataclasses.replace(base, solver="qpoases", transcription=transcription)
    res = compile_problem(spec).solve(x_init, params)
    print(f"{transcription:>9}: |u - u_daqp| = {np.abs(res.u - ref_plan).max():.1e}")

# %%
# Nonlinear formulations
# ----------------------
# The NMPCs are NLPs and take CasADi's NLP solvers; the Lie-group NMPC prefers the SQP
# method (its default), IPOPT works too.

for solver in ("sqpmethod", "ipopt"):
    spec = Spec(formulation="nmpc_lie", solver=solver)
    run = closed_loop(MPC(spec, ref), KinematicPlant("turtlebot3"), ref,
                      start=(-0.06, -0.06, 0.0))
    s = run.summary()
    print(f"nmpc_lie/{solver:<9}  e_p RMSE {s['e_p_rmse']:.4f} m, "
          f"median {1e3 * s['controller_time_median_s']:.2f} ms per step")

# %%
# Combinations that do not make sense
# -----------------------------------
# Are refused when the spec is made, with a message saying what to do:

for bad in (dict(formulation="nmpc_euler", backend="cvxpy"),
            dict(formulation="nmpc_lie", solver="daqp"),
            dict(solver="qpoasis")):
    try:
        Spec(**bad)
    except ValidationError as exc:
        print(f"{bad}:\n    {type(exc).__name__}: {exc}\n")
