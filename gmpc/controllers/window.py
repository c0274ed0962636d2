"""The per-step data an MPC reads from its reference, precomputed once for the whole run."""

from __future__ import annotations

import numpy as np

from gmpc.lie import se2
from gmpc.references import Reference
from gmpc.spec import Spec
from problems.base import Formulation

__all__ = ["ReferenceWindows"]


class ReferenceWindows:
    """Stage parameters, reference inputs and inverse poses of a reference, padded.

    The window of step ``k`` is ``params[k:k + N + 1]`` and ``u_d[k:k + N]``; past the end
    of the reference the last row is held (the horizon clamp at the end of a run).

    Args:
        formulation: The formulation whose stage parameters are needed.
        reference: The reference.
        horizon: N.
        spec: The (resolved) spec, whose constraints add stage parameters
            (:meth:`problems.base.Formulation.stage_params`); ``None`` = the reference's only.

    Attributes:
        params: ``(K + 1 + N, np)`` stage parameters.
        u_d: ``(K + N, nu)`` reference inputs.
        ref_inv: ``(K, 3, 3)`` inverses of the reference poses.
    """

    def __init__(self, formulation: Formulation, reference: Reference, horizon: int,
                 spec: Spec | None = None) -> None:
        N = horizon
        params = (formulation.reference_params(reference) if spec is None  # (K + 1, np)
                  else formulation.stage_params(spec, reference))
        self.params = np.vstack([params, np.repeat(params[-1:], N, axis=0)])
        self.u_d = np.vstack([reference.u_d, np.repeat(reference.u_d[-1:], N, axis=0)])
        self.ref_inv = se2.inverse(reference.poses)
