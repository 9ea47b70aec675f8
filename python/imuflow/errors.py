"""imuflow's exceptions.

All derive from :class:`ImuflowError`, itself a :class:`ValueError`, so ``except ValueError``
keeps working; :class:`DTypeError` is also a :class:`TypeError`. Warnings about a user's data
derive from :class:`ImuflowWarning` (a :class:`UserWarning`). Messages name the argument and
what was received, e.g. ``Expected `q` to have shape (N, 4) or (4,), got (10, 3).``
"""

from typing import Any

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


def _guard_core() -> None:
    """Argument conversion errors of the binding (pyo3 raises ``TypeError``/``OverflowError``
    before any imuflow code runs, e.g. ``duration=None`` or ``seed=-1``) become imuflow errors
    naming the argument: every function of ``imuflow._core`` is wrapped once, at import."""
    import functools
    import inspect
    import re

    from imuflow import _core

    pattern = re.compile(r"argument '(\w+)': (.*)", re.S)

    def wrap(fn: Any) -> Any:
        try:
            params = [f"`{p}`" for p in inspect.signature(fn).parameters]
        except (TypeError, ValueError):
            params = []

        @functools.wraps(fn)
        def call(*args: Any, **kwargs: Any) -> Any:
            try:
                return fn(*args, **kwargs)
            except (TypeError, OverflowError) as e:
                if isinstance(e, ImuflowError):
                    raise
                m = pattern.match(str(e))
                if m:
                    what = f"Invalid `{m.group(1)}`: {m.group(2)}"
                else:  # pyo3 names no argument for some conversions: name them all
                    what = f"Invalid argument of {fn.__name__}({', '.join(params)}): {e}"
                cls = DTypeError if isinstance(e, TypeError) else ImuflowError
                raise cls(what) from None

        return call

    for name in dir(_core):
        fn = getattr(_core, name)
        if type(fn).__name__ == "builtin_function_or_method" and not name.startswith("_"):
            setattr(_core, name, wrap(fn))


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

_guard_core()
