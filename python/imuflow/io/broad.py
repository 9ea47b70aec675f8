"""BROAD benchmark trial files (``.hdf5``/``.h5`` or ``.mat``): :func:`imuflow.datasets.broad.read_broad_file`
behind the :mod:`imuflow.io` table, with the readers' plausibility checks.

BROAD (Laidig et al., *Data* 6(7):72, 2021) stores ``imu_gyr`` rad/s, ``imu_acc`` m/s²,
``imu_mag`` µT, the optical reference ``opt_quat``/``opt_pos`` and the ``movement`` mask at
``sampling_rate`` Hz; see :mod:`imuflow.datasets.broad` for the details and the dataset folder.

>>> import tempfile, h5py, numpy as np
>>> p = tempfile.mkdtemp() + "/01_demo.hdf5"
>>> with h5py.File(p, "w") as f:
...     f["imu_gyr"] = np.zeros((5, 3)); f["imu_acc"] = np.tile([0, 0, 9.81], (5, 1))
...     f.attrs["sampling_rate"] = 100.0
>>> from imuflow import io
>>> io.guess_format(p), io.read(p).rate
('broad', 100.0)
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from imuflow import _core
from imuflow.errors import FileFormatError, UnitWarning
from imuflow.io import _common
from imuflow.recording import Recording

UNITS = {"gyr": "rad/s", "acc": "m/s^2", "mag": "uT"}


def _sniff(path: Path) -> bool:
    """An HDF5 file with an ``imu_gyr`` dataset (a BROAD ``.mat`` is recognised by the mat reader)."""
    try:
        with open(path, "rb") as f:
            head = f.read(8)
    except OSError:
        return False
    if head != b"\x89HDF\r\n\x1a\n":
        return False
    try:
        import h5py

        with h5py.File(path, "r") as h:
            return "imu_gyr" in h
    except Exception:  # a sniffer never raises
        return False


def read_all(path: Path) -> list[Recording]:
    """The trial in a BROAD file, with the unit checks of every reader."""
    from imuflow.datasets.base import DatasetError
    from imuflow.datasets.broad import read_broad_file

    try:
        rec = read_broad_file(path)
    except DatasetError as e:
        raise FileFormatError(str(e)) from None
    issued = []
    for k, u in UNITS.items():
        a = getattr(rec, k)
        if a is None:
            continue
        stat, ok, guess = _core.io_check_units(k, a, u)
        if not ok:
            msg = _common.unit_message(str(path), k, f"imu_{k}", u, stat, guess)
            issued.append(msg)
            _common.warn(msg, UnitWarning)
    rec.meta = {
        **rec.meta,
        "format": "broad",
        "columns": {k: [f"imu_{k}"] for k in UNITS if getattr(rec, k) is not None},
        "units": {k: u for k, u in UNITS.items() if getattr(rec, k) is not None},
        "dropped": {"repeated": 0, "backwards": 0},
        "gaps": [],
        "warnings": issued,
    }
    return [rec]


def _format() -> Any:
    from imuflow.io import Format

    return Format("broad", (), _sniff, read_all, None, doc="BROAD benchmark trial (.hdf5/.mat)")


FORMAT = _format()
