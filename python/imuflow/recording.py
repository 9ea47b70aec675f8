"""The one container of IMU data that every part of imuflow reads and writes.

Simulated data (:mod:`imuflow.simulate`), benchmark trials (:mod:`imuflow.datasets`) and a
user's own files all become a :class:`Recording`, so filters, metrics and evaluation take one type.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, is_dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuflow._arrays import F64, as_float, as_real, as_rows
from imuflow.errors import ImuflowError, ShapeError, TimestampError


@dataclass(eq=False)
class Recording:
    """IMU samples on one time grid, with optional ground truth.

    Attributes
    ----------
    gyr : (N, 3) float64
        Angular rate in the sensor frame, rad/s.
    acc : (N, 3) float64
        Specific force in the sensor frame, m/s² (+g along "up" at rest).
    mag : (N, 3) float64 or None
        Magnetic field in the sensor frame, any unit (only its direction is used).
    rate : float or None
        Sampling rate in Hz for a regular grid; ``None`` when ``timestamps`` are given instead.
    timestamps : (N,) float64 or None
        Sample times in seconds, strictly increasing (irregular grids).
    quat : (N, 4) float64 or None
        Reference orientation (scalar first, sensor to global); NaN rows where unknown.
    pos : (N, 3) float64 or None
        Reference position in metres, global frame; NaN rows where unknown.
    valid : (N,) bool or None
        Samples on which an estimate is scored (e.g. BROAD's movement phases); ``None`` = all
        samples with a finite reference.
    name : str
        A label (trial name, file name).
    meta : dict
        Anything else: dataset groups, the frame (``"ENU"``/``"NED"``), the true sensor errors of
        a simulation, ...
    """

    gyr: F64
    acc: F64
    mag: F64 | None = None
    rate: float | None = None
    timestamps: F64 | None = None
    quat: F64 | None = None
    pos: F64 | None = None
    valid: NDArray[np.bool_] | None = None
    name: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.gyr = _series(self.gyr, "gyr", (3,))
        n = len(self.gyr)
        self.acc = _series(self.acc, "acc", (3,), n)
        if self.mag is not None:
            self.mag = _series(self.mag, "mag", (3,), n)
        if self.quat is not None:
            self.quat = _series(self.quat, "quat", (4,), n)
        if self.pos is not None:
            self.pos = _series(self.pos, "pos", (3,), n)
        if self.valid is not None:
            v = np.asarray(self.valid, dtype=bool)
            if v.shape != (n,):
                raise ShapeError(f"Expected `valid` to have shape ({n},), got {v.shape}.")
            self.valid = v
        if (self.rate is None) == (self.timestamps is None):
            raise ImuflowError("Give exactly one of `rate` (Hz) and `timestamps` (s).")
        if self.rate is not None:
            self.rate = as_real(self.rate, "rate")
            if not np.isfinite(self.rate) or self.rate <= 0:
                raise ImuflowError(f"Expected `rate` to be a positive number of Hz, got {self.rate}.")
        else:
            assert self.timestamps is not None
            self.timestamps = check_timestamps(self.timestamps, n)

    def __len__(self) -> int:
        return len(self.gyr)

    def __eq__(self, other: object) -> bool:
        """Equal fields, arrays compared element by element (NaN rows equal NaN rows)."""
        if not isinstance(other, Recording):
            return NotImplemented
        return all(_same(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))

    @property
    def time(self) -> F64:
        """Sample times in seconds (from 0 on a regular grid)."""
        if self.timestamps is not None:
            return self.timestamps
        assert self.rate is not None
        return np.arange(len(self)) / self.rate

    @property
    def nominal_rate(self) -> float:
        """``rate``, or for timestamped samples the rate of the median interval (Hz)."""
        if self.rate is not None:
            return self.rate
        return 1.0 / float(np.median(np.diff(self.time)))

    @property
    def mask(self) -> NDArray[np.bool_]:
        """Samples to score: ``valid`` and a finite reference orientation."""
        ok = np.ones(len(self), dtype=bool) if self.valid is None else self.valid.copy()
        if self.quat is not None:
            ok &= np.isfinite(self.quat).all(axis=1)
        return ok


def _same(a: Any, b: Any) -> bool:
    """Equality of field values: arrays element-wise with NaN equal to NaN, containers by item."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        nan_ok = a.dtype.kind == "f" and b.dtype.kind == "f"
        return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=nan_ok))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if is_dataclass(a) and not isinstance(a, type) and type(a) is type(b):
        return all(_same(getattr(a, f.name), getattr(b, f.name)) for f in fields(a))
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return bool(a == b)


def _series(x: ArrayLike, name: str, shape: tuple[int, ...], n: int | None = None) -> F64:
    a, single = as_rows(x, name, shape)
    if single:
        raise ShapeError(f"Expected `{name}` to be a time series of shape (N, {shape[0]}), got {shape}.")
    if n is not None and len(a) != n:
        raise ShapeError(f"Expected `{name}` to have {n} rows like `gyr`, got {len(a)}.")
    return a.reshape((len(a), *shape))


def check_timestamps(t: ArrayLike, n: int, name: str = "timestamps") -> F64:
    """``t`` as ``(n,)`` float64, finite and strictly increasing, or a clear error."""
    a = as_float(t, name)
    if a.shape != (n,):
        raise ShapeError(f"Expected `{name}` to have shape ({n},), got {a.shape}.")
    if not np.isfinite(a).all():
        raise TimestampError(
            f"Expected `{name}` to be finite, got a non-finite value at row {int(np.argmin(np.isfinite(a)))}."
        )
    d = np.diff(a)
    if (d <= 0).any():
        row = int(np.argmax(d <= 0)) + 1
        raise TimestampError(
            f"Expected `{name}` to increase strictly, got a non-increasing value in row {row}."
        )
    return a
