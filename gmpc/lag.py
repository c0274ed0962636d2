r"""First-order input lag, in one place: the model augmentation, the estimate, the plant.

A wheel-speed servo that trails its command is modelled as ``τ dū/dt = u - ū`` between
the commanded input ``u`` and the applied input ``ū``. Under a zero-order-held command it
discretizes exactly to

.. math::

    ū_{k+1} = a\, ū_k + (1 - a)\, u_k, \qquad a = e^{-dt/τ},

and the robot moves with ``ū_k`` during step ``k``. Three users share this module:

* :func:`with_input_lag` puts the lag into a prediction model (the applied input joins
  the state, so an affine model stays affine and a convex QP stays one);
* the MPC controller estimates ``ū`` by running :class:`FirstOrderLag` on the commands
  it sends (the robot starts at rest);
* :class:`~gmpc.plants.KinematicPlant` simulates the same :class:`FirstOrderLag`.

Example:
    >>> lag = FirstOrderLag(tau=0.05, dt=0.02, n=1)
    >>> [round(float(lag.advance([1.0])[0]), 4) for _ in range(3)]
    [0.0, 0.3297, 0.5507]

"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from gmpc.errors import check_time_constant
from gmpc.ocp import StageModel

__all__ = ["decay", "with_input_lag", "FirstOrderLag"]


def decay(tau: float, dt: float) -> float:
    """The per-step decay factor ``a = exp(-dt / τ)`` (0 when ``τ = 0``: no lag)."""
    tau = check_time_constant("input_lag", tau)
    return math.exp(-dt / tau) if tau > 0 else 0.0


def with_input_lag(model: StageModel, tau: float, dt: float) -> StageModel:
    """``model`` with a first-order lag between the commanded and the applied input.

    The applied input ``ū`` (as many entries as ``u``) joins the state, ``x' = [x; ū]``:
    ``ū⁺ = a ū + (1 - a) u`` and the original dynamics are driven by ``ū``, held over
    the step: ``x⁺ = f(x, ū, p)``. Residuals are unchanged (``r_x`` on ``x``, ``r_u`` on
    the command), so an affine model stays affine.

    Args:
        model: The stage model.
        tau: Time constant (s), > 0.
        dt: Step (s).

    Returns:
        The augmented model, ``nx + nu`` states (names ``u<i>_applied`` appended).

    """
    nx, nu = model.nx, model.nu
    a = decay(tau, dt)
    z = ca.SX.sym("x_lag", nx + nu)
    x, ubar = z[:nx], z[nx:]
    fns = model.functions()
    f = ca.vertcat(fns["f"](x, ubar, model.p), a * ubar + (1.0 - a) * model.u)
    names = tuple(f"u{i}_applied" for i in range(nu))
    return StageModel(x=z, u=model.u, p=model.p, f=f, r_x=fns["r_x"](x, model.p),
                      r_u=model.r_u, state_names=model.state_names + names,
                      param_names=model.param_names, angle_states=model.angle_states)


class FirstOrderLag:
    """The discrete lag ``ū ← a ū + (1 - a) u`` on ``n`` channels, starting at rest.

    Args:
        tau: Time constant (s), >= 0 (0: the output is the input of the same step).
        dt: Step (s).
        n: Channels.

    Attributes:
        value: The current applied input ``ū_k`` ``(n,)``.
    """

    def __init__(self, tau: float, dt: float, n: int = 2) -> None:
        self.tau = check_time_constant("input_lag", tau)
        self.a = decay(self.tau, dt)
        self.value = np.zeros(n)

    def reset(self) -> None:
        """Back to rest (``ū = 0``)."""
        self.value = np.zeros_like(self.value)

    def advance(self, u: Any) -> np.ndarray:
        """Feed the command of this step; return the input applied during it.

        With ``τ = 0`` that is ``u`` itself; otherwise the current ``ū_k``, and the state
        moves on to ``ū_{k+1}``.
        """
        if self.tau == 0:
            return np.asarray(u, dtype=float)
        applied = self.value
        self.value = self.a * self.value + (1 - self.a) * np.asarray(u, dtype=float)
        return applied
