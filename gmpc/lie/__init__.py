"""Lie groups SO(2) and SE(2), with numeric (numpy) and symbolic (CasADi) faces.

Stable entry points: ``gmpc.lie.se2.{exp, log, hat, vee, Ad, ad, jr, jr_inv}`` and
``gmpc.lie.so2.{exp, log}``; :class:`SE2` is a small frozen value type on top.
"""

from gmpc.lie import se2 as se2
from gmpc.lie import so2 as so2
from gmpc.lie._se2_type import SE2 as SE2

__all__ = ["se2", "so2", "SE2"]
