"""gmpc — geometric model predictive control of wheeled mobile robots on SE(2).

Data flow::

    reference (circle | butterfly | ...) -> Reference(poses X_d[k], twists ζ_d[k], dt)
    spec = Spec(...).resolved()                 (frozen dataclass, every default filled in)
    ocp = problems.get(spec.formulation).ocp(spec)  -> OCP: StageModel (SX) + costs, constraints
    gmpc.backends.compile_ocp(ocp, spec.backend, spec.solver)  (built once, parameters per step)
        the same from a spec in one call: gmpc.compile.compile_problem(spec)
    controller = MPC(spec, reference) | ErrorFeedback | DynamicFeedbackLinearization
    plant = KinematicPlant | MujocoPlant
    closed_loop(controller, plant, reference) -> RunRecord -> analysis tables and plots

Subpackages: :mod:`gmpc.lie` (SO(2), SE(2)), :mod:`gmpc.robots`, :mod:`gmpc.references`,
:mod:`gmpc.plants`, :mod:`gmpc.backends`, :mod:`gmpc.controllers`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from gmpc import lie as lie
    from gmpc.controllers import MPC as MPC
    from gmpc.controllers import make_controller as make_controller
    from gmpc.loop import closed_loop as closed_loop
    from gmpc.plants import KinematicPlant as KinematicPlant
    from gmpc.record import RunRecord as RunRecord
    from gmpc.spec import Spec as Spec
    from gmpc.status import Status as Status

__version__ = "0.1.0"

__all__ = ["lie", "MPC", "Spec", "Status", "RunRecord", "KinematicPlant", "closed_loop",
           "make_controller", "__version__"]

# The top-level names load on first use (PEP 562), so that importing one base module
# (``gmpc.errors``, ``gmpc.lie``) or starting the CLI does not import CVXPY, CasADi's
# backends and the controllers: a process that only validates its input or a pool
# worker that has not yet received a task starts in a fraction of the time. The imports
# are written out (not importlib), so the layer contract and grimp see every one.
_LAZY = ("lie", "MPC", "make_controller", "closed_loop", "KinematicPlant", "RunRecord",
         "Spec", "Status")


def __getattr__(name: str) -> Any:
    value: Any
    if name == "lie":
        from gmpc import lie

        value = lie
    elif name in ("MPC", "make_controller"):
        from gmpc import controllers

        value = getattr(controllers, name)
    elif name == "closed_loop":
        from gmpc import loop

        value = loop.closed_loop
    elif name == "KinematicPlant":
        from gmpc import plants

        value = plants.KinematicPlant
    elif name == "RunRecord":
        from gmpc import record

        value = record.RunRecord
    elif name == "Spec":
        from gmpc import spec

        value = spec.Spec
    elif name == "Status":
        from gmpc import status

        value = status.Status
    else:
        raise AttributeError(f"module 'gmpc' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
