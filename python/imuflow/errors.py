"""imuflow's exceptions.

All derive from :class:`ImuflowError`, itself a :class:`ValueError`, so ``except ValueError``
keeps working; :class:`DTypeError` is also a :class:`TypeError`. Messages name the argument and
what was received, e.g. ``Expected `q` to have shape (N, 4) or (4,), got (10, 3).``
"""

from imuflow._core import (
    ImuflowError,
    NonFiniteError,
    NotOrthonormalError,
    SequenceError,
    ShapeError,
    TimestampError,
    ZeroNormError,
)


class DTypeError(ImuflowError, TypeError):
    """An array whose values are not real numbers (complex, strings, objects)."""


__all__ = [
    "DTypeError",
    "ImuflowError",
    "NonFiniteError",
    "NotOrthonormalError",
    "SequenceError",
    "ShapeError",
    "TimestampError",
    "ZeroNormError",
]
