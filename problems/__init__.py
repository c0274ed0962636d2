"""problems — one module per formulation, registered by name.

Each module writes its stage dynamics and residuals ONCE as CasADi SX expressions of
(state, input, stage parameters) (:class:`problems.base.StageModel`); the backends in
:mod:`gmpc.backends` generate solver problems from them.

==============  ======================================================  ===========================
name            what                                                    schemes
==============  ======================================================  ===========================
``gmpc``        convex error-state MPC on se(2) (paper eqs. 16-18)      improved, naive, naive-code
``nmpc_euler``  NLP on (x, y, θ), Euler-integrated unicycle (baseline)  raw, wrapped, 1-cos
``nmpc_lie``    NLP on the exact SE(2) error dynamics                   exact
==============  ======================================================  ===========================

A new formulation is one module: subclass :class:`problems.base.Formulation`, decorate
it with :func:`problems.base.register`, import it here.
"""

from problems import gmpc as gmpc
from problems import nmpc_euler as nmpc_euler
from problems import nmpc_lie as nmpc_lie
from problems.base import FORMULATIONS as FORMULATIONS
from problems.base import Formulation as Formulation
from problems.base import get as get
from problems.base import names as names
from problems.base import register as register

__all__ = ["FORMULATIONS", "Formulation", "get", "names", "register",
           "gmpc", "nmpc_euler", "nmpc_lie"]
