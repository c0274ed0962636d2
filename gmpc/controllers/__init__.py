"""Controllers: MPC over any formulation, and the feedback baselines.

:func:`make_controller` builds one by name: a registered formulation (``gmpc``,
``nmpc_euler``, ``nmpc_lie``) gives an :class:`MPC` for a spec; ``fbc`` and ``dfl`` give
the feedback baselines.
"""

from __future__ import annotations

from typing import Any

import problems
from gmpc.controllers.base import Controller as Controller
from gmpc.controllers.base import StepInfo as StepInfo
from gmpc.controllers.feedback import DynamicFeedbackLinearization as DynamicFeedbackLinearization
from gmpc.controllers.feedback import ErrorFeedback as ErrorFeedback
from gmpc.controllers.mpc import MPC as MPC
from gmpc.errors import unknown_name
from gmpc.references import Reference
from gmpc.spec import Spec

__all__ = ["MPC", "ErrorFeedback", "DynamicFeedbackLinearization", "Controller", "StepInfo",
           "make_controller", "FEEDBACK", "controller_names"]

FEEDBACK = {"fbc": ErrorFeedback, "dfl": DynamicFeedbackLinearization}


def controller_names() -> list[str]:
    """Formulations and feedback baselines that :func:`make_controller` accepts."""
    return problems.names() + sorted(FEEDBACK)


def make_controller(name: str, reference: Reference, spec: Spec | None = None,
                    **kwargs: Any) -> Controller:
    """Controller ``name`` for ``reference``.

    Args:
        name: A formulation (then ``spec`` defaults to ``Spec(formulation=name)``) or
            ``fbc`` / ``dfl``.
        reference: Reference to track.
        spec: MPC spec (formulations only).
        **kwargs: Passed to the controller (``strict`` for MPC; gains for feedback).

    """
    if name in FEEDBACK:
        return FEEDBACK[name](reference, **kwargs)
    if name not in problems.FORMULATIONS:
        raise unknown_name("controller", name, controller_names())
    spec = spec if spec is not None else Spec(formulation=name, dt=reference.dt)
    return MPC(spec, reference, **kwargs)
