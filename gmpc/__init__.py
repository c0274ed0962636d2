"""gmpc — geometric model predictive control of wheeled mobile robots on SE(2).

Data flow::

    reference (circle | butterfly | ...) -> Reference(poses X_d[k], twists ζ_d[k], dt)
    spec (frozen dataclass)  -> problems.<formulation>.build(spec) -> symbolic OCP (CasADi SX)
    symbolic OCP             -> backend.compile(ocp)  (built once, parameters per step)
    controller = MPC(spec, reference)
    plant = KinematicPlant | MujocoPlant
    closed_loop(controller, plant, reference) -> RunRecord -> analysis tables and plots

Subpackages: :mod:`gmpc.lie` (SO(2), SE(2)), :mod:`gmpc.robots`, :mod:`gmpc.references`,
:mod:`gmpc.plants`.
"""

from gmpc import lie as lie

__version__ = "0.1.0"

__all__ = ["lie", "__version__"]
