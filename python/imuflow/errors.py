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


class FileFormatError(ImuflowError):
    """A file that cannot be read or written in the format asked for (or guessed): its name is
    in the message."""


__all__ = [
    "DTypeError",
    "FileFormatError",
    "ImuflowError",
    "NonFiniteError",
    "NotOrthonormalError",
    "SequenceError",
    "ShapeError",
    "TimestampError",
    "ZeroNormError",
]
