"""imuflow's exceptions.

All derive from :class:`ImuflowError`, itself a :class:`ValueError`, so ``except ValueError``
keeps working; :class:`DTypeError` is also a :class:`TypeError`. Warnings about a user's data
derive from :class:`ImuflowWarning` (a :class:`UserWarning`). Messages name the argument and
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


class ImuflowWarning(UserWarning):
    """Base class of the warnings imuflow issues about a user's data."""


class UnitWarning(ImuflowWarning):
    """A column whose values do not fit its declared unit (a gyroscope that looks like deg/s, an
    accelerometer that looks like g, a field that looks like gauss): see :mod:`imuflow.io`."""


class TimestampWarning(ImuflowWarning):
    """Timestamps that repeat or go back: those rows were dropped (the count is in the message)."""


class GapWarning(ImuflowWarning):
    """Gaps in a recording's timestamps (lost packets): reported, never filled."""


__all__ = [
    "DTypeError",
    "FileFormatError",
    "GapWarning",
    "ImuflowError",
    "ImuflowWarning",
    "NonFiniteError",
    "NotOrthonormalError",
    "SequenceError",
    "ShapeError",
    "TimestampError",
    "TimestampWarning",
    "UnitWarning",
    "ZeroNormError",
]
