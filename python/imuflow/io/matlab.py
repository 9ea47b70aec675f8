"""MATLAB ``.mat`` files (v5 through ``scipy.io``, v7.3 through ``h5py``): one recording per sensor.

Layouts read:

* one struct per sensor (or body segment) with fields ``gyr`` and ``acc`` and optionally ``mag``,
  ``quat`` (scalar first) and its own time; the recording is named after the variable (nested
  structs: ``outer/inner``). This is the layout of qmt's full-body example (16 segments,
  ``upper_arm_left.acc`` …, a shared ``t``);
* ``gyr`` and ``acc`` as top-level variables: one recording named after the file;
* a BROAD trial (``imu_gyr``, ``imu_acc``, ``sampling_rate``): read as :mod:`imuflow.io.broad`
  (so ``guess_format`` names a BROAD ``.mat`` file ``mat``; its recording says ``broad``);
* PyShoe's foot-mounted trials (``imu`` (N, 6): accelerometer then gyroscope, ``ts``, and the
  VICON position ``gt``, its mirrored y negated into ``pos``; Wagstaff et al., IEEE Sensors J.
  2020): one recording named after the file.

Time: a ``t``/``time``/``timestamps`` vector (seconds; ``time_unit=`` otherwise) in the struct or
at the top level, else a rate (``rate``/``fs``/``sampling_rate``/``freq``, Hz) in the struct or at
the top level, else ``rate=``. Units are SI unless ``units=`` says otherwise (one mapping for
every sensor); arrays stored (3, N) — as MATLAB v7.3 files store (N, 3) ones — are transposed.
``sensors=`` limits the recordings read to the names given.

>>> import tempfile, os, numpy as np, scipy.io
>>> p = os.path.join(tempfile.mkdtemp(), "two.mat")
>>> s = {"gyr": np.zeros((20, 3)), "acc": np.tile([0, 0, 9.81], (20, 1))}
>>> scipy.io.savemat(p, {"hand": s, "forearm": s, "t": np.arange(20) / 50.0})
>>> from imuflow import io
>>> [(r.name, len(r), round(r.nominal_rate, 6)) for r in io.read_all(p)]
[('hand', 20, 50.0), ('forearm', 20, 50.0)]
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from imuflow.errors import FileFormatError
from imuflow.io import _common
from imuflow.recording import Recording

_FIELDS = ("gyr", "acc", "mag", "quat")
_TIME = ("t", "time", "timestamps", "timestamp")
_RATE = ("rate", "fs", "Fs", "sampling_rate", "freq", "frequency")
_V5 = b"MATLAB 5.0 MAT-file"
_HDF5 = b"\x89HDF\r\n\x1a\n"


def _magic(path: Path) -> bytes:
    try:
        with open(path, "rb") as f:
            return f.read(520)
    except OSError:
        return b""


def _sniff(path: Path) -> bool:
    head = _magic(path)
    # By the header alone (listing the variables of a compressed file costs a full decompression):
    # a BROAD trial in .mat form is recognised when read, and handed to the broad reader.
    return head.startswith(_V5) or (path.suffix.lower() == ".mat" and head[512:520] == _HDF5)


def _plain(x: Any) -> Any:
    """scipy's mat_struct objects as dicts, recursively."""
    if hasattr(x, "_fieldnames"):
        return {k: _plain(getattr(x, k)) for k in x._fieldnames}
    return x


def _load(path: Path) -> dict[str, Any]:
    if _magic(path).startswith(_V5):
        import scipy.io as spio

        try:
            m = spio.loadmat(path, squeeze_me=True, struct_as_record=False)
        except Exception as e:
            raise FileFormatError(f"Cannot read {str(path)!r} as a MATLAB file: {e}") from None
        return {k: _plain(v) for k, v in m.items() if not k.startswith("__")}
    import h5py

    def walk(node: Any) -> Any:
        if isinstance(node, h5py.Group):
            return {k: walk(v) for k, v in node.items() if not k.startswith("#")}
        a = node[()]
        return a.T if isinstance(a, np.ndarray) and a.ndim == 2 else a

    try:
        with h5py.File(path, "r") as f:
            return {k: walk(v) for k, v in f.items() if not k.startswith("#")}
    except OSError as e:
        raise FileFormatError(f"Cannot read {str(path)!r} as a MATLAB v7.3 (HDF5) file: {e}") from None


def _rows(a: Any, width: int, where: str) -> np.ndarray:
    x = _common.numbers(a, where)
    if x.ndim == 2 and x.shape[0] == width and x.shape[1] != width:
        x = x.T
    if x.ndim != 2 or x.shape[1] != width:
        raise FileFormatError(f"{where}: expected shape (N, {width}), got {x.shape}.")
    return x


def _scalar(d: dict[str, Any], keys: Sequence[str]) -> float | None:
    for k in keys:
        if k in d:
            v = np.asarray(d[k], dtype=np.float64).reshape(-1)
            if v.size == 1:
                return float(v[0])
    return None


def _vector(d: dict[str, Any], keys: Sequence[str]) -> tuple[str, np.ndarray] | None:
    for k in keys:
        if k in d:
            v = np.asarray(d[k])
            if v.size > 1 and v.dtype.kind in "fiu":
                return k, v.reshape(-1)
    return None


def _sensors(d: dict[str, Any], prefix: str = "", depth: int = 0) -> list[tuple[str, dict[str, Any]]]:
    out: list[tuple[str, dict[str, Any]]] = []
    for k, v in d.items():
        if isinstance(v, dict):
            if "gyr" in v and "acc" in v:
                out.append((prefix + k, v))
            elif depth < 3:
                out.extend(_sensors(v, prefix + k + "/", depth + 1))
    return out


def read_all(
    path: Path,
    *,
    rate: float | None = None,
    units: dict[str, str] | None = None,
    time_unit: str = "s",
    sensors: Sequence[str] | None = None,
) -> list[Recording]:
    """Every sensor of a ``.mat`` file (see the module docs)."""
    top = _load(path)
    if "imu_gyr" in top:
        from imuflow.io import broad

        return broad.read_all(path)
    if "imu" in top and "ts" in top and not _sensors(top):
        return [_pyshoe(path, top, units)]
    found = _sensors(top)
    if not found and "gyr" in top and "acc" in top:
        found = [(path.stem, top)]
    if not found:
        raise FileFormatError(
            f"{str(path)!r} holds no sensor: expected structs with fields gyr and acc, or top-level "
            f"gyr and acc; its variables are {sorted(top)}."
        )
    if sensors is not None:
        names = [n for n, _ in found]
        unknown = [s for s in sensors if s not in names]
        if unknown:
            raise FileFormatError(f"Expected `sensors` to be among {names}, got {unknown}.")
        found = [(n, s) for n, s in found if n in sensors]
    out = []
    for name, s in found:
        where = f"{path}: {name}"
        fields = {k: _rows(s[k], 4 if k == "quat" else 3, f"{where}.{k}") for k in _FIELDS if k in s}
        t = _vector(s, _TIME) or _vector(top, _TIME)
        r = rate if rate is not None else (_scalar(s, _RATE) or _scalar(top, _RATE))
        if t is None and r is None:
            raise FileFormatError(
                f"{where}: no time vector ({'/'.join(_TIME)}) and no rate; pass `rate` (Hz)."
            )
        declared = {**{k: v for k, v in _common.SI.items() if k in fields}, **(units or {})}
        out.append(
            _common.build(
                path,
                "mat",
                name=name,
                fields=fields,
                units={k: declared[k] for k in ("gyr", "acc", "mag") if k in fields},
                columns={k: [f"{name}.{k}"] for k in fields},
                timestamps=None if t is None else t[1],
                time_unit=time_unit,
                time_column="t" if t is None else t[0],
                rate=None if t is not None else r,
                meta={"quat_source": "file"} if "quat" in fields else None,
            )
        )
    return out


def _pyshoe(path: Path, top: dict[str, Any], units: dict[str, str] | None) -> Recording:
    """PyShoe's layout (Wagstaff et al. 2020, the University of Toronto foot-mounted inertial
    navigation dataset): ``imu`` (N, 6) specific force (m/s²) then angular rate (rad/s), ``ts``
    (N,) seconds, and ``gt`` (N, 3) the VICON foot position, m, in a mirrored frame: its y is
    negated here, so ``pos`` is in a right-handed z-up frame (the IMU's own z points down)."""
    where = f"{path}: imu"
    imu = _rows(top["imu"], 6, where)
    fields: dict[str, Any] = {"acc": imu[:, :3], "gyr": imu[:, 3:]}
    if "gt" in top:
        fields["pos"] = _rows(top["gt"], 3, f"{path}: gt") * np.array([1.0, -1.0, 1.0])
    declared = {"gyr": "rad/s", "acc": "m/s^2", **(units or {})}
    return _common.build(
        path,
        "mat",
        name=path.stem,
        fields=fields,
        units={k: declared[k] for k in ("gyr", "acc")},
        columns={"acc": ["imu[:, 0:3]"], "gyr": ["imu[:, 3:6]"], "pos": ["gt (y negated)"]},
        timestamps=_common.numbers(top["ts"], f"{path}: ts").reshape(-1),
        time_column="ts",
        meta={"layout": "pyshoe"},
    )


def _format() -> Any:
    from imuflow.io import Format

    return Format("mat", (".mat",), _sniff, read_all, None, doc="MATLAB .mat, one struct per sensor")


FORMAT = _format()
