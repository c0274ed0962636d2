"""Closed-loop trajectories of every formulation x backend x solver, pinned to 1e-9.

``tests/data/pinned_trajectories.npz`` holds 60-step closed loops (inputs and poses, circle
and butterfly, fused and step-by-step, with and without the input lag) recorded before the
OCP refactor of issue #12; the refactor reproduced all 140 of them bit for bit. A change that
moves any of them by more than its tolerance changes what a controller computes and must
say why. Slow (about three minutes): ``make test-slow``.

A pin holds on another CPU only where the closed loop is contracting: there a change of the
rounding moves the trajectory in proportion. :data:`SPREAD` is each case's measured spread
(largest input difference over the four loops) when the start moves by ±1e-12 m, and a
case's tolerance is ``max(1e-9, 20 × spread)``. Four cases are not contracting (a 1e-12 m
move changes their inputs by 0.4-5.7: they turn the other way under saturation) and are
not pinned; :func:`test_unpinned_chaotic_loops_hold_their_bounds_from_every_start` bounds
them over perturbed starts instead.

``nmpc_lie-sqp_rti`` was re-pinned (issue #24): its QP's Hessian is now eigen-clipped by
default (convex; PIQP's answer to the indefinite exact Hessian followed the rounding); its
spread went from chaotic on the obstacle loops to 7.7e-10 here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gmpc import MPC, KinematicPlant, Spec, closed_loop
from gmpc.references import butterfly, circle
from gmpc.testing import perturbed_starts

PINNED = Path(__file__).with_name("data") / "pinned_trajectories.npz"


def cases() -> list[tuple[str, dict]]:
    cases = []
    for s in [
        "qpoases",
        "osqp",
        "daqp",
        "piqp",
        "proxqp",
        "hpipm",
        "highs",
        "sqp_rti",
        "sqpmethod",
        "ipopt",
    ]:
        cases.append(("gmpc-improved-" + s, dict(formulation="gmpc", solver=s)))
    for sch in ["naive", "naive-code"]:
        cases.append((f"gmpc-{sch}-daqp", dict(formulation="gmpc", scheme=sch)))
    for integ in ["zoh", "rk4"]:
        cases.append((f"gmpc-{integ}", dict(formulation="gmpc", integrator=integ)))
    cases.append(
        ("gmpc-multiple-daqp", dict(formulation="gmpc", solver="daqp", transcription="multiple"))
    )
    cases.append(("gmpc-lag-daqp", dict(formulation="gmpc", input_lag=0.05)))
    cases.append(
        (
            "gmpc-lag-piqp-multi",
            dict(formulation="gmpc", input_lag=0.05, solver="piqp", transcription="multiple"),
        )
    )
    cases.append(("gmpc-scale-dt", dict(formulation="gmpc", scale_by_dt=True)))
    cases.append(("gmpc-N50", dict(formulation="gmpc", horizon=50)))
    cases.append(("gmpc-N60-default", dict(formulation="gmpc", horizon=60)))
    for s in ["clarabel", "osqp", "scs"]:
        cases.append(("gmpc-cvxpy-" + s, dict(formulation="gmpc", backend="cvxpy", solver=s)))
    cases.append(
        (
            "gmpc-cvxpy-slow",
            dict(
                formulation="gmpc",
                backend="cvxpy",
                solver="clarabel",
                solver_options={"fast": False},
            ),
        )
    )
    for s in ["ipopt", "sqpmethod", "sqp_rti", "fatrop"]:
        cases.append(("nmpc_lie-" + s, dict(formulation="nmpc_lie", solver=s)))
        cases.append(("nmpc_euler-" + s, dict(formulation="nmpc_euler", solver=s)))
    for sch in ["wrapped", "1-cos"]:
        cases.append((f"nmpc_euler-{sch}", dict(formulation="nmpc_euler", scheme=sch)))
    cases.append(("nmpc_lie-lag", dict(formulation="nmpc_lie", input_lag=0.05)))
    return cases


#: Measured spread of each case's inputs under a ±1e-12 m move of the start (AMD EPYC,
#: OpenBLAS; the cases not listed: below 1.3e-10).
SPREAD = {"gmpc-improved-hpipm": 8.2e-9, "gmpc-scale-dt": 3.3e-9,
          "gmpc-cvxpy-clarabel": 4.2e-8, "gmpc-cvxpy-osqp": 4.0e-8, "gmpc-cvxpy-slow": 4.2e-8,
          "nmpc_lie-ipopt": 6.8e-10, "nmpc_lie-sqp_rti": 7.7e-10, "nmpc_lie-fatrop": 5.1e-10}
#: Not contracting: the spread under a ±1e-12 m move of the start (not pinned).
CHAOTIC = {"gmpc-lag-daqp": 0.44, "gmpc-lag-piqp-multi": 0.41, "nmpc_lie-sqpmethod": 5.68,
           "nmpc_lie-lag": 2.84}
REFS = {"circle": circle(0.15, 0.2, 0.02, 60), "butterfly": butterfly(0.2, 0.02, 60)}
STARTS = {"circle": (-0.06, -0.06, 0.1), "butterfly": (0.02, -0.03, 0.3)}


@pytest.mark.slow
@pytest.mark.parametrize("name, kw", [c for c in cases() if c[0] not in CHAOTIC],
                         ids=[c[0] for c in cases() if c[0] not in CHAOTIC])
def test_closed_loops_match_the_pinned_trajectories(name, kw):
    pinned = np.load(PINNED)
    atol = max(1e-9, 20 * SPREAD.get(name, 0.0))
    for fused in (True, False):
        for rname, ref in REFS.items():
            run = closed_loop(
                MPC(Spec(**kw), ref, fused=fused),
                KinematicPlant("turtlebot3"),
                ref,
                start=STARTS[rname],
            )
            key = f"{name}|{'fused' if fused else 'unfused'}|{rname}"
            np.testing.assert_allclose(run.u, pinned[key + "|u"], rtol=0, atol=atol)
            np.testing.assert_allclose(run.pose, pinned[key + "|pose"], rtol=0, atol=atol)


@pytest.mark.slow
@pytest.mark.parametrize("name, kw", [c for c in cases() if c[0] in CHAOTIC],
                         ids=[c[0] for c in cases() if c[0] in CHAOTIC])
def test_unpinned_chaotic_loops_hold_their_bounds_from_every_start(name, kw):
    # the properties that hold on every rounding path: no failed step, the inputs in the
    # box, and the 60-step transient's e_p RMSE below 0.1 m (measured 0.027-0.080 m)
    for rname, ref in REFS.items():
        for start in perturbed_starts(STARTS[rname]):
            rec = closed_loop(MPC(Spec(**kw), ref), KinematicPlant("turtlebot3"), ref,
                              start=start)
            s = rec.summary()
            assert s["failures"] == 0
            assert np.all(np.abs(rec.u) <= np.array([0.22, 2.84]) + 1e-12)
            assert s["e_p_rmse"] < 0.1
