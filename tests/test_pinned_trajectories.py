"""Closed-loop trajectories of every formulation x backend x solver, pinned to 1e-9.

``tests/data/pinned_trajectories.npz`` holds 60-step closed loops (inputs and poses, circle
and butterfly, fused and step-by-step, with and without the input lag) recorded before the
OCP refactor of issue #12; the refactor reproduced all 140 of them bit for bit. A change that
moves any of them by more than 1e-9 changes what a controller computes and must say why.
Slow (about three minutes): ``make test-slow``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gmpc import MPC, KinematicPlant, Spec, closed_loop
from gmpc.references import butterfly, circle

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


@pytest.mark.slow
@pytest.mark.parametrize("name, kw", cases(), ids=[c[0] for c in cases()])
def test_closed_loops_match_the_pinned_trajectories(name, kw):
    pinned = np.load(PINNED)
    refs = {"circle": circle(0.15, 0.2, 0.02, 60), "butterfly": butterfly(0.2, 0.02, 60)}
    starts = {"circle": (-0.06, -0.06, 0.1), "butterfly": (0.02, -0.03, 0.3)}
    for fused in (True, False):
        for rname, ref in refs.items():
            run = closed_loop(
                MPC(Spec(**kw), ref, fused=fused),
                KinematicPlant("turtlebot3"),
                ref,
                start=starts[rname],
            )
            key = f"{name}|{'fused' if fused else 'unfused'}|{rname}"
            np.testing.assert_allclose(run.u, pinned[key + "|u"], rtol=0, atol=1e-9)
            np.testing.assert_allclose(run.pose, pinned[key + "|pose"], rtol=0, atol=1e-9)
