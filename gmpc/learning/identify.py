"""The baseline: least-squares identification of B straight from ``(x, u, x⁺)``.

With ``A`` and ``c`` known from the reference twist, ``x⁺ − A x − c = B u`` is linear in
``B``; :func:`identify_b` solves it over the samples and :func:`identify_wheels`
projects the result onto the wheels (:func:`~gmpc.learning.model.project_wheels`).
"""

from __future__ import annotations

import numpy as np

from gmpc.learning.data import Transitions
from gmpc.learning.lstsq import least_squares
from gmpc.learning.model import ErrorModel, project_wheels

__all__ = ["identify_b", "identify_wheels"]


def identify_b(data: Transitions, model: ErrorModel) -> np.ndarray:
    """``B = argmin Σ‖x⁺_i − A x_i − c − B u_i‖²``, ``(3, 2)``.

    Raises:
        NotIdentifiableError: The inputs do not span both wheels (e.g. a constant input,
            or the two wheels always equal).

    """
    target = data.x_next - data.x @ model.A.T - model.c
    cols = [least_squares(data.u, target[:, i], "least-squares B")[0] for i in range(3)]
    return np.stack(cols)


def identify_wheels(data: Transitions, model: ErrorModel) -> tuple[float, float]:
    """``(r, l)`` (m) of the least-squares ``B`` projected onto the wheel structure."""
    return project_wheels(identify_b(data, model), model.dt)
