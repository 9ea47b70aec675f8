"""Xsens MT Manager text exports (MTi, MTw; ``.txt``, tab-, comma- or semicolon-separated).

MT Manager writes comment lines starting with ``//`` (``// Update Rate: 100.0Hz``,
``// Filter Profile: …``, ``// Firmware Version: …``), then a header row of its data
identifiers, then one row per packet. The columns read here, in Xsens's units (MTi User Manual):

* ``PacketCounter`` (wraps at 65536) and ``SampleTimeFine`` (ticks of 0.1 ms, wraps at 2³²);
* ``Acc_X/Y/Z`` m/s², ``Gyr_X/Y/Z`` rad/s, ``Mag_X/Y/Z`` arbitrary units (the field normalised
  to 1 at Xsens's calibration: not checked against µT, kept as it is);
* ``Quat_q0…q3``: the device's own orientation, scalar first, sensor → local earth frame (ENU by
  default), stored as the recording's ``quat`` with ``meta["quat_source"] = "device"``.

Time: ``SampleTimeFine`` unwrapped (``tick`` seconds per tick, default 1e-4), else the unwrapped
``PacketCounter`` over the update rate (a jump is a lost packet, reported as a gap), else the
update rate alone. ``rate=`` overrides the ``// Update Rate`` comment. An empty cell (a packet
without that output) is a missing value (NaN).

>>> import tempfile, os
>>> p = os.path.join(tempfile.mkdtemp(), "MT_0001.txt")
>>> head = "// Update Rate: 100.0Hz\\nPacketCounter\\tAcc_X\\tAcc_Y\\tAcc_Z\\tGyr_X\\tGyr_Y\\tGyr_Z\\n"
>>> _ = open(p, "w").write(head + "".join(f"{i}\\t0\\t0\\t9.81\\t0\\t0\\t0\\n" for i in range(10)))
>>> from imuflow import io
>>> rec = io.read(p)
>>> io.guess_format(p), rec.rate, len(rec)
('xsens', 100.0, 10)
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from imuflow.errors import FileFormatError
from imuflow.io import _common, delimited
from imuflow.recording import Recording

UNITS = {"gyr": "rad/s", "acc": "m/s^2", "mag": "a.u."}
_FIELDS = {
    "acc": ("Acc_X", "Acc_Y", "Acc_Z"),
    "gyr": ("Gyr_X", "Gyr_Y", "Gyr_Z"),
    "mag": ("Mag_X", "Mag_Y", "Mag_Z"),
    "quat": ("Quat_q0", "Quat_q1", "Quat_q2", "Quat_q3"),
}
_RATE = re.compile(r"update\s*rate\s*:\s*([0-9.]+)\s*hz", re.IGNORECASE)
_COUNTER_WRAP = 2**16
_FINE_WRAP = 2**32


def _head(path: Path) -> str:
    try:
        with open(path, encoding="utf-8-sig", errors="replace") as f:
            return f.read(8192)
    except OSError:
        return ""


def _sniff(path: Path) -> bool:
    for line in _head(path).splitlines():
        s = line.strip()
        if s and not s.startswith("//"):
            cells = set(re.split(r"[\t,;]", s))
            return {"Acc_X", "Gyr_X"} <= cells
    return False


def unwrap(counter: np.ndarray, wrap: int) -> np.ndarray:
    """A counter that wraps at ``wrap`` made monotonic (each backward step of more than half
    the range is one wrap)."""
    d = np.diff(counter)
    turns = np.concatenate([[0], np.cumsum(d < -wrap / 2)])
    return counter + turns * float(wrap)


def read_all(
    path: Path,
    *,
    rate: float | None = None,
    units: dict[str, str] | None = None,
    tick: float = 1e-4,
    name: str | None = None,
) -> list[Recording]:
    """The recording of an MT Manager text export (see the module docs)."""
    table = delimited.read_table(path, comments=("//",))
    (header,), comments = table.heads, table.comments
    if "Acc_X" not in header or "Gyr_X" not in header:
        raise FileFormatError(
            f"{str(path)!r} is not an Xsens MT Manager export: no Acc_X/Gyr_X columns in the header {header}."
        )
    if rate is None:
        m = next((m for m in map(_RATE.search, comments) if m), None)
        rate = float(m.group(1)) if m else None
    if rate is not None:
        rate = _common.positive_rate(rate)
    cols: dict[str, list[int]] = {}
    for field, names in _FIELDS.items():
        present = [n in header for n in names]
        if all(present):
            cols[field] = [header.index(n) for n in names]
        elif any(present):
            missing = [n for n, p in zip(names, present, strict=True) if not p]
            raise FileFormatError(
                f"{str(path)!r}: columns {missing} are missing (the others of {field} are there)."
            )
    clock = next((c for c in ("SampleTimeFine", "PacketCounter") if c in header), None)
    order = [i for idx in cols.values() for i in idx] + ([header.index(clock)] if clock else [])
    values = delimited.parse(path, table, order)
    fields: dict[str, Any] = {}
    k = 0
    for f, idx in cols.items():
        fields[f] = values[:, k : k + len(idx)]
        k += len(idx)
    ts = None
    regular = False
    if clock == "SampleTimeFine":
        ts = unwrap(values[:, -1], _FINE_WRAP) * float(tick)
    elif clock == "PacketCounter":
        if rate is None:
            raise FileFormatError(
                f"{str(path)!r} has no '// Update Rate' line and no SampleTimeFine; pass `rate` (Hz)."
            )
        ts = unwrap(values[:, -1], _COUNTER_WRAP) / rate
        regular = True
    elif rate is None:
        raise FileFormatError(
            f"{str(path)!r} has no time column and no '// Update Rate' line; pass `rate` (Hz)."
        )
    declared = {**UNITS, **(units or {})}
    return [
        _common.build(
            path,
            "xsens",
            name=name or path.stem,
            fields=fields,
            units={f: declared[f] for f in fields if f in declared},
            columns={f: [header[i] for i in idx] for f, idx in cols.items()},
            timestamps=ts,
            time_column=clock or "time",
            rate=rate if (ts is None or regular) else None,
            regular=regular,
            meta={
                "comments": comments,
                "update_rate": rate,
                **({"quat_source": "device"} if "quat" in fields else {}),
            },
        )
    ]


def _format() -> Any:
    from imuflow.io import Format

    return Format("xsens", (), _sniff, read_all, None, doc="Xsens MT Manager text export")


FORMAT = _format()
