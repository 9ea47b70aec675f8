"""Input checking shared by every module: one conversion per argument, one message style.

Arrays are converted once to C-contiguous float64 (a no-op when they already are); lists,
integers, float32 and strided views are accepted.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuflow.errors import DTypeError, ImuflowError, ShapeError

F64 = NDArray[np.float64]
T = TypeVar("T")


def as_float(x: ArrayLike, name: str) -> F64:
    """``x`` as a C-contiguous float64 array, with a clear error for non-numeric input."""
    if type(x) is np.ndarray and x.dtype == np.float64 and x.flags.c_contiguous:
        return x  # the common case, without a conversion call (per-call cost matters in bulk)
    try:
        a = np.asarray(x)
    except ValueError as e:  # ragged nested lists
        raise ShapeError(f"Expected `{name}` to be a rectangular numeric array: {e}") from None
    if a.dtype.kind not in "iuf":
        raise DTypeError(f"Expected `{name}` to be a real numeric array, got dtype {a.dtype}.")
    return np.asarray(a, dtype=np.float64, order="C")


def as_rows(x: ArrayLike, name: str, shape: tuple[int, ...]) -> tuple[F64, bool]:
    """``x`` of shape ``(N, *shape)`` or ``shape``, flattened to ``(N, prod(shape))``.

    Returns the array and whether the input was a single sample (so results can be squeezed back).
    """
    a = as_float(x, name)
    k = len(shape)
    width = math.prod(shape)
    if a.shape == shape:
        return a.reshape(1, width), True
    if a.ndim == k + 1 and a.shape[1:] == shape:
        return (a if k == 1 else a.reshape(a.shape[0], width)), False
    want = ", ".join(str(s) for s in shape)
    one = f"({want},)" if k == 1 else f"({want})"
    raise ShapeError(f"Expected `{name}` to have shape (N, {want}) or {one}, got {a.shape}.")


def as_scalars(x: ArrayLike, name: str) -> tuple[F64, bool]:
    """``x`` as a 1-D array of shape ``(N,)``; a scalar gives one element and ``True``."""
    a = as_float(x, name)
    if a.ndim == 0:
        return a.reshape(1), True
    if a.ndim == 1:
        return a, False
    raise ShapeError(f"Expected `{name}` to be a scalar or have shape (N,), got {a.shape}.")


def shaped(out: F64, single: bool, shape: tuple[int, ...]) -> Any:
    """Core output ``(N, prod(shape))`` back to ``(N, *shape)``, or ``shape`` for a single sample."""
    if single:
        return out.reshape(shape)
    return out.reshape((out.shape[0], *shape))


def as_real(x: Any, name: str) -> float:
    """A real scalar argument as a float (a bool, None, string or array is a :class:`DTypeError`
    naming the argument; its range is the core's to check)."""
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise DTypeError(f"Expected `{name}` to be a real number, got {type(x).__name__} {x!r:.40}.")
    return float(x)


def as_instance(x: Any, cls: type[T], name: str, what: str) -> T:
    """``x`` itself when it is a ``cls`` (e.g. a settings object), else a :class:`DTypeError`
    naming the argument and ``what`` it should be ("a position.Detector")."""
    if not isinstance(x, cls):
        raise DTypeError(f"Expected `{name}` to be {what}, got {type(x).__name__} {x!r:.40}.")
    return x


def as_sequence(x: Any, name: str, what: str) -> list[Any]:
    """``x``'s items when it is an iterable other than a string, else a :class:`DTypeError`
    naming the argument and ``what`` it should be ("a sequence of group names")."""
    if isinstance(x, (str, bytes)) or not isinstance(x, Iterable):
        raise DTypeError(f"Expected `{name}` to be {what}, got {type(x).__name__}.")
    return list(x)


def as_int(x: Any, name: str, lo: int = -(2**63), hi: int = 2**63 - 1) -> int:
    """An integer argument in ``[lo, hi]`` (a float, bool or None is a :class:`DTypeError`, a
    value outside the range an :class:`ImuflowError`, both naming the argument)."""
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, np.integer)):
        raise DTypeError(f"Expected `{name}` to be an integer, got {type(x).__name__} {x!r:.40}.")
    v = int(x)
    if not lo <= v <= hi:
        raise ImuflowError(f"Expected `{name}` to be an integer from {lo} to {hi}, got {v}.")
    return v
