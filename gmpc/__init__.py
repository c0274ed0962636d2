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
