"""The error raised when data cannot identify the wheel parameters."""

from __future__ import annotations

from gmpc.errors import ValidationError

__all__ = ["NotIdentifiableError"]


class NotIdentifiableError(ValidationError):
    """The data cannot identify what a fit asks for.

    Raised before any result is returned when a least-squares fit is rank deficient (no
    exploration noise, too few samples, a constant input) or when a recovered matrix is
    singular or does not have the wheel structure (``B₃₂ <= B₃₁``: no turning response).
    A :class:`~gmpc.errors.ValidationError`, so ``except ValueError`` catches it too.
    """
