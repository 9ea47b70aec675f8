"""What every reader of a foreign format does once it has the file's columns: unit conversion,
the plausibility checks, the timestamp policy, gap reporting, and the :class:`Recording`.

The numbers (unit factors, the checks, the gap definition, the timestamp policy) live in the
Rust core (``imuflow::sensors::plausibility``, ``imuflow::position::repair_timestamps``); this
module turns their findings into warnings naming the file and its columns, and into
``recording.meta``:

* ``meta["format"]``, ``meta["source"]`` (the path), ``meta["columns"]`` (file columns per
  field), ``meta["units"]`` (declared units, canonical names), ``meta["units_guessed"]``;
* ``meta["dropped"]``: ``{"repeated": r, "backwards": b}`` rows dropped by the timestamp policy;
* ``meta["gaps"]``: one ``{"row", "start", "interval", "missing"}`` per gap (kept rows, s);
* ``meta["missing"]``: rows with an empty or NaN cell, per field (a :class:`MissingDataWarning`);
* ``meta["warnings"]``: the text of every warning issued while reading.
"""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from dataclasses import field as dc_field
from pathlib import Path
from typing import Any

import numpy as np

from imuflow import _core
from imuflow.errors import (
    FileFormatError,
    GapWarning,
    ImuflowError,
    MissingDataWarning,
    TimestampWarning,
    UnitWarning,
)
from imuflow.recording import Recording

#: The computing units every reader converts to.
SI = {"gyr": "rad/s", "acc": "m/s^2", "mag": "uT", "time": "s"}
_WHAT = {"gyr": "gyroscope", "acc": "accelerometer", "mag": "magnetometer", "time": "time"}
_HERE = os.path.dirname(os.path.abspath(__file__))


def unit(quantity: str, text: str, where: str) -> tuple[str, float]:
    """The canonical name and factor of a unit (the core's table), or a FileFormatError."""
    if not isinstance(text, str):
        raise FileFormatError(f"{where}: expected the {_WHAT[quantity]} unit to be a string, got {text!r}.")
    try:
        return _core.io_unit(quantity, text)
    except ImuflowError as e:
        raise FileFormatError(f"{where}: {e}") from None


def warn(message: str, category: type[Warning]) -> None:
    """Issues a warning attributed to the first caller outside :mod:`imuflow.io`."""
    level, frame = 2, sys._getframe(1)
    while frame is not None and os.path.dirname(os.path.abspath(frame.f_code.co_filename)) == _HERE:
        level, frame = level + 1, frame.f_back  # type: ignore[assignment]
    warnings.warn(message, category, stacklevel=level)


def numbers(a: Any, where: str) -> np.ndarray:
    """``a`` as float64, or a FileFormatError naming ``where``."""
    try:
        return np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError):
        raise FileFormatError(f"{where}: expected numbers, got {np.asarray(a).dtype}.") from None


def first_infinite(a: np.ndarray) -> tuple[int, int] | None:
    """The first infinite cell ``(row, column)`` of a float table read from a file, or None
    (NaN is a missing value): the core's check (``imuflow::text::first_infinite``)."""
    return _core.io_first_infinite(np.ascontiguousarray(a, dtype=np.float64))


def refuse_infinite(
    file: str, field: str, a: np.ndarray, names: Sequence[str] | None = None, first_row: int = 0
) -> None:
    """A FileFormatError naming ``file``, the row and the column of the first infinity in the
    field ``field`` (rows counted from 0 among the data rows, ``a`` starting at ``first_row``;
    ``names``: the file's columns)."""
    hit = first_infinite(a)
    if hit is None:
        return
    row, col = hit[0] + first_row, hit[1]
    width = a.shape[1] if a.ndim == 2 else 1
    column = names[col] if names is not None and len(names) == width else f"{field}[:, {col}]"
    raise FileFormatError(
        f"{file}: an infinite value in column {column} of data row {row} (0-based); imuflow reads "
        "finite numbers (NaN marks a missing value)."
    )


def positive_rate(rate: Any) -> float:
    """``rate`` as a positive number of Hz, or a FileFormatError."""
    try:
        r = float(rate)
    except (TypeError, ValueError):
        raise FileFormatError(f"Expected `rate` to be a number of Hz, got {rate!r}.") from None
    if not (np.isfinite(r) and r > 0):
        raise FileFormatError(f"Expected `rate` to be a positive number of Hz, got {rate!r}.")
    return r


@dataclass
class Carry:
    """What a streamed reading (:func:`imuflow.io.read_chunks`) carries from one block of a file to
    the next, so the blocks are read as the whole file would be: the last kept timestamp (a row
    that does not come after it is dropped, and the interval from it is checked for a gap), the
    nominal period of the first block, the rows kept so far (gap rows count from the file's
    start), the units found in the first block, and the warnings issued (each kind once)."""

    last_time: float | None = None
    nominal: float | None = None
    rows: int = 0
    guessed: dict[str, str | None] | None = None
    warned: set[type[Warning]] = dc_field(default_factory=set)


def build(
    path: Path,
    fmt: str,
    *,
    name: str,
    fields: Mapping[str, Any],
    units: Mapping[str, str],
    columns: Mapping[str, Sequence[str]],
    timestamps: Any = None,
    time_unit: str = "s",
    time_column: str = "time",
    rate: float | None = None,
    regular: bool = False,
    valid: Any = None,
    meta: Mapping[str, Any] | None = None,
    carry: Carry | None = None,
) -> Recording:
    """The :class:`Recording` of one sensor of a file.

    ``fields`` maps ``gyr``, ``acc`` and optionally ``mag``, ``quat``, ``pos`` to raw ``(N, k)``
    arrays; ``units`` the first three to their declared units; ``columns`` each field to the file
    columns it came from (for messages). Give ``timestamps`` (in ``time_unit``), ``rate`` (Hz),
    or both with ``regular=True`` when the timestamps are sample indices over ``rate`` (a
    counter): the recording then has ``rate`` when no row was dropped and no gap found.
    """
    file = str(path)
    issued: list[str] = []

    def note(message: str, category: type[Warning]) -> None:
        issued.append(message)
        if carry is None or category not in carry.warned:
            warn(message, category)
        if carry is not None:
            carry.warned.add(category)

    for k in ("gyr", "acc"):
        if k not in fields or fields[k] is None:
            raise FileFormatError(f"{file}: no {_WHAT[k]} columns found for {name!r}.")
    out: dict[str, np.ndarray] = {}
    declared: dict[str, str] = {}
    guessed: dict[str, str | None] = {}
    for k, raw in fields.items():
        if raw is None:
            continue
        cols = ", ".join(str(c) for c in columns.get(k, [k]))
        a = numbers(raw, f"{file}: columns {cols}")
        width = 4 if k == "quat" else 3
        if a.ndim != 2 or a.shape[1] != width:
            raise FileFormatError(
                f"{file}: expected columns {cols} to form an (N, {width}) array, got {a.shape}."
            )
        refuse_infinite(file, k, a, [str(c) for c in columns.get(k, [])])
        if k in ("gyr", "acc", "mag"):
            u, factor = unit(k, units.get(k, SI[k]), f"{file}: columns {cols}")
            declared[k] = u
            a = np.ascontiguousarray(a)
            if carry is not None and carry.guessed is not None:  # judged on the first block
                guessed[k] = carry.guessed.get(k)
            else:
                stat, ok, guess = _core.io_check_units(k, a, u)
                guessed[k] = guess
                if not ok:
                    note(unit_message(file, k, cols, u, stat, guess), UnitWarning)
            if factor != 0.0 and factor != 1.0:
                a = a * factor
        out[k] = a
    n = len(out["gyr"])
    for k, a in out.items():
        if len(a) != n:
            raise FileFormatError(f"{file}: the {k} columns have {len(a)} rows, the gyroscope {n}.")
    if n == 0:
        raise FileFormatError(f"{file}: no samples for {name!r}.")
    if valid is not None:
        valid = np.asarray(valid, dtype=bool).reshape(-1)
        if len(valid) != n:
            raise FileFormatError(f"{file}: `valid` has {len(valid)} entries, the data {n} rows.")
    if rate is not None:
        rate = positive_rate(rate)
    nan_rows = {k: int(np.isnan(a).any(axis=1).sum()) for k, a in out.items() if k in ("gyr", "acc", "mag")}
    if any(nan_rows.values()):
        counts = ", ".join(f"{m} {_WHAT[k]} rows" for k, m in nan_rows.items() if m)
        note(
            f"{file}: {counts} of {n} have empty or NaN cells: read as missing data (NaN rows; filters "
            "hold or skip them and flag them).",
            MissingDataWarning,
        )

    extra: dict[str, Any] = {"dropped": {"repeated": 0, "backwards": 0}, "gaps": [], "missing": nan_rows}
    t = None
    if timestamps is not None:
        t = numbers(timestamps, f"{file}: column {time_column}").reshape(-1)
        if len(t) != n:
            raise FileFormatError(f"{file}: column {time_column} has {len(t)} rows, the data {n}.")
        if not np.isfinite(t).all():
            row = int(np.argmin(np.isfinite(t)))
            raise FileFormatError(f"{file}: column {time_column} has a non-finite time in data row {row}.")
        _, factor = unit("time", time_unit, f"{file}: column {time_column}")
        t = np.ascontiguousarray(t * factor)
        before = None if carry is None else carry.last_time
        if before is not None:  # the previous block's last time comes first, and is kept
            source, repeated, backwards = _core.pos_repair_timestamps(np.concatenate([[before], t]))
            keep = (source == np.arange(n + 1))[1:]
        else:
            source, repeated, backwards = _core.pos_repair_timestamps(t)
            keep = source == np.arange(n)
        if repeated or backwards:
            note(
                f"{file}: {repeated + backwards} timestamps in column {time_column} do not increase "
                f"({repeated} repeated, {backwards} going back): those rows were dropped "
                f"({int(keep.sum())} of {n} kept).",
                TimestampWarning,
            )
            t = t[keep]
            out = {k: a[keep] for k, a in out.items()}
            valid = None if valid is None else valid[keep]
        extra["dropped"] = {"repeated": int(repeated), "backwards": int(backwards)}
        offset = 0 if carry is None else carry.rows
        rows, starts, intervals, missing, nominal = _core.io_gaps(
            t, before, None if carry is None else carry.nominal
        )
        rows = rows + offset
        if carry is not None and len(t):
            carry.last_time, carry.rows = float(t[-1]), carry.rows + len(t)
            if carry.nominal is None and np.isfinite(nominal):
                carry.nominal = float(nominal)
        extra["gaps"] = [
            {"row": int(r), "start": float(s), "interval": float(d), "missing": int(m)}
            for r, s, d, m in zip(rows, starts, intervals, missing, strict=True)
        ]
        if len(rows):
            worst = int(np.argmax(intervals))
            note(
                f"{file}: {len(rows)} gap(s) in column {time_column} longer than {_core.io_gap_factor():g} "
                "sample periods "
                f"({nominal:.6g} s), {int(missing.sum())} samples missing in all; the longest "
                f"{intervals[worst]:.6g} s after t = {starts[worst]:.6g} s. Reported in "
                "meta['gaps'], not filled.",
                GapWarning,
            )
    elif rate is None:
        raise FileFormatError(f"{file}: the file gives no timestamps; pass `rate` (Hz).")
    if carry is not None and carry.guessed is None:
        carry.guessed = dict(guessed)

    info: dict[str, Any] = {
        "format": fmt,
        "source": file,
        "columns": {k: [str(c) for c in v] for k, v in columns.items() if k in out},
        "units": declared,
        "units_guessed": guessed,
        **extra,
        "warnings": issued,
    }
    info.update(meta or {})
    use_rate = rate is not None and (t is None or (regular and not extra["gaps"] and len(t) == n))
    try:
        return Recording(
            gyr=out["gyr"],
            acc=out["acc"],
            mag=out.get("mag"),
            quat=out.get("quat"),
            pos=out.get("pos"),
            valid=valid,
            rate=rate if use_rate else None,
            timestamps=None if use_rate else t,
            name=name,
            meta=info,
        )
    except ImuflowError as e:
        raise FileFormatError(f"{file}: {e}") from None


def unit_message(file: str, k: str, cols: str, declared: str, stat: float, guess: str | None) -> str:
    """The text of a :class:`UnitWarning` (the limits are the core's)."""
    g, gyr_limit, (lo, hi) = _core.io_limits()
    what = {
        "gyr": f"the 99th percentile of |gyr| is {stat:.4g} rad/s, above {gyr_limit:g} rad/s (beyond MEMS "
        "ranges)",
        "acc": f"the median |acc| is {stat:.4g} m/s², expected ≈ {g:.3f}",
        "mag": f"the median |mag| is {stat:.4g} µT, expected {lo:g}–{hi:g} (the Earth's field)",
    }[k]
    looks = f"they look like {guess}" if guess else "they fit no known unit (raw counts?)"
    fix = f"Pass `units={{{k!r}: ...}}`."
    return f"{file}: {_WHAT[k]} columns {cols} declared {declared}: {what}; {looks}. {fix}"
