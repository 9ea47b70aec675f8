"""imuflow's own lossless format: a NumPy ``.npz`` archive of one :class:`Recording`.

Every array field is stored as itself; ``name``, ``rate`` and ``meta`` go in a JSON member, so a
written file reads back to an equal recording (``meta`` holds JSON values, arrays, and imuflow's
own value classes such as :class:`~imuflow.simulate.MagneticField`). Archives are uncompressed by
default: zlib makes them about a third smaller and many times slower to write and read (a batch's
bottleneck); ``write(path, rec, compress=True)`` when disk space matters more.
"""

from __future__ import annotations

import json
import os
import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from imuflow.errors import FileFormatError, ImuflowError
from imuflow.io import _common
from imuflow.io.results import _from_json, _to_json
from imuflow.recording import Recording

_ARRAYS = ("gyr", "acc", "mag", "timestamps", "quat", "pos", "valid")
_MAGIC = "imuflow.recording/1"


def _sniff(path: Path) -> bool:
    try:
        with zipfile.ZipFile(path) as z:
            return "_imuflow.npy" in z.namelist()
    except (OSError, zipfile.BadZipFile):
        return False


def _meta_arrays(meta: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    plain, arrays = {}, {}
    for k, v in meta.items():
        if isinstance(v, np.ndarray):
            arrays[f"meta.{k}"] = v
        else:
            plain[k] = v
    return plain, arrays


def read_all(path: Path) -> list[Recording]:
    try:
        return list(_chunks(path, None))
    except _Streamed:  # a member in Fortran order (not imuflow's writer): numpy reads it whole
        return [_load_whole(path)]


def _load_whole(path: Path) -> Recording:
    try:
        with np.load(path, allow_pickle=False) as z:
            head = json.loads(str(z["_imuflow"]))
            if head.get("format") != _MAGIC:
                raise FileFormatError(f"{str(path)!r} is not an imuflow recording ({head.get('format')!r}).")
            arrays = {k: z[k] for k in _ARRAYS if k in z.files}
            meta = dict(_from_json(head.get("meta", {})))
            meta.update({k[5:]: z[k] for k in z.files if k.startswith("meta.")})
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, json.JSONDecodeError) as e:
        raise FileFormatError(f"Cannot read {str(path)!r} as an imuflow .npz recording: {e}") from None
    return _recording(path, arrays, head, meta)


def _recording(
    path: Path, arrays: dict[str, Any], head: dict[str, Any], meta: dict[str, Any], first_row: int = 0
) -> Recording:
    """The recording of an archive's arrays (rows from ``first_row`` on): a member of text or
    with an infinity is a FileFormatError naming the file, like every other reader's."""
    for k, a in arrays.items():
        if k == "valid":
            continue
        a = _common.numbers(a, f"{path}: member {k!r}")
        if a.ndim in (1, 2):
            _common.refuse_infinite(str(path), k, a, first_row=first_row)
        arrays[k] = a
    try:
        return Recording(**arrays, rate=head.get("rate"), name=head.get("name", ""), meta=meta)
    except ImuflowError as e:
        raise FileFormatError(f"{path}: {e}") from None


def write(path: Path, rec: Recording, *, compress: bool = False) -> None:
    """Writes ``rec``; uncompressed by default (``compress=True``: zlib, ≈ 3× smaller, far slower)."""
    if not isinstance(compress, bool):
        raise FileFormatError(f"Expected `compress` to be a bool, got {compress!r}.")
    if not isinstance(rec, Recording):
        raise FileFormatError(
            f"Expected `obj` to be a Recording for the npz format, got {type(rec).__name__}."
        )
    plain, meta_arrays = _meta_arrays(rec.meta)
    head = json.dumps(
        {"format": _MAGIC, "name": rec.name, "rate": rec.rate, "meta": _to_json(plain, "obj.meta")}
    )
    arrays: dict[str, Any] = {k: getattr(rec, k) for k in _ARRAYS if getattr(rec, k) is not None}
    save = np.savez_compressed if compress else np.savez
    with open(path, "wb") as fh:
        save(fh, _imuflow=np.array(head), **arrays, **meta_arrays)


class _Streamed(Exception):
    """A member that cannot be read row by row (Fortran order): read the archive whole."""


class _Member:
    """One array member of an archive, read row block by row block. A stored (uncompressed)
    member, imuflow's default, is read straight from the file into the arrays (one copy, no
    intermediate bytes) and its CRC-32 checked once it has been read to its end, as zipfile
    checks it; a compressed one through zipfile's decompressing stream."""

    def __init__(self, z: zipfile.ZipFile, name: str, path: Path) -> None:
        self.name, self.path = name, path
        info = z.getinfo(f"{name}.npy")
        self.info, self.crc, self.left = info, 0, info.file_size
        self.direct = info.compress_type == zipfile.ZIP_STORED and not info.flag_bits & 0x1
        if self.direct:
            self.fh: Any = open(path, "rb")  # closed in close()
            self.fh.seek(info.header_offset)
            local = self.fh.read(30)
            if len(local) != 30 or local[:4] != b"PK\x03\x04":
                self.close()
                raise FileFormatError(f"Cannot read {str(path)!r}: member {name!r} has no local header.")
            skip = int.from_bytes(local[26:28], "little") + int.from_bytes(local[28:30], "little")
            self.fh.seek(skip, os.SEEK_CUR)
        else:
            self.fh = z.open(info)
        start = self.fh.tell() if self.direct else 0
        try:
            version = np.lib.format.read_magic(self.fh)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(self.fh)
            elif version == (2, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(self.fh)
            else:
                raise ValueError(f"unsupported .npy version {version}")
        except ValueError as e:
            self.close()
            raise FileFormatError(f"Cannot read {str(path)!r}: member {name!r}: {e}") from None
        if dtype.hasobject:
            self.close()
            raise FileFormatError(f"Cannot read member {name!r} of {str(path)!r}: it holds Python objects.")
        if fortran or not shape:
            self.close()
            raise _Streamed(name)
        if self.direct:  # the .npy header is part of the member's CRC
            end = self.fh.tell()
            self.fh.seek(start)
            head = self.fh.read(end - start)
            self.crc, self.left = zlib.crc32(head), info.file_size - len(head)
        self.shape: tuple[int, ...] = shape
        self.dtype: np.dtype[Any] = dtype

    def nbytes(self, m: int) -> int:
        """The bytes of ``m`` rows."""
        return m * int(np.prod(self.shape[1:], dtype=np.int64)) * self.dtype.itemsize

    def read(self, m: int, into: np.ndarray | None = None) -> np.ndarray:
        """The next ``m`` rows, in ``into`` (``nbytes(m)`` bytes) when given."""
        if into is None:
            into = np.empty(self.nbytes(m), dtype=np.uint8)
        out = into.view(self.dtype).reshape((m, *self.shape[1:]))
        view = into  # the array's bytes, filled in place
        if self.direct:
            got = self.fh.readinto(view) if out.nbytes <= self.left else -1
            if got != out.nbytes:
                raise FileFormatError(
                    f"{str(self.path)!r}: member {self.name!r} is shorter than its header says."
                )
            self.crc, self.left = zlib.crc32(view.data, self.crc), self.left - got
            if self.left == 0 and self.crc != self.info.CRC:
                raise FileFormatError(
                    f"{str(self.path)!r}: member {self.name!r} is corrupt (its CRC-32 differs)."
                )
        else:
            buf = self.fh.read(out.nbytes)
            if len(buf) != out.nbytes:
                raise FileFormatError(
                    f"{str(self.path)!r}: member {self.name!r} is shorter than its header says."
                )
            view[:] = np.frombuffer(buf, dtype=np.uint8)
        return out

    def close(self) -> None:
        self.fh.close()


def chunks(path: Path, size: int) -> Iterator[Recording]:
    """The recording in ``path`` as consecutive recordings of at most ``size`` samples, read
    from the member streams: memory holds one chunk, never the whole file (an archive with a
    member in Fortran order, which imuflow never writes, is read whole and cut)."""
    try:
        yield from _chunks(path, size)
    except _Streamed:
        from imuflow.io import slice_recording

        yield from slice_recording(_load_whole(path), size)


def _chunks(path: Path, size: int | None) -> Iterator[Recording]:
    """:func:`chunks` (``size`` None: one piece), or :class:`_Streamed` before the first one."""
    try:
        z = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as e:
        raise FileFormatError(f"Cannot read {str(path)!r} as an imuflow .npz recording: {e}") from None
    with z:
        try:
            with z.open("_imuflow.npy") as fh:
                head = json.loads(str(np.lib.format.read_array(fh)))
        except (KeyError, ValueError, json.JSONDecodeError, zipfile.BadZipFile) as e:
            raise FileFormatError(f"Cannot read {str(path)!r} as an imuflow .npz recording: {e}") from None
        if head.get("format") != _MAGIC:
            raise FileFormatError(f"{str(path)!r} is not an imuflow recording ({head.get('format')!r}).")
        meta = dict(_from_json(head.get("meta", {})))
        for k in z.namelist():
            if k.startswith("meta."):
                with z.open(k) as fh:
                    meta[k[5:-4]] = np.lib.format.read_array(fh)
        if "gyr.npy" not in z.namelist():
            raise FileFormatError(f"{str(path)!r} holds no `gyr` member.")
        streams: dict[str, _Member] = {}
        try:
            for k in _ARRAYS:
                if f"{k}.npy" in z.namelist():
                    streams[k] = _Member(z, k, path)
            n = streams["gyr"].shape[0]
            step = max(n, 1) if size is None else size
            for i in range(0, n, step):
                m = min(step, n - i)
                yield _recording(path, _read_rows(streams, m), head, meta, first_row=i)
        except (OSError, zipfile.BadZipFile) as e:
            raise FileFormatError(f"Cannot read {str(path)!r} as an imuflow .npz recording: {e}") from None
        finally:
            for s in streams.values():
                s.close()


def _read_rows(streams: dict[str, _Member], m: int) -> dict[str, np.ndarray]:
    """The next ``m`` rows of every member, all in one allocation: fresh pages fault one by one
    (≈ 3 µs each on a VM), and NumPy hands an allocation of 4 MB or more huge pages, so one
    buffer for the whole recording costs a fraction of one per member (docs/batch.md)."""
    sizes = {k: s.nbytes(m) for k, s in streams.items()}
    starts, total = {}, 0
    for k, size in sizes.items():
        starts[k], total = total, total + (size + 63) // 64 * 64  # each member 64-byte aligned
    buf = np.empty(total, dtype=np.uint8)
    return {k: s.read(m, buf[starts[k] : starts[k] + sizes[k]]) for k, s in streams.items()}


def _format() -> Any:
    from imuflow.io import Format

    return Format(
        "npz",
        (".npz",),
        _sniff,
        read_all,
        write,
        doc="imuflow's own lossless .npz",
        chunks=chunks,
        signed=True,
    )


FORMAT = _format()
