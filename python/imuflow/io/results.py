"""Result files: what ``imuflow run`` and ``imuflow batch`` write, as CSV, Parquet or HDF5.

A :class:`ResultFile` is one processed recording: the time base, optionally the input signals
(so a file is self-contained and reads back to the :class:`~imuflow.recording.Recording`), the
filter's orientation and diagnostics (:class:`~imuflow.filters.FilterResult`), positions
(:func:`imuflow.position.track`) and joint angles (:mod:`imuflow.kinematics`) when present, the
filter's settings and the library version.

Orientation is written as quaternions ``q_w, q_x, q_y, q_z`` (scalar first, sensor → global,
seed eq. 11), as the rotation matrix ``r11 … r33`` (row major, seed eq. 7) or as Euler angles in
any of scipy's sequences (seed eq. 9, ``euler1_Z, euler2_Y, euler3_X`` for ``"ZYX"``), in radians
or degrees. Quaternions read back bit for bit; matrices and Euler angles read back to the same
rotation (to rounding, and up to the quaternion's sign, which is not in them).

The three containers hold the same columns and the same JSON header (format, version, time base,
orientation representation, columns, settings, metadata):

* CSV: a first line ``# imuflow.result/1 {json}``, then a header row and one row per sample;
  floats in their shortest round-trip form (written by the core, Ryu), so a CSV file is
  lossless too;
* Parquet (pyarrow): one column per name, the header in the schema metadata (``imuflow``);
* HDF5 (h5py): one dataset per block (``gyr`` ``(N, 3)``, ``orientation``, ``bias`` …) with its
  column names in the attribute ``columns``, the header in the root attribute ``imuflow``.

Every writer also streams: :func:`open_writer` appends chunks (used by :mod:`imuflow.batch` for
files larger than memory); a file written in chunks equals one written at once.

>>> import tempfile, os
>>> import numpy as np
>>> import imuflow
>>> from imuflow.recording import Recording
>>> rec = Recording(gyr=np.zeros((300, 3)), acc=np.tile([0.0, 0.0, 9.81], (300, 1)), rate=100.0, name="rest")
>>> f = imuflow.ComplementaryFilter()
>>> out = ResultFile.of(rec, f.run(rec), filter=f)
>>> path = os.path.join(tempfile.mkdtemp(), "rest.csv")
>>> write_result(path, out)
>>> read_result(path) == out
True
>>> bool(read_result(path).result.rest[-1])  # the diagnostics came back too (rest after 1.5 s)
True
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imuflow._arrays import F64
from imuflow.errors import FileFormatError, ImuflowError
from imuflow.recording import Recording, _same

__all__ = [
    "ORIENTATIONS",
    "ResultFile",
    "ResultWriter",
    "open_writer",
    "read_result",
    "write_result",
]

MAGIC = "imuflow.result/1"
#: Orientation representations a result file can hold.
ORIENTATIONS = ("quat", "matrix", "euler")
#: Flag columns of a filter result, in the order of their bits (imuflow.filters).
_FLAGS = ("rest", "acc_rejected", "mag_rejected", "gyr_missing")
_XYZ = ("x", "y", "z")


def _version() -> str:
    import imuflow

    return str(imuflow.__version__)


@dataclass(eq=False)
class ResultFile:
    """One processed recording, as a result file holds it.

    Attributes
    ----------
    time : (N,) float64
        Sample times, s (from 0 on a regular grid).
    rate : float or None
        Sampling rate, Hz, for a regular grid; ``None`` for timestamps.
    name : str
        The recording's name.
    recording : Recording or None
        The input signals (and reference, if any); ``None`` when written without them.
    result : FilterResult or None
        Orientation and diagnostics (bias, rest and rejection flags, gaps).
    pos, vel : (N, 3) float64 or None
        Position (m) and velocity (m/s), global frame (:func:`imuflow.position.track`).
    zupt : (N,) bool or None
        Zero-velocity samples used.
    joints : dict of str to JointAngles
        Joint angles (:func:`imuflow.kinematics.joint_angles`), e.g. ``"right_elbow"``.
    points : dict of str to (N, 3) float64
        Named positions, m, e.g. the elbow, wrist and hand of
        :func:`imuflow.kinematics.arm_kinematics` (``"wrist"``, ``"wrist_trunk"``, ...).
    settings : dict
        How the result was made: ``{"filter": name, "frame": ..., "settings": {...}}``.
    meta : dict
        Anything else (JSON values and arrays), e.g. the source file.
    version : str
        The imuflow version that wrote it.
    """

    time: F64
    rate: float | None = None
    name: str = ""
    recording: Recording | None = None
    result: Any = None
    pos: F64 | None = None
    vel: F64 | None = None
    zupt: NDArray[np.bool_] | None = None
    joints: dict[str, Any] = field(default_factory=dict)
    points: dict[str, F64] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    version: str = field(default_factory=_version)

    def __post_init__(self) -> None:
        self.time = np.ascontiguousarray(self.time, dtype=np.float64).reshape(-1)
        n = len(self.time)
        for name in ("pos", "vel"):
            v = getattr(self, name)
            if v is not None:
                v = np.ascontiguousarray(v, dtype=np.float64)
                if v.shape != (n, 3):
                    raise FileFormatError(f"Expected `{name}` to have shape ({n}, 3), got {v.shape}.")
                setattr(self, name, v)
        if self.zupt is not None:
            self.zupt = np.asarray(self.zupt, dtype=bool).reshape(-1)
        for what, obj in (("recording", self.recording), ("result", self.result)):
            if obj is not None and len(obj) != n:
                raise FileFormatError(f"Expected `{what}` to have {n} samples like `time`, got {len(obj)}.")
        for key, ja in self.joints.items():
            if len(ja) != n:
                raise FileFormatError(f"Expected joint {key!r} to have {n} samples, got {len(ja)}.")
        for key, v in list(self.points.items()):
            a = np.ascontiguousarray(v, dtype=np.float64)
            if a.shape != (n, 3):
                raise FileFormatError(f"Expected point {key!r} to have shape ({n}, 3), got {a.shape}.")
            self.points[key] = a

    def __len__(self) -> int:
        return len(self.time)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ResultFile):
            return NotImplemented
        return all(_same(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))

    @classmethod
    def of(
        cls,
        recording: Recording,
        result: Any = None,
        *,
        filter: Any = None,
        track: Any = None,
        joints: Any = None,
        signals: bool = True,
        meta: dict[str, Any] | None = None,
    ) -> ResultFile:
        """The result file of ``recording`` processed by ``filter`` into ``result``.

        ``track``: a :class:`imuflow.position.TrackResult` (its ``pos``, ``vel``, ``zupt``);
        ``joints``: a list of :class:`imuflow.kinematics.JointAngles` (keys ``side_joint``) or an
        :class:`imuflow.kinematics.ArmKinematics` (its joint angles, and its positions as
        ``points``); ``signals=False`` leaves the input out.
        """
        if not isinstance(recording, Recording):
            raise FileFormatError(f"Expected `recording` to be a Recording, got {type(recording).__name__}.")
        ja: dict[str, Any] = {}
        points: dict[str, F64] = {}
        if joints is not None and hasattr(joints, "positions"):
            pos = joints.positions
            points = {f.name: getattr(pos, f.name) for f in fields(pos)}
        if joints is not None:
            items = (
                [j for j in (joints.shoulder, joints.elbow, joints.wrist) if j is not None]
                if hasattr(joints, "shoulder")
                else list(joints)
            )
            ja = {f"{j.side}_{j.joint}": j for j in items}
        return cls(
            time=recording.time,
            rate=recording.rate,
            name=recording.name,
            recording=recording if signals else None,
            result=result,
            pos=None if track is None else track.pos,
            vel=None if track is None else track.vel,
            zupt=None if track is None else track.zupt,
            joints=ja,
            points=points,
            settings={} if filter is None else describe(filter),
            meta=dict(meta or {}),
        )


def describe(filter: Any) -> dict[str, Any]:
    """A filter's registry name, frame and settings as JSON values (a result's ``settings``)."""
    out: dict[str, Any] = {"filter": filter.name, "frame": filter.frame, "settings": dict(filter.settings)}
    if hasattr(filter, "detector"):
        d = filter.detector
        out["detector"] = {"filter": d.name, "settings": dict(d.settings)}
    return out


# ----- JSON values with arrays ---------------------------------------------------------------
def _to_json(x: Any, where: str) -> Any:
    if dataclasses.is_dataclass(x) and not isinstance(x, type) and type(x).__module__.startswith("imuflow."):
        kind = f"{type(x).__module__}:{type(x).__qualname__}"
        values = {f.name: _to_json(getattr(x, f.name), f"{where}.{f.name}") for f in fields(x)}
        return {"__dataclass__": kind, "fields": values}
    if isinstance(x, np.ndarray):
        if x.dtype.kind not in "biuf":
            raise FileFormatError(f"Expected `{where}` to hold numeric arrays, got dtype {x.dtype}.")
        return {"__ndarray__": x.tolist(), "dtype": str(x.dtype), "shape": list(x.shape)}
    if isinstance(x, dict):
        return {str(k): _to_json(v, f"{where}[{k!r}]") for k, v in x.items()}
    if isinstance(x, tuple):
        return {"__tuple__": [_to_json(v, where) for v in x]}
    if isinstance(x, list):
        return [_to_json(v, where) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return {"__float__": repr(x)}
    if x is None or isinstance(x, (bool, int, float, str)):
        return x
    raise FileFormatError(
        f"Expected `{where}` to hold JSON values or arrays, got a {type(x).__name__}; drop or convert it."
    )


def _from_json(x: Any) -> Any:
    if isinstance(x, dict):
        if "__dataclass__" in x:  # one of imuflow's own value classes (e.g. simulate.MagneticField)
            module, _, name = str(x["__dataclass__"]).partition(":")
            values = {k: _from_json(v) for k, v in x.get("fields", {}).items()}
            if module.startswith("imuflow."):
                import importlib

                with contextlib.suppress(ImportError, AttributeError, TypeError, ValueError):
                    return getattr(importlib.import_module(module), name)(**values)
            return values
        if "__tuple__" in x:
            return tuple(_from_json(v) for v in x["__tuple__"])
        if "__ndarray__" in x:
            return np.array(x["__ndarray__"], dtype=x["dtype"]).reshape(x["shape"])
        if "__float__" in x:
            return float(x["__float__"])
        return {k: _from_json(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_from_json(v) for v in x]
    return x


# ----- columns ----------------------------------------------------------------------------------
@dataclass
class _Block:
    """A named group of columns: ``data`` is ``(N, k)`` (float64 or bool)."""

    name: str
    columns: list[str]
    data: NDArray[Any]


def _orientation_columns(orientation: str, seq: str) -> list[str]:
    if orientation == "quat":
        return ["q_w", "q_x", "q_y", "q_z"]
    if orientation == "matrix":
        return [f"r{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]
    return [f"euler{i + 1}_{a.upper()}" for i, a in enumerate(seq)]


def _check_orientation(orientation: str, seq: str) -> None:
    if orientation not in ORIENTATIONS:
        raise FileFormatError(
            f"Expected `orientation` to be one of {list(ORIENTATIONS)}, got {orientation!r}."
        )
    if orientation == "euler":
        from imuflow.rotation import to_euler

        to_euler(np.array([1.0, 0.0, 0.0, 0.0]), seq, suppress_warnings=True)  # SequenceError for a bad `seq`


def _blocks(rf: ResultFile, orientation: str, seq: str, degrees: bool, start: int = 0) -> list[_Block]:
    n = len(rf)
    time = rf.time if rf.rate is None else (start + np.arange(n)) / rf.rate
    out = [_Block("time", ["time"], time.reshape(n, 1))]
    rec = rf.recording
    if rec is not None:
        for a, prefix in (("gyr", "gyr"), ("acc", "acc"), ("mag", "mag"), ("pos", "ref_pos")):
            v = getattr(rec, a)
            if v is not None:
                out.append(_Block(prefix if a != "pos" else "ref_pos", [f"{prefix}_{c}" for c in _XYZ], v))
        if rec.quat is not None:
            out.append(_Block("ref_quat", ["ref_q_w", "ref_q_x", "ref_q_y", "ref_q_z"], rec.quat))
        if rec.valid is not None:
            out.append(_Block("valid", ["valid"], rec.valid.reshape(n, 1)))
    res = rf.result
    if res is not None:
        if orientation == "quat":
            o = res.quat
        elif orientation == "matrix":
            o = res.matrix().reshape(n, 9)
        else:
            o = res.euler(seq, degrees=degrees)
        out.append(_Block("orientation", _orientation_columns(orientation, seq), o))
        out.append(_Block("bias", [f"bias_{c}" for c in _XYZ], res.bias))
        flags = np.stack([getattr(res, f) for f in _FLAGS] + [res.gap], axis=1)
        out.append(_Block("flags", [*_FLAGS, "gap"], flags))
    if rf.pos is not None:
        out.append(_Block("pos", [f"pos_{c}" for c in _XYZ], rf.pos))
    if rf.vel is not None:
        out.append(_Block("vel", [f"vel_{c}" for c in _XYZ], rf.vel))
    if rf.zupt is not None:
        out.append(_Block("zupt", ["zupt"], rf.zupt.reshape(n, 1)))
    for key, ja in rf.joints.items():
        cols = [f"{key}.{a}" for a in ja.names] + [f"{key}.gimbal", f"{key}.missing"]
        angles = np.degrees(ja.angles) if degrees else ja.angles
        data = np.concatenate([angles, ja.gimbal.reshape(n, 1), ja.missing.reshape(n, 1)], axis=1)
        out.append(_Block(f"joint.{key}", cols, data))
    for key, v in rf.points.items():
        out.append(_Block(f"point.{key}", [f"{key}_{c}" for c in _XYZ], v))
    return out


def _header(
    rf: ResultFile, blocks: list[_Block], orientation: str, seq: str, degrees: bool
) -> dict[str, Any]:
    rec, res = rf.recording, rf.result
    return {
        "format": MAGIC,
        "version": rf.version,
        "name": rf.name,
        "rate": rf.rate,
        "frame": None if res is None else res.frame,
        "orientation": orientation,
        "seq": seq if orientation == "euler" else None,
        "degrees": bool(degrees),
        "units": {
            "time": "s",
            "gyr": "rad/s",
            "acc": "m/s^2",
            "orientation": "deg" if degrees and orientation == "euler" else "rad",
            "bias": "rad/s",
            "pos": "m",
            "vel": "m/s",
            "joints": "deg" if degrees else "rad",
        },
        "blocks": [[b.name, b.columns, "bool" if b.data.dtype == bool else "float64"] for b in blocks],
        "joints": {k: {"joint": j.joint, "side": j.side} for k, j in rf.joints.items()},
        "points": list(rf.points),
        "recording": None
        if rec is None
        else {"name": rec.name, "meta": _to_json(rec.meta, "recording.meta")},
        "settings": _to_json(rf.settings, "settings"),
        "meta": _to_json(rf.meta, "meta"),
    }


def _decode(head: dict[str, Any], data: dict[str, NDArray[Any]]) -> ResultFile:
    """A :class:`ResultFile` from a header and its blocks (name → ``(N, k)`` array)."""
    if head.get("format") != MAGIC:
        raise FileFormatError(f"Not an imuflow result file (format {head.get('format')!r}).")
    from imuflow.filters import FilterResult

    rate = head.get("rate")
    time = data["time"].reshape(-1).astype(np.float64)
    n = len(time)
    rec = None
    if head.get("recording") is not None and "gyr" in data:
        r = head["recording"]
        rec = Recording(
            gyr=data["gyr"],
            acc=data["acc"],
            mag=data.get("mag"),
            rate=rate,
            timestamps=None if rate is not None else time,
            quat=data.get("ref_quat"),
            pos=data.get("ref_pos"),
            valid=None if "valid" not in data else data["valid"].reshape(n).astype(bool),
            name=r.get("name", ""),
            meta=_from_json(r.get("meta", {})),
        )
    res = None
    if "orientation" in data:
        o, kind = data["orientation"], head["orientation"]
        from imuflow import rotation

        if kind == "quat":
            quat = np.ascontiguousarray(o, dtype=np.float64)
        elif kind == "matrix":
            quat = rotation.from_matrix(o.reshape(n, 3, 3))
        else:
            quat = rotation.from_euler(head["seq"], o, degrees=head["degrees"])
        f = data["flags"].astype(bool)
        bits = sum((f[:, i].astype(np.uint8) << i) for i in range(len(_FLAGS)))
        res = FilterResult(
            quat=quat.reshape(n, 4),
            bias=np.ascontiguousarray(data["bias"], dtype=np.float64),
            flags=np.asarray(bits, dtype=np.uint8).reshape(n),
            gap=f[:, len(_FLAGS)].copy(),
            frame=head.get("frame") or "ENU",
        )
    joints: dict[str, Any] = {}
    if head.get("joints"):
        from imuflow.kinematics import JointAngles

        for key, info in head["joints"].items():
            b = data[f"joint.{key}"]
            angles = np.ascontiguousarray(b[:, :3], dtype=np.float64)
            joints[key] = JointAngles(
                joint=info["joint"],
                side=info["side"],
                angles=np.radians(angles) if head["degrees"] else angles,
                gimbal=b[:, 3].astype(bool),
                missing=b[:, 4].astype(bool),
            )
    return ResultFile(
        time=time,
        rate=rate,
        name=head.get("name", ""),
        recording=rec,
        result=res,
        pos=None if "pos" not in data else np.ascontiguousarray(data["pos"], dtype=np.float64),
        vel=None if "vel" not in data else np.ascontiguousarray(data["vel"], dtype=np.float64),
        zupt=None if "zupt" not in data else data["zupt"].reshape(n).astype(bool),
        joints=joints,
        points={k: data[f"point.{k}"] for k in head.get("points", [])},
        settings=_from_json(head.get("settings", {})),
        meta=_from_json(head.get("meta", {})),
        version=head.get("version", ""),
    )


def _split(head: dict[str, Any], table: NDArray[Any] | dict[str, NDArray[Any]]) -> dict[str, NDArray[Any]]:
    """Blocks from columns: a 2D float table in the header's column order, or columns by name."""
    out: dict[str, NDArray[Any]] = {}
    i = 0
    for name, cols, kind in head["blocks"]:
        if isinstance(table, dict):
            try:
                b = np.stack([np.asarray(table[c]) for c in cols], axis=1)
            except KeyError as e:
                raise FileFormatError(f"The result file lacks the column {e.args[0]!r}.") from None
        else:
            b = table[:, i : i + len(cols)]
        i += len(cols)
        out[name] = b.astype(bool) if kind == "bool" else np.ascontiguousarray(b, dtype=np.float64)
    return out


# ----- writers ---------------------------------------------------------------------------------------
class ResultWriter:
    """Writes a result file in chunks: :meth:`append` each chunk (a :class:`ResultFile` of the
    next samples, same columns), then :meth:`close`. Used as a context manager; on an error
    inside the ``with`` block the partial file is removed. ``append(rf, last=True)`` says that
    no chunk follows: an HDF5 file written in one such append gets contiguous datasets (no
    chunk index to build), the same values as a chunked one."""

    def __init__(
        self, path: Path, kind: str, orientation: str = "quat", seq: str = "ZYX", degrees: bool = False
    ):
        _check_orientation(orientation, seq)
        self.path, self.kind = Path(path), kind
        self.orientation, self.seq, self.degrees = orientation, seq, bool(degrees)
        self.rows = 0
        self._sink: Any = None
        self._columns: list[list[str]] | None = None
        self._last = False

    def append(self, rf: ResultFile, *, last: bool = False) -> None:
        if self._last:
            raise FileFormatError(f"{str(self.path)!r} was given its last chunk; nothing can follow it.")
        blocks = _blocks(rf, self.orientation, self.seq, self.degrees, start=self.rows)
        _ensure_space(self.path, len(rf) * sum(len(b.columns) for b in blocks) * _BYTES[self.kind])
        if self._sink is None:
            head = _header(rf, blocks, self.orientation, self.seq, self.degrees)
            self._sink = _SINKS[self.kind](self.path, head, blocks)
            self._columns = [b.columns for b in blocks]
        elif [b.columns for b in blocks] != self._columns:
            raise FileFormatError(
                f"Expected every chunk written to {str(self.path)!r} to have the same columns."
            )
        self._sink.write(blocks, last=bool(last))
        self.rows += len(rf)
        self._last = bool(last)

    def close(self) -> None:
        if self._sink is None:
            raise FileFormatError(f"Nothing was written to {str(self.path)!r}.")
        self._sink.close()

    def __enter__(self) -> ResultWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
            return
        if self._sink is not None:
            try:
                self._sink.close()
            finally:
                self.path.unlink(missing_ok=True)


#: Bytes a value takes at most in each container (CSV: a 17-digit double and its comma).
_BYTES = {"csv": 26, "parquet": 9, "hdf5": 8}
#: Room left on the device beyond an estimate of what a write needs.
_SPARE = 1 << 20


def _ensure_space(path: Path, nbytes: int) -> None:
    """Refuses a write that cannot fit on the device, before it starts: a full file system
    otherwise fails mid-file (and h5py can crash the process while it unwinds)."""
    try:
        st = os.statvfs(path.parent)
    except (OSError, AttributeError):  # no statvfs (Windows) or no folder: the write will say
        return
    if st.f_flag & getattr(os, "ST_RDONLY", 1):
        raise FileFormatError(f"Cannot write {str(path)!r}: its file system is read-only.")
    free = st.f_bavail * st.f_frsize
    if nbytes + _SPARE > free:
        raise FileFormatError(
            f"Not enough space to write {str(path)!r}: about {(nbytes + _SPARE) / 1e6:.1f} MB needed, "
            f"{free / 1e6:.1f} MB free on its device."
        )


def _floats(b: _Block) -> NDArray[np.float64]:
    return b.data.astype(np.float64) if b.data.dtype == bool else b.data


class _CsvSink:
    def __init__(self, path: Path, head: dict[str, Any], blocks: list[_Block]) -> None:
        self.fh = open(path, "wb")  # closed in close()
        self.fh.write(f"# {MAGIC} {json.dumps(head, allow_nan=False)}\n".encode())
        self.fh.write((",".join(c for b in blocks for c in b.columns) + "\n").encode())

    def write(self, blocks: list[_Block], last: bool) -> None:
        from imuflow import _core

        # The core writes each double in its shortest round-trip text (Żmij), so a CSV file is
        # lossless; the GIL is released while it formats, and its buffer is written as it is.
        table = np.concatenate([_floats(b) for b in blocks], axis=1)
        self.fh.write(_core.io_csv_rows(np.ascontiguousarray(table)).data)

    def close(self) -> None:
        self.fh.close()


class _ParquetSink:
    def __init__(self, path: Path, head: dict[str, Any], blocks: list[_Block]) -> None:
        pa, pq = _pyarrow()
        self.pa = pa
        schema = pa.schema(
            [(c, pa.bool_() if b.data.dtype == bool else pa.float64()) for b in blocks for c in b.columns],
            metadata={b"imuflow": json.dumps(head, allow_nan=False).encode()},
        )
        self.schema = schema
        # Dictionary encoding of sensor floats (nearly all distinct) costs ~6x the write time.
        self.writer = pq.ParquetWriter(str(path), schema, use_dictionary=False)

    def write(self, blocks: list[_Block], last: bool) -> None:
        arrays = [
            self.pa.array(np.ascontiguousarray(b.data[:, i])) for b in blocks for i in range(len(b.columns))
        ]
        # Bounded row groups: a reader streams a long file group by group (one group is read whole).
        table = self.pa.Table.from_arrays(arrays, schema=self.schema)
        self.writer.write_table(table, row_group_size=_PARQUET_GROUP)

    def close(self) -> None:
        self.writer.close()


#: Rows per Parquet row group (a few MB): what a streamed read holds at once.
_PARQUET_GROUP = 1 << 16
#: Rows per HDF5 chunk: appends of any size, a few hundred kB per chunk.
_H5_CHUNK = 8192


class _Hdf5Sink:
    """A whole file in one append (``last``) is written as contiguous datasets: HDF5 then builds
    no chunk index (docs/batch.md). Otherwise whole chunks are written as raw bytes
    (``write_direct_chunk``): h5py's selection machinery costs about as much as the rest of a
    batch job (docs/io_write.md). Rows short of a chunk wait in ``tail`` for the next append;
    ``close`` writes the last, zero-padded chunk."""

    def __init__(self, path: Path, head: dict[str, Any], blocks: list[_Block]) -> None:
        h5py = _h5py()
        self.f = h5py.File(path, "w")
        self.f.attrs["imuflow"] = json.dumps(head, allow_nan=False)
        self.tail: dict[str, NDArray[Any]] = {}

    def _create(self, b: _Block, data: NDArray[Any] | None) -> Any:
        k = len(b.columns)
        if data is not None:
            d = self.f.create_dataset(b.name, data=data)
        else:
            # h5py's guessed chunks for an empty, growing dataset are tiny (~4× slower writes)
            d = self.f.create_dataset(
                b.name, shape=(0, k), maxshape=(None, k), dtype=b.data.dtype, chunks=(_H5_CHUNK, k)
            )
            self.tail[b.name] = np.empty((0, k), dtype=b.data.dtype)
        d.attrs["columns"] = b.columns
        return d

    def write(self, blocks: list[_Block], last: bool) -> None:
        whole = last and not self.f.keys()
        for b in blocks:
            if whole:
                self._create(b, np.ascontiguousarray(b.data))
                continue
            if b.name not in self.f:
                self._create(b, None)
            d = self.f[b.name]
            d.resize(d.shape[0] + len(b.data), axis=0)
            rows = np.concatenate([self.tail[b.name], b.data]) if len(self.tail[b.name]) else b.data
            rows = np.ascontiguousarray(rows, dtype=d.dtype)
            first = d.shape[0] - len(rows)  # where `rows` start in the dataset: a chunk boundary
            full = len(rows) // _H5_CHUNK * _H5_CHUNK
            for s in range(0, full, _H5_CHUNK):
                d.id.write_direct_chunk((first + s, 0), rows[s : s + _H5_CHUNK])
            self.tail[b.name] = rows[full:].copy()

    def close(self) -> None:
        try:
            for name, rows in self.tail.items():
                if len(rows):
                    d = self.f[name]
                    chunk = np.zeros((_H5_CHUNK, rows.shape[1]), dtype=d.dtype)
                    chunk[: len(rows)] = rows
                    d.id.write_direct_chunk((d.shape[0] - len(rows), 0), chunk)
        finally:
            self.f.close()


_SINKS: dict[str, Any] = {"csv": _CsvSink, "parquet": _ParquetSink, "hdf5": _Hdf5Sink}
_KINDS = {"result-csv": "csv", "result-parquet": "parquet", "result-hdf5": "hdf5"}


def _pyarrow() -> tuple[Any, Any]:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise FileFormatError("Parquet files need pyarrow: pip install 'imuflow[parquet]'.") from None
    return pa, pq


def _h5py() -> Any:
    try:
        import h5py
    except ImportError:
        raise FileFormatError("HDF5 files need h5py: pip install 'imuflow[hdf5]'.") from None
    return h5py


def _kind(path: Path, format: str | None) -> str:
    if format is not None:
        if format not in _KINDS:
            raise FileFormatError(f"Expected `format` to be one of {sorted(_KINDS)}, got {format!r}.")
        return _KINDS[format]
    for name, f in _formats().items():
        if path.suffix.lower() in f.suffixes:
            return _KINDS[name]
    raise FileFormatError(
        f"Cannot tell the result format of {str(path)!r} from its suffix; pass `format`, one of "
        f"{sorted(_KINDS)}."
    )


def open_writer(
    path: str | os.PathLike[str],
    *,
    format: str | None = None,
    orientation: str = "quat",
    seq: str = "ZYX",
    degrees: bool = False,
) -> ResultWriter:
    """A :class:`ResultWriter` for ``path`` (format from the suffix: ``.csv``, ``.parquet``,
    ``.h5``/``.hdf5``, or ``format="result-csv"`` …); options as for :func:`write_result`."""
    p = Path(os.fspath(path))
    return ResultWriter(p, _kind(p, format), orientation, seq, degrees)


def _as_result_file(obj: Any, recording: Recording | None, filter: Any) -> ResultFile:
    from imuflow.filters import FilterResult

    if isinstance(obj, ResultFile):
        return obj
    if isinstance(obj, Recording):
        return ResultFile.of(obj, filter=filter)
    if isinstance(obj, FilterResult):
        if recording is None:
            raise FileFormatError("Writing a FilterResult needs the `recording` it came from.")
        return ResultFile.of(recording, obj, filter=filter)
    raise FileFormatError(
        f"Expected `obj` to be a ResultFile, a Recording or a FilterResult, got {type(obj).__name__}."
    )


def write_result(
    path: str | os.PathLike[str],
    obj: Any,
    *,
    format: str | None = None,
    orientation: str = "quat",
    seq: str = "ZYX",
    degrees: bool = False,
    recording: Recording | None = None,
    filter: Any = None,
) -> None:
    """Writes a result (a :class:`ResultFile`; a :class:`~imuflow.filters.FilterResult` with
    its ``recording`` and ``filter``; or a bare :class:`~imuflow.recording.Recording`) to ``path``.

    ``orientation``: ``"quat"``, ``"matrix"`` or ``"euler"`` (in sequence ``seq``, scipy's
    names; ``degrees`` for Euler and joint angles). See the module docs for the layout.
    """
    rf = _as_result_file(obj, recording, filter)
    with open_writer(path, format=format, orientation=orientation, seq=seq, degrees=degrees) as w:
        w.append(rf, last=True)


# ----- readers ------------------------------------------------------------------------------------
def _csv_head(path: Path) -> dict[str, Any]:
    # Bytes that are no UTF-8 (a binary file) fail the magic check below, naming the file.
    with open(path, encoding="utf-8", errors="replace") as fh:
        first = fh.readline()
    prefix = f"# {MAGIC} "
    if not first.startswith(prefix):
        raise FileFormatError(
            f"{str(path)!r} is not an imuflow result CSV (no '{prefix.strip()}' first line)."
        )
    try:
        head: dict[str, Any] = json.loads(first[len(prefix) :])
    except json.JSONDecodeError as e:
        raise FileFormatError(f"Cannot read the header of {str(path)!r}: {e}") from None
    return head


def _csv_rows(path: Path, head: dict[str, Any], size: int | None) -> Iterator[NDArray[np.float64]]:
    ncol = sum(len(c) for _, c, _ in head["blocks"])
    with open(path, encoding="utf-8") as fh:
        fh.readline()
        names = fh.readline().rstrip("\n").split(",")
        if len(names) != ncol:
            raise FileFormatError(f"Expected {ncol} columns in {str(path)!r}, got {len(names)}.")
        while True:
            lines = fh.readlines() if size is None else [ln for _, ln in zip(range(size), fh, strict=False)]
            if not lines:
                return
            try:
                t = np.loadtxt(lines, delimiter=",", dtype=np.float64, ndmin=2)
            except ValueError as e:
                raise FileFormatError(f"Cannot read the rows of {str(path)!r}: {e}") from None
            if t.shape[1] != ncol:
                raise FileFormatError(f"Expected {ncol} columns in {str(path)!r}, got {t.shape[1]}.")
            yield t
            if size is None:
                return


def _parquet_head(path: Path) -> tuple[dict[str, Any], Any]:
    _, pq = _pyarrow()
    try:
        pf = pq.ParquetFile(str(path))
        raw = (pf.schema_arrow.metadata or {}).get(b"imuflow")
    except Exception as e:  # pyarrow raises its own error types for a file that is not Parquet
        raise FileFormatError(f"Cannot read {str(path)!r} as Parquet: {e}") from None
    if raw is None:
        raise FileFormatError(f"{str(path)!r} is not an imuflow result (no 'imuflow' schema metadata).")
    return json.loads(raw), pf


def _hdf5_head(f: Any, path: Path) -> dict[str, Any]:
    raw = f.attrs.get("imuflow")
    if raw is None:
        raise FileFormatError(f"{str(path)!r} is not an imuflow result (no 'imuflow' attribute).")
    return json.loads(raw)  # type: ignore[no-any-return]


def _chunks(path: Path, kind: str, size: int | None) -> Iterator[ResultFile]:
    """The file as consecutive :class:`ResultFile` chunks of ``size`` samples (all: None)."""
    if kind == "csv":
        head = _csv_head(path)
        at = 0
        for t in _csv_rows(path, head, size):
            yield _checked(path, head, _split(head, t), at)
            at += len(t)
    elif kind == "parquet":
        head, pf = _parquet_head(path)
        if size is None:
            yield _checked(path, head, _split(head, _columns(pf.read())), 0)
        else:
            at = 0
            for batch in pf.iter_batches(batch_size=size):
                yield _checked(path, head, _split(head, _columns(batch)), at)
                at += batch.num_rows
    else:
        h5py = _h5py()
        try:
            f = h5py.File(path, "r")
        except OSError as e:
            raise FileFormatError(f"Cannot read {str(path)!r} as HDF5: {e}") from None
        with f:
            head = _hdf5_head(f, path)
            n = f["time"].shape[0]
            step = n if size is None else size
            for i in range(0, max(n, 1), max(step, 1)):
                blocks = {name: f[name][i : i + step] for name, _, _ in head["blocks"]}
                yield _checked(path, head, blocks, i)


def _checked(path: Path, head: dict[str, Any], data: dict[str, NDArray[Any]], first_row: int) -> ResultFile:
    """:func:`_decode` of the rows from ``first_row`` on of the file at ``path``: an infinity in
    a float block, or blocks that do not fit together, is a FileFormatError naming the file."""
    from imuflow.io import _common

    names = {name: [str(c) for c in cols] for name, cols, kind in head.get("blocks", []) if kind != "bool"}
    for name, cols in names.items():
        b = data.get(name)
        if b is not None and b.dtype.kind == "f":
            _common.refuse_infinite(str(path), name, b, cols, first_row)
    try:
        return _decode(head, data)
    except (ImuflowError, KeyError, ValueError, TypeError) as e:
        text = str(e) if not isinstance(e, KeyError) else f"the block {e.args[0]!r} is missing"
        raise FileFormatError(text if str(path) in text else f"{str(path)!r}: {text}") from None


def _columns(table: Any) -> dict[str, NDArray[Any]]:
    return {name: table.column(name).to_numpy(zero_copy_only=False) for name in table.schema.names}


def read_result(path: str | os.PathLike[str], *, format: str | None = None) -> ResultFile:
    """The :class:`ResultFile` in ``path`` (a CSV, Parquet or HDF5 file imuflow wrote)."""
    p = Path(os.fspath(path))
    if not p.is_file():
        raise FileFormatError(f"Expected `path` to be an existing file, got {str(p)!r}.")
    kind = _kind(p, format) if format is not None else _sniffed_kind(p)
    chunks = list(_chunks(p, kind, None))
    return chunks[0] if chunks else _decode({"format": None}, {})


def _sniffed_kind(p: Path) -> str:
    for kind in _KINDS.values():
        if _SNIFF[kind](p):
            return kind
    return _kind(p, None)


def concat(parts: Sequence[ResultFile]) -> ResultFile:
    """Consecutive chunks of one result file as one (the inverse of reading it in chunks)."""
    if len(parts) == 1:
        return parts[0]
    first = parts[0]

    def cat(xs: list[Any]) -> Any:
        return None if xs[0] is None else np.concatenate(xs)

    rec = None
    if first.recording is not None:
        rs = [p.recording for p in parts]
        rec = Recording(
            **{
                a: cat([getattr(r, a) for r in rs])
                for a in ("gyr", "acc", "mag", "timestamps", "quat", "pos", "valid")
            },
            rate=first.recording.rate,
            name=first.recording.name,
            meta=first.recording.meta,
        )
    res = None
    if first.result is not None:
        from imuflow.filters import FilterResult

        res = FilterResult(
            **{a: cat([getattr(p.result, a) for p in parts]) for a in ("quat", "bias", "flags", "gap")},
            frame=first.result.frame,
        )
    joints = {}
    for key, ja in first.joints.items():
        from imuflow.kinematics import JointAngles

        js = [p.joints[key] for p in parts]
        joints[key] = JointAngles(
            ja.joint,
            ja.side,
            *(np.concatenate([getattr(j, a) for j in js]) for a in ("angles", "gimbal", "missing")),
        )
    return ResultFile(
        time=np.concatenate([p.time for p in parts]),
        rate=first.rate,
        name=first.name,
        recording=rec,
        result=res,
        pos=cat([p.pos for p in parts]),
        vel=cat([p.vel for p in parts]),
        zupt=cat([p.zupt for p in parts]),
        joints=joints,
        points={k: np.concatenate([p.points[k] for p in parts]) for k in first.points},
        settings=first.settings,
        meta=first.meta,
        version=first.version,
    )


# ----- the FORMATS entries ------------------------------------------------------------------------------
def _sniff_csv(p: Path) -> bool:
    try:
        with open(p, "rb") as fh:
            return fh.read(len(MAGIC) + 2) == f"# {MAGIC}".encode()
    except OSError:
        return False


def _sniff_parquet(p: Path) -> bool:
    try:
        with open(p, "rb") as fh:
            if fh.read(4) != b"PAR1":
                return False
        _parquet_head(p)
        return True
    except (OSError, ImuflowError):
        return False


def _sniff_hdf5(p: Path) -> bool:
    try:
        with open(p, "rb") as fh:
            if fh.read(8) != b"\x89HDF\r\n\x1a\n":
                return False
        import h5py

        with h5py.File(p, "r") as f:
            return "imuflow" in f.attrs and str(f.attrs["imuflow"]).find(MAGIC) >= 0
    except (OSError, ImportError):
        return False


_SNIFF = {"csv": _sniff_csv, "parquet": _sniff_parquet, "hdf5": _sniff_hdf5}


def _reader(kind: str) -> Any:
    def read_all(path: Path) -> list[Recording]:
        rf = concat(list(_chunks(path, kind, None)))
        if rf.recording is None:
            raise FileFormatError(
                f"The result file {str(path)!r} was written without its input signals; read it with "
                "imuflow.io.read_result."
            )
        return [rf.recording]

    return read_all


def _writer(kind: str) -> Any:
    name = {v: k for k, v in _KINDS.items()}[kind]

    def write(path: Path, obj: Any, **options: Any) -> None:
        write_result(path, obj, format=name, **options)

    return write


def _chunker(kind: str) -> Any:
    def chunks(path: Path, size: int) -> Iterator[Recording]:
        for rf in _chunks(path, kind, size):
            if rf.recording is None:
                raise FileFormatError(f"The result file {str(path)!r} was written without its input signals.")
            yield rf.recording

    return chunks


def _formats() -> dict[str, Any]:
    from imuflow.io import Format

    suffixes = {"csv": (".csv",), "parquet": (".parquet", ".pq"), "hdf5": (".h5", ".hdf5")}
    docs = {
        "csv": "imuflow result/recording CSV (lossless, '# imuflow.result/1' header)",
        "parquet": "imuflow result/recording Parquet (pyarrow)",
        "hdf5": "imuflow result/recording HDF5 (h5py)",
    }
    return {
        name: Format(
            name,
            suffixes[kind],
            _SNIFF[kind],
            _reader(kind),
            _writer(kind),
            doc=docs[kind],
            chunks=_chunker(kind),
            signed=True,
        )
        for name, kind in _KINDS.items()
    }


FORMATS = _formats()
