"""gaitmap-style CSV: a two-row header (sensor, axis), one recording per sensor.

The layout of the gaitmap project's example data (Küderle et al., IEEE OJEMB 5:163, 2024):
row 1 ``sensor,left_sensor,right_sensor,…``, row 2 ``axis,acc_x,acc_x,…`` (``acc_x`` … ``gyr_z``,
optionally ``mag_x`` …), then one row per sample whose first column is the sample index. gaitmap's
convention is accelerometer in m/s² and gyroscope in deg/s (``units=`` overrides). The file holds no
sampling rate: pass ``rate`` (Hz). The sample index gives the time base, so a jump in it is a gap
(reported in ``meta["gaps"]``, with the recording then on timestamps ``index / rate``).

>>> import tempfile, os
>>> p = os.path.join(tempfile.mkdtemp(), "imu.csv")
>>> axes = ["acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"]
>>> head = "sensor," + ",".join(s for a in axes for s in ("left", "right")) + "\\n"
>>> head += "axis," + ",".join(a for a in axes for _ in (0, 1)) + "\\n"
>>> body = "".join(f"{i},0,0,0,0,9.81,9.81,0,0,0,0,0,0\\n" for i in range(50))
>>> _ = open(p, "w").write(head + body)
>>> from imuflow import io
>>> [(r.name, len(r), r.rate) for r in io.read_all(p, rate=100.0)]
[('left', 50, 100.0), ('right', 50, 100.0)]
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from imuflow.errors import FileFormatError
from imuflow.io import _common, delimited
from imuflow.recording import Recording

#: gaitmap's unit convention for its sensor data.
UNITS = {"gyr": "deg/s", "acc": "m/s^2", "mag": "uT"}
_FIELDS = {
    "acc": ("acc_x", "acc_y", "acc_z"),
    "gyr": ("gyr_x", "gyr_y", "gyr_z"),
    "mag": ("mag_x", "mag_y", "mag_z"),
}


def _sniff(path: Path) -> bool:
    try:
        with open(path, encoding="utf-8-sig", errors="replace") as f:
            a, b = f.readline(65536), f.readline(65536)
    except OSError:
        return False
    return a.split(",", 1)[0].strip() == "sensor" and b.split(",", 1)[0].strip() == "axis" and "gyr_x" in b


def read_all(
    path: Path, *, rate: float | None = None, units: dict[str, str] | None = None
) -> list[Recording]:
    """One recording per sensor of a gaitmap-style file (see the module docs)."""
    if not _sniff(path):
        raise FileFormatError(
            f"{str(path)!r} is not a gaitmap-style CSV: expected a first row 'sensor,…' and a second "
            "'axis,…gyr_x…'."
        )
    if rate is None:
        raise FileFormatError(f"{str(path)!r}: gaitmap CSV files carry no sampling rate; pass `rate` (Hz).")
    rate = _common.positive_rate(rate)
    table = delimited.read_table(path, delimiter=",", header_rows=2)
    sensors, axes = table.heads
    if len(sensors) != len(axes):
        raise FileFormatError(
            f"{str(path)!r}: the two header rows have {len(sensors)} and {len(axes)} columns."
        )
    declared = {**UNITS, **(units or {})}
    names = list(dict.fromkeys(sensors[1:]))
    wanted: dict[str, dict[str, list[int]]] = {}
    for s in names:
        cols = {}
        for field, ax in _FIELDS.items():
            idx = [next((i for i in range(1, len(axes)) if sensors[i] == s and axes[i] == a), -1) for a in ax]
            if all(i >= 0 for i in idx):
                cols[field] = idx
            elif any(i >= 0 for i in idx) or field != "mag":
                raise FileFormatError(f"{str(path)!r}: sensor {s!r} lacks some of the columns {list(ax)}.")
        wanted[s] = cols
    flat = [0] + [i for cols in wanted.values() for idx in cols.values() for i in idx]
    values = delimited.parse(path, table, flat)
    index = values[:, 0]
    where = {c: k for k, c in enumerate(flat)}
    out = []
    for s, cols in wanted.items():
        fields = {f: values[:, [where[i] for i in idx]] for f, idx in cols.items()}
        out.append(
            _common.build(
                path,
                "gaitmap",
                name=s,
                fields=fields,
                units={f: declared[f] for f in fields},
                columns={f: [f"{s}/{axes[i]}" for i in idx] for f, idx in cols.items()},
                timestamps=np.asarray(index, dtype=np.float64) / rate,
                time_column=f"{sensors[0]} (sample index / rate)",
                rate=rate,
                regular=bool(np.all(np.diff(index) == 1)),
            )
        )
    return out


def _format() -> Any:
    from imuflow.io import Format

    return Format("gaitmap", (), _sniff, read_all, None, doc="gaitmap-style CSV (two header rows)")


FORMAT = _format()
