"""Zero-copy calls of CasADi functions on numpy arrays (``casadi.Function.buffer``)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["bind", "BufferedStep"]


def bind(f: ca.Function, inputs: Sequence[np.ndarray],
         outputs: Sequence[np.ndarray]) -> tuple[Any, Callable[[], None]]:
    """Bind contiguous float64 arrays to ``f``'s inputs and outputs, in order.

    Calling the returned ``evaluate()`` reads the inputs and writes the outputs in place,
    with no conversion or allocation; ``buffer.ret()`` is the call's return code. The
    arrays must stay alive (and keep their memory) as long as the buffer is used.

    Args:
        f: The function.
        inputs: One array per input, each with ``f.nnz_in(i)`` elements.
        outputs: One array per output, each with ``f.nnz_out(i)`` elements.

    Returns:
        ``(buffer, evaluate)``.

    """
    buf, evaluate = f.buffer()
    for i, arr in enumerate(inputs):
        buf.set_arg(i, memoryview(arr))  # type: ignore[call-arg,arg-type]  # stubs want a size
    for i, arr in enumerate(outputs):
        buf.set_res(i, memoryview(arr))  # type: ignore[call-arg,arg-type]
    return buf, evaluate


class BufferedStep:
    """The cost output and the traced initial state that the fused steps share.

    :class:`~gmpc.backends.casadi_backend.FusedStep` and :class:`~gmpc.backends.rti.RTIStep`
    derive from it. Subclasses set ``_cost`` (a ``(1,)`` output buffer) and ``_initial_state`` (the
    formulation's initial-state map as a CasADi function of the pose and the inverse
    reference pose).
    """

    _cost: np.ndarray
    _initial_state: Callable[[Any, Any], Any]

    @property
    def cost(self) -> float:
        """Objective of the last solve (for the RTI: its Gauss–Newton model at the new iterate)."""
        return float(self._cost[0])

    def x_init(self, pose: np.ndarray, ref_pose_inv: np.ndarray) -> np.ndarray:
        """The traced initial-state map evaluated numerically (without the step's extra data)."""
        return np.asarray(self._initial_state(pose, ref_pose_inv)).ravel()
