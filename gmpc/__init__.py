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

import importlib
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
# worker that has not yet received a task starts in a fraction of the time.
_LAZY = {"lie": ("gmpc.lie", None), "MPC": ("gmpc.controllers", "MPC"),
         "make_controller": ("gmpc.controllers", "make_controller"),
         "closed_loop": ("gmpc.loop", "closed_loop"),
         "KinematicPlant": ("gmpc.plants", "KinematicPlant"),
         "RunRecord": ("gmpc.record", "RunRecord"), "Spec": ("gmpc.spec", "Spec"),
         "Status": ("gmpc.status", "Status")}


def __getattr__(name: str) -> Any:
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'gmpc' has no attribute {name!r}") from None
    value = importlib.import_module(module)
    if attr is not None:
        value = getattr(value, attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
