"""Delimited text (CSV, TSV, semicolon- or space-separated): any table of IMU samples.

``read(path, format="csv", columns=..., units=..., time=..., rate=...)``:

* ``columns`` maps ``gyr``, ``acc`` (required), ``mag``, ``quat`` (w, x, y, z) and ``pos`` to
  the file's column names (or 0-based indices), three per field (four for ``quat``). Without
  it the header is searched: ``gx``/``gyr_x``/``gyro_x``/``Gyroscope X``… for the gyroscope,
  ``ax``/``acc_x``/``Accelerometer X``… for the accelerometer, ``mx``/``mag_x``… for the
  magnetometer, ``qw``/``quat_w``/``q0``… for a quaternion.
* ``units`` maps ``gyr`` (``rad/s``, ``deg/s``), ``acc`` (``m/s^2``, ``g``, ``mg``) and ``mag``
  (``uT``, ``gauss``, ``nT``, ``mT``, ``counts``/``a.u.`` kept as they are) to the unit in the
  file. Without it, a unit written in the header (``Gyroscope X (deg/s)``, ``acc_x [g]``) is
  used, else the computing unit (rad/s, m/s², µT). Values are converted to rad/s, m/s², µT.
* ``time``: the timestamp column (default: a column named ``time``, ``timestamp``, ``t``…),
  in ``time_unit`` (``s``, ``ms``, ``us``, ``ns``; default from the header, else ``s``); or
  ``rate`` (Hz) when the file has no timestamps (``time=False`` ignores a time column).
* ``delimiter`` (default: tab for ``.tsv``, else guessed from the header among ``, ; tab``
  and spaces); lines starting with ``#``, ``//`` or ``%`` are comments; the first other line
  is the header. An empty cell or ``nan`` is a missing value (NaN); a cell that is not a number
  or is infinite, and a line with too few cells, is an error naming the file, line and column
  (a short last line, from a recording cut off, is dropped with a warning).

Readers of named exports (x-io, Xsens, gaitmap) reuse :func:`read_table` and :func:`find_columns`.

>>> import tempfile, os, numpy as np
>>> p = os.path.join(tempfile.mkdtemp(), "rest.csv")
>>> rows = "\\n".join(f"{i/100},0,0,0,0,0,1" for i in range(200))
>>> _ = open(p, "w").write("time,gx,gy,gz,ax,ay,az\\n" + rows)
>>> from imuflow import io
>>> rec = io.read(p, format="csv", units={"gyr": "deg/s", "acc": "g"})
>>> len(rec), round(rec.nominal_rate, 6), rec.acc[0].tolist(), rec.meta["columns"]["gyr"]
(200, 100.0, [0.0, 0.0, 9.80665], ['gx', 'gy', 'gz'])
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from imuflow.errors import FileFormatError, TruncatedWarning
from imuflow.io import _common
from imuflow.recording import Recording

COMMENTS = ("#", "//", "%")
_AXES = {"gyr": "xyz", "acc": "xyz", "mag": "xyz", "pos": "xyz", "quat": "wxyz"}
_STEMS = {
    "gyr": r"g|gyr|gyro|gyroscope|angular[ _]?(?:rate|velocity)|omega|w",
    "acc": r"a|acc|accel|accelerometer|acceleration",
    "mag": r"m|mag|magn|magnetometer|magnetic[ _]?field|b",
    "quat": r"q|quat|quaternion|orientation",
    "pos": r"pos|position",
}
_QUAT_AXES = {"w": "w", "x": "x", "y": "y", "z": "z", "0": "w", "1": "x", "2": "y", "3": "z"}
_TIME = re.compile(r"^(?:t|time|times|timestamp|timestamps|time[ _]?stamp|seconds|sec|elapsed[ _]?time)$")
_UNIT = re.compile(r"\s*[\(\[]\s*([^\)\]]*?)\s*[\)\]]\s*$")


def split_unit(header: str) -> tuple[str, str | None]:
    """``"Gyroscope X (deg/s)"`` → ``("Gyroscope X", "deg/s")``; no unit → ``(header, None)``."""
    m = _UNIT.search(header)
    if not m:
        return header.strip(), None
    return header[: m.start()].strip(), m.group(1)


def find_columns(header: Sequence[str]) -> tuple[dict[str, list[int]], int | None]:
    """Columns of each field recognised by name in ``header``, and the time column (or None)."""
    names = [split_unit(h)[0].lower().strip() for h in header]
    found: dict[str, list[int]] = {}
    for field, stems in _STEMS.items():
        axes = _AXES[field]
        pat = re.compile(rf"^(?:{stems})[ _\-\.]?([a-z0-9])$")
        hits: dict[str, int] = {}
        for i, n in enumerate(names):
            m = pat.match(n)
            if not m:
                continue
            ax = _QUAT_AXES.get(m.group(1), "") if field == "quat" else str(m.group(1))
            if ax and ax in axes and ax not in hits:
                hits[ax] = i
        if all(a in hits for a in axes):
            found[field] = [hits[a] for a in axes]
    time = next((i for i, n in enumerate(names) if _TIME.match(n)), None)
    return found, time


def _lines(path: Path) -> list[str]:
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise FileFormatError(f"Cannot read {str(path)!r}: {e.strerror}.") from None
    _refuse_binary(path, raw)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")  # a header with a '°' or 'µ' from an older export
    return text.splitlines()


def _refuse_binary(path: Path, raw: bytes) -> None:
    """A NUL byte in ``raw`` (the file or its start): not a text file."""
    nul = raw.find(0)
    if nul >= 0:
        raise FileFormatError(
            f"{str(path)!r} is not a text file (a NUL byte at offset {nul}); pass `format` if it is a "
            "binary format imuflow reads."
        )


def _cells(row: str, delimiter: str | None) -> list[str]:
    """The cells of a header row, unquoted (``delimiter`` None: runs of whitespace)."""
    return [c.strip().strip('"') for c in (row.split(delimiter) if delimiter else row.split())]


def _delimiter(path: Path, header: str, delimiter: str | None) -> str | None:
    if delimiter is not None:
        return delimiter
    if path.suffix.lower() == ".tsv":
        return "\t"
    for d in ("\t", ",", ";"):
        if d in header:
            return d
    return None  # runs of whitespace


class Table(NamedTuple):
    """A delimited file split into its parts."""

    heads: list[list[str]]
    """The header rows, split into cells."""
    comments: list[str]
    """The comment lines before the header."""
    data: list[str]
    """The lines after the header."""
    delimiter: str | None
    """The delimiter (None: runs of whitespace)."""
    first_line: int
    """The 1-based line number of ``data[0]`` in the file (for messages)."""
    ends_file: bool = True
    """Whether ``data`` runs to the end of the file (only then is a short last line a cut-off)."""


def read_table(
    path: Path,
    *,
    delimiter: str | None = None,
    comments: Sequence[str] = COMMENTS,
    header_rows: int = 1,
) -> Table:
    """The header rows (split), the comment lines and the data lines of a delimited file."""
    lines = _lines(path)
    starts = tuple(comments)
    start = next(
        (i for i, line in enumerate(lines) if line.strip() and not line.strip().startswith(starts)),
        len(lines),
    )
    comment_lines = [line.strip() for line in lines[:start] if line.strip()]
    body = lines[start:]  # comment and blank lines among the data: left to parse()
    if len(body) < header_rows:
        raise FileFormatError(f"{str(path)!r} has no header row (and no data).")
    d = _delimiter(path, body[0], delimiter)
    heads = [_cells(row, d) for row in body[:header_rows]]
    return Table(heads, comment_lines, body[header_rows:], d, start + header_rows + 1)


def parse(
    path: Path,
    table: Table,
    cols: Sequence[int],
    comments: Sequence[str] = COMMENTS,
) -> np.ndarray:
    """The numbers in columns ``cols`` of the data lines of ``table``.

    Blank and comment lines are skipped; an empty cell or ``nan`` is a missing value (NaN). A
    cell that is not a number, an infinity, or a line with fewer cells than the header is a
    :class:`FileFormatError` naming the file, the line and the column, except a short last line
    (a recording cut off while it was written), which is dropped with a warning.
    """
    header = table.heads[-1]
    width = len(header)
    if max(cols, default=0) >= width:
        raise FileFormatError(f"{str(path)!r}: column {max(cols)} does not exist (the header has {width}).")
    data, d = table.data, table.delimiter
    if next(_data_lines(table, comments), None) is None:
        raise FileFormatError(f"{str(path)!r} has a header but no data rows.")
    out = None
    try:
        out = np.loadtxt(
            data, delimiter=d, usecols=list(cols), ndmin=2, dtype=np.float64, comments=list(comments)
        )
    except ValueError:
        out = _parse_cells(path, table, cols, comments)  # empty or text cells, short lines: found one by one
    if out is None or not len(out):
        raise FileFormatError(f"{str(path)!r} has a header but no data rows.")
    hit = _common.first_infinite(out)
    if hit is not None:
        row, k = hit
        line = _line_of(table, row, comments)
        raise FileFormatError(
            f"{str(path)!r}, line {line}, column {header[cols[k]]!r}: an infinite value "
            f"({out[row, k]}); imuflow reads finite numbers (an empty cell or nan marks a missing value)."
        )
    return out


def _data_lines(table: Table, comments: Sequence[str]) -> Iterator[tuple[int, str]]:
    starts = tuple(comments)
    for i, line in enumerate(table.data):
        s = line.strip()
        if s and not s.startswith(starts):
            yield table.first_line + i, s


def _line_of(table: Table, row: int, comments: Sequence[str]) -> int:
    return next(itertools.islice(_data_lines(table, comments), row, None))[0]


def _parse_cells(path: Path, table: Table, cols: Sequence[int], comments: Sequence[str]) -> np.ndarray:
    header, d = table.heads[-1], table.delimiter
    width = len(header)
    lines = list(_data_lines(table, comments))
    out = np.empty((len(lines), len(cols)))
    kept = 0
    for r, (number, s) in enumerate(lines):
        cells = s.split(d) if d else s.split()
        if len(cells) < width:
            if r == len(lines) - 1 and r > 0 and table.ends_file:
                _common.warn(
                    f"{str(path)!r}, line {number}: the last line has {len(cells)} of {width} cells (the "
                    "file was cut off?): dropped.",
                    TruncatedWarning,
                )
                break
            raise FileFormatError(
                f"{str(path)!r}, line {number}: {len(cells)} cells, the header has {width} ({header})."
            )
        for k, c in enumerate(cols):
            cell = cells[c].strip().strip('"')
            if not cell:
                out[kept, k] = np.nan
                continue
            try:
                out[kept, k] = float(cell)
            except ValueError:
                raise FileFormatError(
                    f"{str(path)!r}, line {number}, column {header[c]!r}: {cell!r} is not a number."
                ) from None
        kept += 1
    return out[:kept]


def _index(path: Path, header: list[str], c: Any, field: str) -> int:
    if isinstance(c, (int, np.integer)) and not isinstance(c, bool):
        if not 0 <= int(c) < len(header):
            raise FileFormatError(
                f"{str(path)!r}: column index {c} for `{field}` is out of range (0–{len(header) - 1})."
            )
        return int(c)
    if isinstance(c, str):
        if c in header:
            return header.index(c)
        low = [h.lower() for h in header]
        bare = [split_unit(h)[0].lower() for h in header]
        for names in (low, bare):
            if c.lower() in names:
                return names.index(c.lower())
    raise FileFormatError(f"{str(path)!r} has no column {c!r} (for `{field}`); its columns are {header}.")


@dataclass(frozen=True)
class _Plan:
    """Which columns of a delimited file hold what, in which units (from the header and the
    options), so that the whole file and each streamed block are read alike."""

    header: list[str]
    cols: dict[str, list[int]]
    tcol: int | None
    declared: dict[str, str]
    time_unit: str
    rate: float | None
    name: str
    fmt: str

    @property
    def order(self) -> list[int]:
        return [c for f in self.cols for c in self.cols[f]] + ([self.tcol] if self.tcol is not None else [])

    def build(self, path: Path, values: np.ndarray, carry: _common.Carry | None = None) -> Recording:
        fields: dict[str, Any] = {}
        k = 0
        for f, cs in self.cols.items():
            fields[f] = values[:, k : k + len(cs)]
            k += len(cs)
        h = self.header
        return _common.build(
            path,
            self.fmt,
            name=self.name,
            fields=fields,
            units=self.declared,
            columns={f: [h[c] for c in cs] for f, cs in self.cols.items()},
            timestamps=values[:, -1] if self.tcol is not None else None,
            time_unit=self.time_unit,
            time_column=h[self.tcol] if self.tcol is not None else "time",
            rate=self.rate,
            carry=carry,
        )


def _plan(
    path: Path,
    header: list[str],
    *,
    columns: Mapping[str, Sequence[str | int]] | None,
    units: Mapping[str, str] | None,
    time: str | int | bool | None,
    time_unit: str | None,
    rate: float | None,
    name: str | None,
    fmt: str,
) -> _Plan:
    auto, auto_time = find_columns(header)
    if columns is None:
        cols = auto
    else:
        if not isinstance(columns, Mapping):
            raise FileFormatError(
                f"Expected `columns` to map fields to column names, got {type(columns).__name__}."
            )
        cols = {}
        for field, names in columns.items():
            if field not in _AXES:
                raise FileFormatError(
                    f"Expected the keys of `columns` to be among {sorted(_AXES)}, got {field!r}."
                )
            if isinstance(names, (str, bytes)) or len(names) != len(_AXES[field]):
                raise FileFormatError(
                    f"Expected `columns[{field!r}]` to name {len(_AXES[field])} columns, got {names!r}."
                )
            cols[field] = [_index(path, header, c, field) for c in names]
    for need in ("gyr", "acc"):
        if need not in cols:
            raise FileFormatError(
                f"{str(path)!r}: no {need} columns recognised in the header {header}; pass "
                f"`columns={{{need!r}: [x, y, z], ...}}`."
            )
    if time is False:
        tcol = None
    elif time is None or time is True:
        tcol = auto_time
    else:
        tcol = _index(path, header, time, "time")
    if tcol is None and rate is None:
        raise FileFormatError(
            f"{str(path)!r} has no time column (looked for time/timestamp/t); pass `time` or `rate`."
        )
    if tcol is not None and rate is not None and time is None:
        tcol = None  # an explicit rate wins over a guessed time column
    declared: dict[str, str] = {}
    given = dict(units or {})
    for f in ("gyr", "acc", "mag"):
        if f in given:
            declared[f] = given.pop(f)
        elif f in cols:
            head_units = {split_unit(header[c])[1] for c in cols[f]}
            head = head_units.pop() if len(head_units) == 1 else None
            declared[f] = head if head else _common.SI[f]
    if given:
        raise FileFormatError(f"Expected the keys of `units` to be among gyr, acc, mag, got {sorted(given)}.")
    tu = time_unit
    if tu is None:
        tu = (split_unit(header[tcol])[1] if tcol is not None else None) or "s"
    return _Plan(header, cols, tcol, declared, tu, rate, name or path.stem, fmt)


def read_all(
    path: Path,
    *,
    columns: Mapping[str, Sequence[str | int]] | None = None,
    units: Mapping[str, str] | None = None,
    time: str | int | bool | None = None,
    time_unit: str | None = None,
    rate: float | None = None,
    delimiter: str | None = None,
    name: str | None = None,
    fmt: str = "csv",
) -> list[Recording]:
    """The one recording of a delimited file (see the module docs for the options)."""
    table = read_table(path, delimiter=delimiter)
    (header,) = table.heads
    plan = _plan(
        path,
        header,
        columns=columns,
        units=units,
        time=time,
        time_unit=time_unit,
        rate=rate,
        name=name,
        fmt=fmt,
    )
    return [plan.build(path, parse(path, table, plan.order))]


def chunks(
    path: Path,
    size: int,
    *,
    columns: Mapping[str, Sequence[str | int]] | None = None,
    units: Mapping[str, str] | None = None,
    time: str | int | bool | None = None,
    time_unit: str | None = None,
    rate: float | None = None,
    delimiter: str | None = None,
    name: str | None = None,
    fmt: str = "csv",
) -> Iterator[Recording]:
    """The recording of a delimited file as consecutive recordings of at most ``size`` rows,
    reading ``size`` lines at a time (memory holds one block, never the file): the same checks,
    units and timestamp policy as :func:`read_all`, carried across the blocks (a row whose time
    repeats the previous block's last is dropped too; each warning is issued once)."""
    lines = _stream_lines(path)
    head: list[str] = []
    first = 1
    for at, line in lines:
        s = line.strip()
        if s and not s.startswith(COMMENTS):
            head, first = [line], at + 1
            break
    if not head:
        raise FileFormatError(f"{str(path)!r} has no header row (and no data).")
    d = _delimiter(path, head[0], delimiter)
    header = _cells(head[0], d)
    plan = _plan(
        path,
        header,
        columns=columns,
        units=units,
        time=time,
        time_unit=time_unit,
        rate=rate,
        name=name,
        fmt=fmt,
    )
    carry = _common.Carry()
    block: list[str] = []
    any_rows = False
    for number, line in lines:
        if len(block) == size:  # a full block with more to come: its last line is not a cut-off
            t = Table([header], [], block, d, first, ends_file=False)
            if next(_data_lines(t, COMMENTS), None) is not None:
                any_rows = True
                yield plan.build(path, parse(path, t, plan.order), carry)
            block, first = [], number
        block.append(line)
    last = Table([header], [], block, d, first)
    if next(_data_lines(last, COMMENTS), None) is not None:
        yield plan.build(path, parse(path, last, plan.order), carry)
    elif not any_rows:
        raise FileFormatError(f"{str(path)!r} has a header but no data rows.")


def _stream_lines(path: Path) -> Iterator[tuple[int, str]]:
    """``(line number, line)`` of a text file, read lazily (refused if it holds a NUL byte in
    its first 64 kB, as :func:`_lines` refuses one anywhere)."""
    try:
        with open(path, "rb") as fb:
            start = fb.read(1 << 16)
    except OSError as e:
        raise FileFormatError(f"Cannot read {str(path)!r}: {e.strerror}.") from None
    _refuse_binary(path, start)
    try:
        start.decode("utf-8-sig")
        encoding = "utf-8-sig"
    except UnicodeDecodeError as e:
        encoding = "utf-8-sig" if e.start > len(start) - 4 else "latin-1"  # a character cut at 64 kB
    with open(path, encoding=encoding, errors="replace", newline=None) as f:
        for i, line in enumerate(f, start=1):
            yield i, line.rstrip("\r\n")


def _sniff(path: Path) -> bool:
    return False  # generic: chosen by suffix (.csv, .tsv, .txt) or by name


def _format() -> Any:
    from imuflow.io import Format

    return Format(
        "csv",
        (".csv", ".tsv", ".txt", ".dat"),
        _sniff,
        read_all,
        None,
        doc="delimited text with a column mapping",
        chunks=chunks,
        chunk_options=True,
    )


FORMAT = _format()
