"""imuflow's exceptions.

All derive from :class:`ImuflowError`, itself a :class:`ValueError`, so ``except ValueError``
keeps working; :class:`DTypeError` is also a :class:`TypeError`. Warnings about a user's data
derive from :class:`ImuflowWarning` (a :class:`UserWarning`). Messages name the argument and
what was received, e.g. ``Expected `q` to have shape (N, 4) or (4,), got (10, 3).`` The
binding maps the conversion errors of its own arguments (a wrong type, None, a string where a
number belongs, an integer out of range) to :class:`DTypeError` or :class:`ImuflowError`
naming the argument, so no Python wrapper catches them again.
"""

from imuflow._core import (
    DTypeError,
    ImuflowError,
    NonFiniteError,
    NotOrthonormalError,
    SequenceError,
    ShapeError,
    TimestampError,
    ZeroNormError,
)


class ArgumentError(ImuflowError, TypeError):
    """A call with an argument that does not exist, or given by position where it is taken by
    keyword only (e.g. a filter's settings): the message names the argument and the choices."""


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


class MissingDataWarning(ImuflowWarning):
    """Empty or ``nan`` cells in a file: read as missing rows (NaN), counted in the message and in
    ``recording.meta["missing"]``."""


class TruncatedWarning(ImuflowWarning):
    """A file whose last line or record was cut off while it was written: that part was dropped."""


__all__ = [
    "ArgumentError",
    "DTypeError",
    "FileFormatError",
    "GapWarning",
    "ImuflowError",
    "ImuflowWarning",
    "MissingDataWarning",
    "NonFiniteError",
    "NotOrthonormalError",
    "SequenceError",
    "ShapeError",
    "TimestampError",
    "TimestampWarning",
    "TruncatedWarning",
    "UnitWarning",
    "ZeroNormError",
]
