"""HDF5 files (``h5py``) in a documented generic layout: one recording per group.

A *recording group* is the root or any group (at any depth) holding the datasets ``gyr`` and
``acc``, shape (N, 3) (or (3, N), transposed on reading). It may also hold

* ``mag`` (N, 3), ``quat`` (N, 4, scalar first), ``pos`` (N, 3), ``valid`` (N,);
* ``timestamps`` (or ``time``/``t``; N,) in seconds, or a group attribute ``rate`` (or
  ``sampling_rate``, Hz) — the file's root attributes apply to every group;
* a ``units`` attribute on ``gyr``/``acc``/``mag`` (``deg/s``, ``g``, ``gauss``, …; default
  rad/s, m/s², µT) and on ``timestamps`` (``ms``, ``us``, …; default s);
* attributes ``name`` (default: the group path, or the file name for the root) and ``meta``
  (a JSON object, merged into ``recording.meta``).

This is the layout imuflow's own HDF5 writer is to write, so its files read back here. A
BROAD trial (``imu_gyr``, …) is read by :mod:`imuflow.io.broad` instead.

>>> import tempfile, os, h5py, numpy as np
>>> p = os.path.join(tempfile.mkdtemp(), "two.h5")
>>> with h5py.File(p, "w") as f:
...     f.attrs["rate"] = 100.0
...     for s in ("left", "right"):
...         f[f"{s}/gyr"] = np.zeros((30, 3)); f[f"{s}/acc"] = np.tile([0, 0, 1.0], (30, 1))
...         f[f"{s}/acc"].attrs["units"] = "g"
>>> from imuflow import io
>>> [(r.name, r.rate, float(r.acc[0, 2])) for r in io.read_all(p)]
[('left', 100.0, 9.80665), ('right', 100.0, 9.80665)]
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from imuflow.errors import FileFormatError
from imuflow.io import _common
from imuflow.recording import Recording

_MAGIC = b"\x89HDF\r\n\x1a\n"
_TIME = ("timestamps", "time", "t")
_RATE = ("rate", "sampling_rate")


def _is_hdf5(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            head = f.read(8)
    except OSError:
        return False
    return head == _MAGIC


def _sniff(path: Path) -> bool:
    if not _is_hdf5(path):
        return False
    try:
        import h5py

        with h5py.File(path, "r") as f:
            # BROAD, MATLAB v7.3 and imuflow's own result files are other formats.
            return "imu_gyr" not in f and "imuflow" not in f.attrs and not any(k.startswith("#") for k in f)
    except (ImportError, OSError):
        return False


def _text(v: Any) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)


def read_all(
    path: Path, *, rate: float | None = None, units: dict[str, str] | None = None
) -> list[Recording]:
    """Every recording group of an HDF5 file (see the module docs)."""
    try:
        import h5py
    except ImportError:  # pragma: no cover - depends on the environment
        raise FileFormatError("Reading HDF5 files needs h5py: pip install h5py") from None
    out: list[Recording] = []
    try:
        with h5py.File(path, "r") as f:
            if "imu_gyr" in f:
                from imuflow.io import broad

                return broad.read_all(path)
            groups: list[Any] = []
            f.visititems(
                lambda _, g: (
                    groups.append(g) if isinstance(g, h5py.Group) and "gyr" in g and "acc" in g else None
                )
            )
            if "gyr" in f and "acc" in f:
                groups.insert(0, f)
            if not groups:
                raise FileFormatError(
                    f"{str(path)!r} holds no recording group (datasets gyr and acc); its members are "
                    f"{sorted(f)}."
                )
            root_rate = next((float(f.attrs[k]) for k in _RATE if k in f.attrs), None)
            for g in groups:
                out.append(_group(path, f, g, rate if rate is not None else root_rate, units or {}))
    except OSError as e:
        raise FileFormatError(f"Cannot read {str(path)!r} as HDF5: {e}") from None
    return out


def _group(path: Path, f: Any, g: Any, rate: float | None, units: dict[str, str]) -> Recording:
    gpath = g.name.strip("/")
    where = f"{path}: {gpath or '/'}"
    fields: dict[str, Any] = {}
    declared: dict[str, str] = {}
    for k in ("gyr", "acc", "mag", "quat", "pos"):
        if k not in g:
            continue
        a = np.asarray(g[k][()])
        width = 4 if k == "quat" else 3
        if a.ndim == 2 and a.shape[0] == width and a.shape[1] != width:
            a = a.T
        fields[k] = a
        if k in ("gyr", "acc", "mag"):
            declared[k] = units.get(k) or _text(g[k].attrs.get("units", _common.SI[k]))
    tkey = next((k for k in _TIME if k in g), None)
    r = next((float(g.attrs[k]) for k in _RATE if k in g.attrs), rate)
    meta: dict[str, Any] = {}
    if "meta" in g.attrs:
        try:
            meta = json.loads(_text(g.attrs["meta"]))
        except json.JSONDecodeError as e:
            raise FileFormatError(f"{where}: the `meta` attribute is not JSON: {e}") from None
        if not isinstance(meta, dict):
            raise FileFormatError(f"{where}: the `meta` attribute is not a JSON object.")
    if tkey is None and r is None:
        raise FileFormatError(f"{where}: no timestamps dataset and no `rate` attribute; pass `rate` (Hz).")
    rec = _common.build(
        path,
        "hdf5",
        name=_text(g.attrs["name"]) if "name" in g.attrs else (gpath or path.stem),
        fields=fields,
        units=declared,
        columns={k: [f"/{gpath}/{k}" if gpath else f"/{k}"] for k in fields},
        timestamps=None if tkey is None else g[tkey][()],
        time_unit=_text(g[tkey].attrs.get("units", "s")) if tkey else "s",
        time_column=f"/{gpath}/{tkey}" if tkey else "time",
        rate=None if tkey is not None else r,
        valid=np.asarray(g["valid"][()]).astype(bool).reshape(-1) if "valid" in g else None,
    )
    rec.meta = {**meta, **rec.meta}  # what the reader found wins over what the file says
    return rec


def _format() -> Any:
    from imuflow.io import Format

    return Format(
        "hdf5", (".h5", ".hdf5", ".hdf", ".he5"), _sniff, read_all, None, doc="HDF5, one group per recording"
    )


FORMAT = _format()
