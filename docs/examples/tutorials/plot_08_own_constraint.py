r"""
Add your own constraint
=======================

A constraint kind is one class in one module: a frozen dataclass that subclasses
:class:`gmpc.kinds.registry.Declaration`, declares its keys, says which formulation
capabilities it needs, and writes its terms once as CasADi expressions through the OCP
object (so the CasADi and CVXPY backends, every solver and both NMPCs take it). Decorate
it with :func:`gmpc.kinds.registry.register` and every place that reads the registry
takes it: spec validation, TOML files, the error messages, ``gmpc list constraints``,
the run tables. Here: a rectangular workspace the robot must stay in,
:math:`x_{lo} \le p \le x_{hi}` (world frame). This page is executed by the test suite
(``tests/test_howto_own_constraint.py``).
"""

# %%
# The kind
# --------
# Its keys are checked by the functions of :mod:`gmpc.kinds.values` (types, not coercion:
# a string or a scalar where a point belongs is an error naming the field). It needs the
# ``geometry`` capability: the formulation gives the robot's position relative to the
# reference (:meth:`problems.base.Formulation.relative_pose`), which
# :meth:`~gmpc.kinds.terms.TermContext.world` turns into the world position ``p``. A
# convex formulation (GMPC) gets ``p`` to first order about its guess
# (:meth:`~gmpc.kinds.terms.TermContext.linear`): the constraint is affine in the state and
# each step stays a QP. :meth:`measure` reports its violation on a run, from the plant's
# poses.

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from gmpc.kinds import values
from gmpc.kinds.registry import Declaration, Key, register
from gmpc.ocp import PathConstraint, Soft


@register
@dataclass(frozen=True)
class Workspace(Declaration):
    """Stay in the box ``lower <= p <= upper`` (m, world frame)."""

    lower: tuple[float, float]
    upper: tuple[float, float]
    soft: Soft | None = None
    kind = "workspace"
    needs = ("geometry",)
    summary = "rectangular workspace lower <= p <= upper (world frame)"
    keys = (
        Key("lower", values.point(), "lower corner [x, y] (m)"),
        Key("upper", values.point(), "upper corner [x, y] (m)"),
        Key("soft", values.soft, "hard (false), true or {l1, l2}", None),
    )

    def terms(self, ctx: Any) -> list[Any]:
        p, _, _ = ctx.world()
        if ctx.layout.linearize:
            p = ctx.linear(p)
        g = ca.vertcat(p - ca.DM(self.lower), ca.DM(self.upper) - p)
        return [PathConstraint("workspace", g, lb=0.0, ub=np.inf, soft=self.soft)]

    def measure(self, run: Any) -> dict[str, Any]:
        xy = run.pose[:, :2]
        excess = np.maximum(np.asarray(self.lower) - xy, xy - np.asarray(self.upper))
        return {"violation": excess.max(axis=1)}


# %%
# Using it
# --------
# The Fig. 6 circle spans about 1.5 m in ``y``; the workspace cuts its top off at
# ``y = 1.2`` m (reached at about 11 s). GMPC and the Lie-group NMPC (by its real-time
# iteration) take the table as written in a spec or a TOML file.

from gmpc import KinematicPlant, Spec, closed_loop  # noqa: E402
from gmpc.controllers import MPC  # noqa: E402
from gmpc.kinds.describe import help_lines  # noqa: E402
from gmpc.references import circle  # noqa: E402

ref = circle(mu=0.15, omega=0.2, dt=0.02, steps=800)
box = {"kind": "workspace", "lower": [-1.0, -0.2], "upper": [1.0, 1.2]}
runs = {}
for form, solver in (("gmpc", None), ("nmpc_lie", "rti")):
    spec = Spec(formulation=form, solver=solver, horizon=20, constraints=[box])
    assert Spec.from_toml(spec.to_toml()) == spec
    runs[form] = closed_loop(MPC(spec, ref), KinematicPlant("turtlebot3"), ref,
                             start=(-0.06, -0.06, 0.0))
    s = runs[form].summary()
    print(f"{form}: highest y {runs[form].pose[:, 1].max():.4f} m, violation "
          f"{s['constraint_violation_max']:.2e} m, failures {s['failures']}")

# %%
# The registry lists it with its keys (``gmpc list constraints``), and a bad value is
# refused before anything is built:

print("\n".join(line for line in help_lines("constraint", {"gmpc": {"geometry"}})
                if "workspace" in line or "corner" in line))
try:
    Spec(constraints=[{**box, "upper": 1.2}])
except ValueError as exc:
    print(exc)

# %%
# The paths, with the workspace's top edge:

import matplotlib.pyplot as plt  # noqa: E402

fig, ax = plt.subplots(figsize=(4, 4))
ax.plot(ref.xytheta[:, 0], ref.xytheta[:, 1], "k--", lw=0.8, label="reference")
for form, run in runs.items():
    ax.plot(run.pose[:, 0], run.pose[:, 1], label=form)
ax.axhline(1.2, color="0.4", lw=1.0, label="workspace edge")
ax.set_aspect("equal")
ax.legend(loc="lower right", fontsize=7)
