"""x-io Technologies exports: NGIMU and x-IMU3 CSV files (``sensors.csv``, ``Inertial.csv``).

The x-io GUIs write one header row naming each column with its unit: ``Time (s)`` (NGIMU) or
``Timestamp (us)`` (x-IMU3), ``Gyroscope X (deg/s)`` …, ``Accelerometer X (g)`` …, and in
NGIMU's ``sensors.csv`` ``Magnetometer X (uT)`` … (x-IMU3 writes its magnetometer to a file of
its own, ``Magnetometer.csv``, at another rate: read it separately). The units come from the
header, so they are converted (deg/s → rad/s, g → m/s²) without options; ``units=`` overrides.

x-io loggers re-send a sample where one was lost, so the timestamps repeat (the walking
recording of x-io's Gait-Tracking has 205 such rows): the readers' one policy applies — rows
whose timestamp is not larger than the last kept one are dropped, with a
:class:`~imuflow.errors.TimestampWarning` giving the count (see :mod:`imuflow.io`).

>>> import tempfile, os
>>> p = os.path.join(tempfile.mkdtemp(), "sensors.csv")
>>> head = "Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),"
>>> head += "Accelerometer X (g),Accelerometer Y (g),Accelerometer Z (g)\\n"
>>> _ = open(p, "w").write(head + "".join(f"{i * 0.01:.2f},0,0,0,0,0,1\\n" for i in range(100)))
>>> from imuflow import io
>>> rec = io.read(p)
>>> io.guess_format(p), rec.meta["units"], float(rec.acc[0, 2])
('xio', {'gyr': 'deg/s', 'acc': 'g'}, 9.80665)
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from imuflow.io import delimited
from imuflow.recording import Recording

_GYR = ("Gyroscope X", "Gyroscope Y", "Gyroscope Z")
_ACC = ("Accelerometer X", "Accelerometer Y", "Accelerometer Z")
_MAG = ("Magnetometer X", "Magnetometer Y", "Magnetometer Z")
_TIMES = ("Time", "Timestamp")


def _header(path: Path) -> list[str] | None:
    try:
        with open(path, encoding="utf-8-sig", errors="replace") as f:
            first = f.readline(4096)
    except OSError:
        return None
    return [delimited.split_unit(c.strip())[0] for c in first.split(",")]


def _sniff(path: Path) -> bool:
    h = _header(path)
    return h is not None and bool(h) and h[0] in _TIMES and all(c in h for c in (*_GYR, *_ACC))


def read_all(path: Path, *, units: dict[str, str] | None = None, name: str | None = None) -> list[Recording]:
    """The recording of an x-io CSV export (see the module docs)."""
    return delimited.read_all(path, **_options(path, units, name))


def chunks(
    path: Path, size: int, *, units: dict[str, str] | None = None, name: str | None = None
) -> Iterator[Recording]:
    """The recording of an x-io CSV export in blocks of ``size`` rows (:func:`delimited.chunks`)."""
    return delimited.chunks(path, size, **_options(path, units, name))


def _options(path: Path, units: dict[str, str] | None, name: str | None) -> dict[str, Any]:
    from imuflow.errors import FileFormatError

    h = _header(path)
    if not h or h[0] not in _TIMES or not all(c in h for c in (*_GYR, *_ACC)):
        raise FileFormatError(
            f"{str(path)!r} is not an x-io CSV export: expected a header 'Time (s)' or 'Timestamp (us)', "
            f"'Gyroscope X (deg/s)' …, 'Accelerometer X (g)' …, got {h}."
        )
    columns: dict[str, Any] = {"gyr": list(_GYR), "acc": list(_ACC)}
    if all(c in h for c in _MAG):
        columns["mag"] = list(_MAG)
    return {"columns": columns, "units": units, "time": 0, "delimiter": ",", "name": name, "fmt": "xio"}


def _format() -> Any:
    from imuflow.io import Format

    return Format(
        "xio",
        (),
        _sniff,
        read_all,
        None,
        doc="x-io NGIMU / x-IMU3 CSV export",
        chunks=chunks,
        chunk_options=True,
    )


FORMAT = _format()
