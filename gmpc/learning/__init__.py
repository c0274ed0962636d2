"""Learning the wheel parameters on the Lie-algebra error model.

The method of the GMPC authors' follow-up (IEEE CASE 2025): keep GMPC's error model, make
the wheel speeds the input, and learn the wheel radius ``r`` and track ``l`` from data::

    plant (any: kinematic, MuJoCo) ──► WheelDrive (commanded in wheel speeds)
    ErrorModel(circle ζ_d, dt, Q, R): x⁺ = A x + B(r, l) u + c,  policy u = K x + k
    collect(drive, model, policy + noise) ──► Transitions (x, u, x⁺)
      ├─ Q-learning: fit_q_kernel ─► K = −H₂₂⁻¹H₁₂ᵀ, B = A(H₁₁ − Q)⁻¹H₁₂ ─► project_wheels
      │    (policy_iteration on one data set; learn_wheels repeats with fresh data)
      └─ baseline: identify_b (least squares of x⁺ − A x − c = B u) ─► project_wheels
    (r̂, l̂) ──► Robot.with_wheels(r̂, l̂) ──► WheelDrive(plant, model=robot) for any controller

Derivations: ``docs/theory/learning.rst``; the Monte Carlo and the tracking study:
:mod:`analysis.learning` (``gmpc experiment lie_learning``).
"""

from gmpc.learning.data import WHEEL_INPUTS as WHEEL_INPUTS
from gmpc.learning.data import Transitions as Transitions
from gmpc.learning.data import collect as collect
from gmpc.learning.data import evaluate as evaluate
from gmpc.learning.drive import WheelDrive as WheelDrive
from gmpc.learning.errors import NotIdentifiableError as NotIdentifiableError
from gmpc.learning.identify import identify_b as identify_b
from gmpc.learning.identify import identify_wheels as identify_wheels
from gmpc.learning.model import ErrorModel as ErrorModel
from gmpc.learning.model import Policy as Policy
from gmpc.learning.model import project_wheels as project_wheels
from gmpc.learning.qlearning import LearningIteration as LearningIteration
from gmpc.learning.qlearning import PolicyIteration as PolicyIteration
from gmpc.learning.qlearning import QKernel as QKernel
from gmpc.learning.qlearning import fit_q_kernel as fit_q_kernel
from gmpc.learning.qlearning import learn_wheels as learn_wheels
from gmpc.learning.qlearning import policy_iteration as policy_iteration
from gmpc.learning.qlearning import recover_b as recover_b

__all__ = [
    "ErrorModel", "Policy", "project_wheels", "WheelDrive", "Transitions", "collect",
    "evaluate", "WHEEL_INPUTS", "QKernel", "fit_q_kernel", "recover_b", "policy_iteration",
    "PolicyIteration", "learn_wheels", "LearningIteration", "identify_b", "identify_wheels",
    "NotIdentifiableError",
]
